"""``POST /v1/plan`` and ``POST /v1/force-closure``: planner calls in the worker pool."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body

from service import jobs
from service.http.bodies import ThreadedBodyRoute
from service.http.deps import (
    HandResolver,
    HandResolverDep,
    MetricsDep,
    ResolverDep,
    RunnerDep,
    SettingsDep,
)
from service.http.openapi import LISTING, PLANNING
from service.http.openapi import responses as problem_responses
from service.models import (
    FC_EXAMPLES,
    PLAN_EXAMPLES,
    ForceClosureRequest,
    ForceClosureResponse,
    PlanRequest,
    PlanResponse,
)

router = APIRouter(route_class=ThreadedBodyRoute)  # bodies validated off the event loop


async def _hand_ref(body: PlanRequest | ForceClosureRequest, hands: HandResolver) -> Any:
    """The stored hand a request names (404 ``unknown-hand`` naming ``hand.id``), or None."""
    if body.hand is None:
        return None
    return await hands.ref(body.hand.id, "hand.id", " (upload it first)")


#: what a plan or an evaluation can answer (a mesh by id reads the store)
_RESPONSES = problem_responses((*PLANNING, "unknown-hand"), {"store-unavailable": LISTING})


@router.post(
    "/v1/plan",
    response_model=PlanResponse,
    tags=["planning"],
    summary="Plan the n-th finger",
    operation_id="plan",
    responses=_RESPONSES,
)
async def plan_route(
    body: Annotated[PlanRequest, Body(openapi_examples=PLAN_EXAMPLES)],
    meshes: ResolverDep,
    hands: HandResolverDep,
    run: RunnerDep,
    settings: SettingsDep,
    metrics: MetricsDep,
) -> dict[str, Any]:
    """Given a mesh and the n-1 fixed fingertips, every candidate location of the n-th
    finger is tested for force closure; the feasible ones are checked for collisions of the
    finger model with the object, the other fingers and the obstacles, and the best `top_k`
    are ranked by Ferrari-Canny epsilon (or margin), each with a certificate,
    `min_friction` and `robustness`. No solution is a 200 with an empty `grasps` list and a
    warning. Positions are metres in the object frame; normals point outward.

    With `hand` (a hand of `POST /v1/hands`, or `demo-hand`, at its `wrist` pose with the
    `joints` of the fingers already placed) instead of `contacts`: the fixed contacts are the
    placed fingertips, and `hand.finger` is planned: a candidate must be reached by that
    finger within its joint limits with no link of the hand in the object, an obstacle or
    another link; each grasp carries the finger's `joints`. Errors name `hand.<field>`."""
    mesh = await meshes.resolve(body.mesh)  # an unknown mesh first (404), then the values
    hand = await _hand_ref(body, hands)
    job = jobs.plan_job(body, mesh.id, mesh.payload, settings.plan_threads, hand)
    out = await run("plan", job)
    metrics.stages(out.get("timings_ms", {}))
    return dict(out)


@router.post(
    "/v1/force-closure",
    response_model=ForceClosureResponse,
    tags=["planning"],
    summary="Evaluate a whole grasp",
    operation_id="forceClosure",
    responses=_RESPONSES,
)
async def force_closure_route(
    body: Annotated[ForceClosureRequest, Body(openapi_examples=FC_EXAMPLES)],
    meshes: ResolverDep,
    hands: HandResolverDep,
    run: RunnerDep,
) -> dict[str, Any]:
    """Is this grasp force closure (exact test), and how good is it: Ferrari-Canny epsilon,
    margin and a certificate anyone can re-check. The last contact plays the n-th finger
    for the margin and the certificate. With `hand` instead of `contacts`: the contacts are
    the fingertips of `hand.touching` (default: every finger), and the answer adds the
    whole hand's `collision_free` and `clearance`."""
    mesh = await meshes.resolve(body.mesh)
    hand = await _hand_ref(body, hands)
    out = await run("force_closure", jobs.force_closure_job(body, mesh.id, mesh.payload, hand))
    return dict(out)
