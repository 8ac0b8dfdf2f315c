"""``POST /v1/grasps``: whole n-finger force-closure grasps synthesised from nothing.

The route validates the request (:class:`service.models.GraspsRequest`), resolves the mesh as
``/v1/plan`` does, caps the time budget to fit the request deadline and runs
:func:`planner.synthesize` in the worker pool (:func:`service.jobs.run_grasps`); errors are the
service's problem+json answers (the exception table of :mod:`service.problems`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Annotated, Any

from fastapi import APIRouter, Body

from planner import SynthesisParams
from service import jobs
from service.http.bodies import ThreadedBodyRoute
from service.http.deps import HandResolverDep, ResolverDep, RunnerDep, SettingsDep
from service.http.openapi import LISTING, PLANNING
from service.http.openapi import responses as problem_responses
from service.models import GRASPS_EXAMPLES, GraspsAnswer, GraspsRequest

#: share of the request deadline (GRASP_DEADLINE_S) a synthesis may spend
BUDGET_SHARE = 0.8

router = APIRouter(route_class=ThreadedBodyRoute)  # bodies validated off the event loop


@router.post(
    "/v1/grasps",
    response_model=GraspsAnswer,
    tags=["planning"],
    summary="Synthesise whole grasps",
    operation_id="grasps",
    responses=problem_responses((*PLANNING, "unknown-hand"), {"store-unavailable": LISTING}),
)
async def grasps_route(
    body: Annotated[GraspsRequest, Body(openapi_examples=GRASPS_EXAMPLES)],
    meshes: ResolverDep,
    hands: HandResolverDep,
    run: RunnerDep,
    settings: SettingsDep,
) -> dict[str, Any]:
    """Up to `count` whole grasps of `fingers` fingertips, best first, from nothing but the
    mesh: each force closure, collision-free (the finger model against the object, the
    other fingers and the obstacles), with its Ferrari-Canny `epsilon`, the exact-test
    `margin`, the smallest friction at which it still holds, its `clearance` and a
    certificate anyone can re-check (`certificate.finger` plays the n-th finger). The
    grasps are pairwise more than `min_separation` apart, finger by finger under the best
    matching of their contacts. `strategy` `guided` (default) climbs promising starts by
    exact n-th finger moves; `random` is the paper's protocol (random n-1 fingers, the
    exact n-th). The search makes at most `attempts` starts or draws; without `attempts` it
    makes 2 x count and goes on while fewer than `count` grasps are held, until it holds
    `count` or every set of candidates that could start it was tried. It stops when
    `time_budget_s` runs out (capped at 80% of the request deadline). Fewer than `count`
    grasps come with a warning saying what ended the search; no grasp found is a 200 with an
    empty list and a warning.

    With `hand` (`{"id"}`: a hand of `POST /v1/hands`, or `demo-hand`): whole grasps of that
    hand, each a `wrist` pose and every joint angle (`joints`) with every fingertip touching
    the object (`contacts` name their `finger` and `link`), force closure, no link in the
    object, an obstacle or another link, every joint within its limits; `clearance` is the
    nearest link that does not touch. `fingers` is then the hand's number of fingers (another
    value is a 422 naming `fingers`) and `finger` is left out (the links are the fingers)."""
    mesh = await meshes.resolve(body.mesh)  # an unknown mesh first (404), then the values
    ref, fingers = None, None
    if body.hand is not None:
        stored = await hands.lookup(body.hand.id, "hand.id", " (upload it first)")
        ref, fingers = stored.ref(), len(stored.description["fingers"])
    job = jobs.grasps_job(body, mesh.id, mesh.payload, settings.plan_threads, ref, fingers)
    job["params"], notes = _cap_budget(job["params"], settings.deadline_s)
    out = dict(await run("grasps", job))
    out["warnings"] = notes + list(out.get("warnings", []))
    return out


def _cap_budget(params: SynthesisParams, deadline_s: float) -> tuple[SynthesisParams, list[str]]:
    """``params`` with ``time_budget_s`` capped at :data:`BUDGET_SHARE` of the deadline, and
    the warning that says so, if it was capped."""
    cap = BUDGET_SHARE * deadline_s
    if params.time_budget_s <= cap:
        return params, []
    note = (
        f"time_budget_s {params.time_budget_s:g} s is capped at {cap:g} s "
        f"({BUDGET_SHARE:.0%} of the request deadline GRASP_DEADLINE_S = {deadline_s:g} s)"
    )
    return replace(params, time_budget_s=cap), [note]
