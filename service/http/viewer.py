"""The 3D viewer page (``GET /viewer``): a static page and its vendored three.js, offline.

The page (``service/static/viewer/``) talks to the REST API only: it fetches a stored mesh's
arrays from ``GET /v1/meshes/{id}/geometry``, uploads dropped files to ``POST /v1/meshes`` and
plans with ``POST /v1/plan`` (``return_heatmap``), so it shows exactly what the API returns.
With a hand it reads the hand's fingers from ``GET /v1/hands/{id}`` and draws its collision
shapes from ``POST /v1/hands/{id}/shapes`` (for a hand's plan, and for each whole grasp of
its synthesis, ``POST /v1/grasps`` with ``hand``); ``GET /viewer/demo-hand`` gives the demo hand's
pose on the demo mesh (:data:`planner.DEMO_HAND_WRIST`, ``DEMO_HAND_JOINTS``,
``DEMO_HAND_FREE``) that its hand panel starts from.
three.js is vendored from the npm registry under ``service/static/vendor/three/`` (version in
its ``VERSION`` file; ``service/static/vendor/revendor-three.sh`` refreshes it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any
from urllib.parse import urlencode

from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import FileResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles

from planner import DEMO_HAND_FREE, DEMO_HAND_JOINTS, DEMO_HAND_WRIST

STATIC = Path(__file__).resolve().parent.parent / "static"
VIEWER_DIR = STATIC / "viewer"
THREE_DIR = STATIC / "vendor" / "three"


#: the gravity of the viewer's Load panel (m/s^2, object frame)
DEFAULT_GRAVITY = [0.0, 0.0, -9.81]


def _fmt(x: float) -> str:
    return repr(float(x))  # round-trips: a link reproduces the plan bit for bit


def viewer_query(plan: dict[str, Any]) -> str:
    """The viewer's address parameters (``mesh=...&contact=...``) for a plan request document
    (the JSON of ``POST /v1/plan`` with ``mesh`` given by id; a table is its first plane
    obstacle with normal +z; a ``hand`` opens the hand panel with its id, wrist, joints and
    finger; a ``load`` under the default gravity is ``mass``, ``max_force`` its own)."""
    params: list[tuple[str, str]] = [("mesh", str(plan["mesh"]["id"]))]
    for c in plan.get("contacts", []):
        values = list(c["position"]) + list(c.get("normal") or [])
        params.append(("contact", ",".join(_fmt(v) for v in values)))
    for key in ("friction", "cone_edges", "top_k", "method", "friction_model", "rank_by"):
        if key in plan:
            params.append((key, str(plan[key])))
    candidates = plan.get("candidates") or {}
    if candidates.get("source") == "surface":
        params.append(("candidates", "surface"))
        for key, name in (("count", "samples"), ("seed", "seed")):
            if key in candidates:
                params.append((name, str(candidates[key])))
    finger = plan.get("finger")
    if finger:
        params.append(("finger_radius", _fmt(finger["radius"])))
        params.append(("finger_length", _fmt(finger.get("length", 0.03))))
        params.append(("clearance", _fmt(finger.get("clearance", 0.0))))
    for o in plan.get("obstacles", []):
        if o.get("type") == "plane" and list(o["normal"]) == [0.0, 0.0, 1.0]:
            params.append(("table", _fmt(o["point"][2])))
            break
    load = plan.get("load")
    if load and list(load.get("gravity", DEFAULT_GRAVITY)) == DEFAULT_GRAVITY:
        if not any(load.get("acceleration") or ()):  # the Load panel's: a mass under -z
            params.append(("mass", _fmt(load["mass_kg"])))
    limit = plan.get("max_force")
    if limit is not None:
        values = list(limit) if isinstance(limit, list | tuple) else [limit]
        params.append(("max_force", ",".join(_fmt(v) for v in values)))
    hand = plan.get("hand")
    if hand:  # the hand panel's fields (the page's own address carries the same)
        wrist = [*hand["wrist"]["position"], *hand["wrist"]["quaternion"]]
        params.append(("hand", str(hand["id"])))
        params.append(("wrist", ",".join(_fmt(v) for v in wrist)))
        joints = ",".join(f"{k}:{_fmt(v)}" for k, v in hand.get("joints", {}).items())
        params.append(("joints", joints))
        params.append(("nth", str(hand["finger"])))
    return urlencode(params, safe=",:")


#: the id under which the service offers the demo hand (``planner.demo_hand()``)
DEMO_HAND_ID = "demo-hand"


def demo_hand_request() -> dict[str, Any]:
    """The ``hand`` of a ``POST /v1/plan`` request with the demo hand as its documented pose
    places it on the demo mesh (wrist quaternion w x y z, joints in radians)."""
    position, quaternion = DEMO_HAND_WRIST
    return {
        "id": DEMO_HAND_ID,
        "wrist": {"position": list(position), "quaternion": list(quaternion)},
        "joints": dict(DEMO_HAND_JOINTS),
        "finger": DEMO_HAND_FREE,
    }


def install(app: FastAPI, demo_plan: dict[str, Any]) -> None:
    """Add ``/viewer``, ``/viewer/demo`` and the page's static files to ``app``."""
    router = APIRouter(include_in_schema=False)

    @router.get("/viewer", name="viewer_page")
    async def viewer_page() -> FileResponse:
        return FileResponse(VIEWER_DIR / "index.html", media_type="text/html; charset=utf-8")

    @router.get("/viewer/demo")
    async def viewer_demo(request: Request) -> RedirectResponse:
        """The documented demo plan, opened in the viewer."""
        return RedirectResponse(
            f"{request.url_for('viewer_page')}?{viewer_query(demo_plan)}", status_code=307
        )

    @router.get("/viewer/demo-hand")
    async def viewer_demo_hand() -> dict[str, Any]:
        """The demo hand's pose on the demo mesh: what the hand panel starts from."""
        return demo_hand_request()

    app.include_router(router)
    app.mount("/static/viewer", StaticFiles(directory=VIEWER_DIR), name="viewer")
    app.mount("/static/vendor/three", StaticFiles(directory=THREE_DIR), name="three")
