"""``POST /v1/grasps``: whole n-finger force-closure grasps synthesised from nothing.

The route validates the request (:class:`service.models.GraspsRequest`), resolves the mesh as
``/v1/plan`` does, caps the time budget to fit the request deadline and runs
:func:`planner.synthesis.synthesize` in the worker pool (:func:`service.jobs.run_grasps`); errors
are the service's problem+json answers (its ``run`` and ``resolve`` raise them).
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Annotated, Any

from fastapi import Body, FastAPI

from service.models import GRASPS_EXAMPLES, GraspsRequest, GraspsResponse
from service.problems import responses as problem_responses

#: share of the request deadline (GRASP_DEADLINE_S) a synthesis may spend
BUDGET_SHARE = 0.8

Resolve = Callable[[Any], Awaitable[Any]]
Run = Callable[[str, Any], Awaitable[Any]]


def add_routes(
    app: FastAPI, *, resolve: Resolve, run: Run, deadline_s: float, threads: int
) -> None:
    """Add ``POST /v1/grasps`` to ``app``.

    Parameters
    ----------
    resolve : async callable (mesh reference) -> stored mesh (with ``id`` and ``payload``)
    run : async callable (job name, payload) -> the job's answer, in the worker pool
    deadline_s : float
        The request deadline; the synthesis gets at most ``BUDGET_SHARE`` of it.
    threads : int
        Epsilon threads per synthesis (GRASP_PLAN_THREADS).
    """
    cap = BUDGET_SHARE * deadline_s

    @app.post(
        "/v1/grasps",
        response_model=GraspsResponse,
        tags=["planning"],
        summary="Synthesise whole grasps",
        operation_id="grasps",
        responses=problem_responses("post", "/v1/grasps", "#/components/schemas/Problem"),
    )
    async def grasps_route(
        body: Annotated[GraspsRequest, Body(openapi_examples=GRASPS_EXAMPLES)],
    ) -> dict[str, Any]:
        """Up to `count` whole grasps of `fingers` fingertips, best first, from nothing but the
        mesh: each force closure, collision-free (the finger model against the object, the
        other fingers and the obstacles), with its Ferrari-Canny `epsilon`, the exact-test
        `margin`, the smallest friction at which it still holds, its `clearance` and a
        certificate anyone can re-check (`certificate.finger` plays the n-th finger). The
        grasps are pairwise more than `min_separation` apart, finger by finger under the best
        matching of their contacts. `strategy` `guided` (default) climbs promising starts by
        exact n-th finger moves; `random` is the paper's protocol (random n-1 fingers, the
        exact n-th). The search ends after `attempts` starts or draws, or when `time_budget_s`
        runs out (capped at 80% of the request deadline; then with a warning). No grasp found
        is a 200 with an empty list and a warning."""
        mesh = await resolve(body.mesh)
        request = body.model_dump(exclude={"mesh"})
        notes = []
        if request["time_budget_s"] > cap:
            notes.append(
                f"time_budget_s {request['time_budget_s']:g} s is capped at {cap:g} s "
                f"({BUDGET_SHARE:.0%} of the request deadline GRASP_DEADLINE_S = {deadline_s:g} s)"
            )
            request["time_budget_s"] = cap
        out = dict(
            await run(
                "grasps",
                {"mesh_id": mesh.id, "mesh": mesh.payload, "request": request, "threads": threads},
            )
        )
        out["warnings"] = notes + list(out.get("warnings", []))
        return out
