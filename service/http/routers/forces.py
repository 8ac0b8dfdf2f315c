"""``POST /v1/forces``: the contact forces that hold a load at given contacts.

The route validates the request (:class:`service.models.ForcesRequest`), resolves the mesh as
``/v1/force-closure`` does and runs :func:`service.jobs.forces_document` in the worker pool
(the ``forces`` job): :func:`planner.contact_forces` on the snapped contacts about the mesh's
centre of mass, and :func:`planner.payload` / :func:`planner.grip_force` when asked. Solver
trouble is a 200 whose ``status`` is ``solver_error``; bad values are 422s naming the field.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body

from service import jobs
from service.http.bodies import ThreadedBodyRoute
from service.http.deps import ResolverDep, RunnerDep
from service.http.openapi import PLANNING
from service.http.openapi import responses as problem_responses
from service.models import FORCES_EXAMPLES, ForcesRequest, ForcesResponse

router = APIRouter(route_class=ThreadedBodyRoute)  # bodies validated off the event loop


@router.post(
    "/v1/forces",
    response_model=ForcesResponse,
    tags=["planning"],
    summary="Contact forces that hold a load",
    operation_id="forces",
    responses=problem_responses(PLANNING),
)
async def forces_route(
    body: Annotated[ForcesRequest, Body(openapi_examples=FORCES_EXAMPLES)],
    meshes: ResolverDep,
    run: RunnerDep,
) -> dict[str, Any]:
    """The contact forces (newtons, object frame) that hold `load` (a mass at the mesh's
    centre of mass, under gravity and an acceleration) or `wrench` at the `contacts`
    (snapped to the surface) inside their friction cones, minimising the largest normal force
    (or their sum, or the 2-norm: `objective`), each normal force at most `max_force`. The
    answer is re-checked before it is sent: `optimal` forces balance the load, `infeasible`
    comes with a Farkas `certificate` (a wrench direction no forces can push along), and
    solver trouble is `solver_error` (a 200 too, never `infeasible`). With `payload`: the
    largest mass held with gravity along each direction (needs `max_force`); with `grip`: the
    smallest finger force that holds `load` whichever way gravity points."""
    mesh = await meshes.resolve(body.mesh)  # an unknown mesh first (404), then the values
    out = await run("forces", jobs.forces_job(body, mesh.id, mesh.payload))
    return dict(out)
