#!/usr/bin/env python3
"""What a lab user does with a running container, over HTTP (docker/smoke.sh runs it).

    python3 docker/smoke_http.py --url http://127.0.0.1:PORT [--wait 120] [--started EPOCH]

Standard library only, so it runs with any Python 3.11. It waits for readiness, then checks:
liveness and readiness; the docs page and every asset it references (served from the image's
package data, nothing remote); a plan on the built-in demo mesh that returns ranked grasps;
the upload of an STL file (201 and an id) and a plan on it; the mesh listing (the durable
store has it); a whole-grasp force-closure check; the hands: the built-in demo hand described,
a plan of its thumb, the upload of the demo hand's URDF (201 and an id) planning the same
grasps; every example request of /openapi.json (both friction models, whole grasps, contact
forces, hand shapes); the Prometheus metrics. Run with a Python
that has the project installed (the repository's .venv), it also compares the container's plan
on the uploaded STL with the host's own `grasp-planner plan --json` on the same file: same
grasps, same epsilons. ``--id-file`` writes the uploaded mesh's and hand's ids there (one line,
a space between); ``--stored-id "MESH HAND"`` instead checks a restarted container: it lists
and serves mesh MESH and hand HAND (uploaded before the restart) and plans on them. Exit status
1 on the first failed check, with what was expected and what came.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import struct
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

#: the fixed fingertips of the README's example (on the demo torus, metres)
CONTACTS = [
    [-0.033933, 0.035491, 0.01998],
    [-0.066248, 0.018283, 0.007027],
    [-0.001517, -0.033786, 0.011756],
]
FINGER = {"radius": 0.004, "length": 0.03, "clearance": 0.001}
TABLE_Z = -0.02
TOP_K = 10
#: the demo hand's URDF in the repository (the image has the same file as package data)
DEMO_HAND_URDF = Path(__file__).resolve().parent.parent / "planner/hands/data/demo_hand.urdf"


class CheckFailed(Exception):
    pass


def check(condition: bool, what: str) -> None:
    if not condition:
        raise CheckFailed(what)


def request(
    url: str, data: bytes | None = None, headers: dict[str, str] | None = None, timeout: float = 60
) -> tuple[int, dict[str, str], bytes]:
    req = urllib.request.Request(url, data=data, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            return resp.status, dict(resp.headers), resp.read()
    except urllib.error.HTTPError as err:
        return err.code, dict(err.headers), err.read()


def get_json(url: str) -> tuple[int, Any]:
    status, _, body = request(url)
    return status, json.loads(body) if body else None


def post_json(url: str, doc: dict[str, Any]) -> tuple[int, Any]:
    status, _, body = request(
        url, json.dumps(doc).encode(), {"content-type": "application/json"}, timeout=120
    )
    return status, json.loads(body)


def wait_ready(base: str, wait_s: float, started: float) -> None:
    deadline = time.time() + wait_s
    healthy_at = None
    last = "no answer"
    while time.time() < deadline:
        try:
            if healthy_at is None and request(base + "/healthz", timeout=2)[0] == 200:
                healthy_at = time.time()
            status = request(base + "/readyz", timeout=2)[0]
            if status == 200:
                ready_at = time.time()
                live = "?" if healthy_at is None else f"{healthy_at - started:.1f}"
                print(
                    f"  /healthz 200 after {live} s, /readyz 200 after {ready_at - started:.1f} s"
                )
                return
            last = f"/readyz {status}"
        except (OSError, urllib.error.URLError) as exc:
            last = f"{type(exc).__name__}: {exc}"
        time.sleep(0.25)
    raise CheckFailed(f"not ready within {wait_s:.0f} s (last: {last})")


class Assets(HTMLParser):
    """The script, stylesheet and icon URLs a page references."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "script" and a.get("src"):
            self.urls.append(str(a["src"]))
        elif tag == "link" and a.get("href"):
            self.urls.append(str(a["href"]))


def check_page(base: str, path: str) -> None:
    status, headers, body = request(base + path)
    check(status == 200, f"GET {path}: expected 200, got {status}")
    check("text/html" in headers.get("content-type", ""), f"{path}: not HTML: {headers}")
    parser = Assets()
    parser.feed(body.decode("utf-8", "replace"))
    remote = [u for u in parser.urls if re.match(r"^(https?:)?//", u)]
    check(not remote, f"{path} references remote assets (offline lab): {remote}")
    check(bool(parser.urls), f"{path} references no script or stylesheet")
    for url in parser.urls:
        if url.startswith("data:"):  # inline (e.g. the viewer's empty favicon): nothing to fetch
            continue
        target = url if url.startswith("/") else path.rsplit("/", 1)[0] + "/" + url
        status, _, asset = request(base + target)
        check(status == 200 and len(asset) > 0, f"{path} asset {target}: {status}, {len(asset)} B")
    print(f"  GET {path}: 200, {len(parser.urls)} assets, all 200 from the image")


def plan_request(mesh: dict[str, Any]) -> dict[str, Any]:
    return {
        "mesh": mesh,
        "contacts": [{"position": p} for p in CONTACTS],
        "friction": 0.5,
        "cone_edges": 8,
        "method": "exact",
        "candidates": {"source": "vertices"},
        "finger": FINGER,
        "obstacles": [{"type": "plane", "point": [0, 0, TABLE_Z], "normal": [0, 0, 1]}],
        "top_k": TOP_K,
        "rank_by": "epsilon",
    }


def check_grasps(doc: Any, what: str) -> list[dict[str, Any]]:
    grasps = doc.get("grasps") if isinstance(doc, dict) else None
    check(isinstance(grasps, list) and len(grasps) > 0, f"{what}: no grasps in {str(doc)[:300]}")
    assert isinstance(grasps, list)
    check(len(grasps) <= TOP_K, f"{what}: {len(grasps)} grasps for top_k={TOP_K}")
    check([g["rank"] for g in grasps] == list(range(1, len(grasps) + 1)), f"{what}: ranks")
    eps = [g["epsilon"] for g in grasps]
    check(all(isinstance(e, float) and e > 0 for e in eps), f"{what}: epsilons {eps}")
    check(eps == sorted(eps, reverse=True), f"{what}: not ranked by epsilon: {eps}")
    for g in grasps:
        check(len(g["position"]) == 3 and all(map(math.isfinite, g["position"])), f"{what}: {g}")
    return grasps


def torus_stl() -> bytes:
    """The demo torus (torus1225's 35 x 35 grid: R = 0.05, r = 0.02 m) as a binary STL, built
    here without the project so that it runs on any Python."""
    n, big, small = 35, 0.05, 0.02

    def vertex(i: int, j: int) -> tuple[float, float, float]:
        u, v = 2 * math.pi * (i % n) / n, 2 * math.pi * (j % n) / n
        return (
            (big + small * math.cos(v)) * math.cos(u),
            (big + small * math.cos(v)) * math.sin(u),
            small * math.sin(v),
        )

    tris = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = vertex(i, j), vertex(i + 1, j), vertex(i + 1, j + 1), vertex(i, j + 1)
            tris += [(a, b, c), (a, c, d)]
    out = bytearray(b"grasp-planner smoke test torus".ljust(80, b"\0"))
    out += struct.pack("<I", len(tris))
    for tri in tris:
        out += struct.pack("<3f", 0.0, 0.0, 0.0)
        for p in tri:
            out += struct.pack("<3f", *p)
        out += b"\0\0"
    return bytes(out)


def host_reference(stl: bytes) -> dict[str, Any] | None:
    """The host's `grasp-planner plan --json` on the same file, if this Python has the project."""
    cli = Path(sys.executable).parent / "grasp-planner"
    if not cli.is_file():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "torus.stl"
        path.write_bytes(stl)
        argv = [str(cli), "plan", str(path), "--units", "m", "--json", "--quiet"]
        for c in CONTACTS:
            argv += ["--contact", ",".join(map(str, c))]
        argv += ["--friction", "0.5", "--cone-edges", "8", "--method", "exact"]
        argv += ["--candidates", "vertices", "--finger-radius", str(FINGER["radius"])]
        argv += ["--finger-length", str(FINGER["length"]), "--clearance", str(FINGER["clearance"])]
        argv += ["--table", str(TABLE_Z), "--top", str(TOP_K), "--rank-by", "epsilon"]
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=False)
    check(proc.returncode == 0, f"host CLI failed ({proc.returncode}): {proc.stderr[-2000:]}")
    doc: dict[str, Any] = json.loads(proc.stdout)
    return doc


def hand_plan(base: str, hand: dict[str, Any], what: str) -> list[dict[str, Any]]:
    """The plan of ``hand`` (a plan request's ``hand``) on the demo mesh: grasps with joints."""
    table = {"type": "plane", "point": [0, 0, TABLE_Z], "normal": [0, 0, 1]}
    doc = {"mesh": {"id": "demo"}, "hand": hand, "top_k": TOP_K, "obstacles": [table]}
    status, out = post_json(base + "/v1/plan", doc)
    check(status == 200, f"{what}: expected 200, got {status}: {str(out)[:500]}")
    grasps = check_grasps(out, what)
    check(all(g.get("joints") for g in grasps), f"{what}: grasps without joints: {grasps[:1]}")
    return grasps


def check_hands(base: str) -> str:
    """The demo hand described and planned with, the demo URDF uploaded and planned with (the
    same grasps); the uploaded hand's id."""
    status, doc = get_json(base + "/v1/hands/demo-hand")
    check(status == 200 and len(doc.get("fingers", [])) == 4, f"GET demo-hand: {status} {doc}")
    status, pose = get_json(base + "/viewer/demo-hand")
    check(status == 200 and pose.get("id") == "demo-hand", f"/viewer/demo-hand: {status} {pose}")
    t = time.perf_counter()
    demo = hand_plan(base, pose, "plan with the demo hand")
    ms = 1000 * (time.perf_counter() - t)
    status, _, body = request(
        base + "/v1/hands", DEMO_HAND_URDF.read_bytes(), {"content-type": "application/xml"}
    )
    up = json.loads(body)
    check(status == 201 and up.get("id"), f"upload the demo URDF: {status}: {str(up)[:500]}")
    again = hand_plan(base, {**pose, "id": up["id"]}, "plan with the uploaded hand")
    check(
        [(g["candidate"], g["joints"]) for g in again]
        == [(g["candidate"], g["joints"]) for g in demo],
        "the uploaded demo URDF plans other grasps than the built-in demo hand",
    )
    print(
        f"  hands: demo-hand described, plan of {pose['finger']!r}: 200 in {ms:.0f} ms, "
        f"{len(demo)} grasps with joints; POST /v1/hands (URDF): 201 id {up['id'][:12]}..., "
        "the same grasps"
    )
    return str(up["id"])


#: what a path parameter of an example request is filled with (the built-in ones)
PATH_VALUES = {"hand_id": "demo-hand", "mesh_id": "demo"}
#: the answers of POST /v1/forces that a working solver gives (solver_error is not one)
FORCES_STATUSES = {"optimal", "infeasible"}


def check_examples(base: str) -> None:
    """Every example request body that /openapi.json lists (every JSON POST operation: plans in
    both friction models, force closure, whole grasps, contact forces with clarabel, hand
    shapes) answers 200 with a JSON object; /v1/forces with a solver's verdict."""
    status, spec = get_json(base + "/openapi.json")
    check(status == 200, f"/openapi.json: {status}")
    done: list[str] = []
    for path, operations in spec["paths"].items():
        for method, op in operations.items():
            content = op.get("requestBody", {}).get("content", {}).get("application/json", {})
            for name, example in content.get("examples", {}).items():
                check(method == "post", f"{method} {path}: only POST examples are run")
                url = base + re.sub(r"\{(\w+)\}", lambda m: PATH_VALUES[m.group(1)], path)
                status, doc = post_json(url, example["value"])
                what = f"POST {path} example {name!r}"
                check(status == 200 and isinstance(doc, dict), f"{what}: {status} {doc}")
                if path == "/v1/forces":
                    check(doc.get("status") in FORCES_STATUSES, f"{what}: {doc.get('status')}")
                done.append(f"{path.rsplit('/', 1)[-1]}:{name}")
    check(len(done) > 0, "/openapi.json lists no example request")
    print(f"  the {len(done)} example requests of /openapi.json: 200 ({', '.join(done)})")


def check_stored(base: str, wait_s: float, started: float, ids: str) -> None:
    """After a restart: the mesh and the hand uploaded before are listed, served and planned
    on."""
    mesh_id, hand_id = ids.split()
    wait_ready(base, wait_s, started)
    status, doc = get_json(base + "/v1/meshes")
    check(status == 200 and doc.get("durable") is True, f"/v1/meshes: {status} {doc}")
    check(mesh_id in [m["id"] for m in doc["meshes"]], f"{mesh_id} not listed: {doc}")
    status, doc = get_json(base + f"/v1/meshes/{mesh_id}")
    check(status == 200 and doc.get("vertices") == 1225, f"GET the stored mesh: {status} {doc}")
    status, doc = post_json(base + "/v1/plan", plan_request({"id": mesh_id}))
    check(status == 200, f"plan on the stored mesh: {status}: {str(doc)[:500]}")
    grasps = check_grasps(doc, "plan on the stored mesh")
    print(
        f"  after the restart: mesh {mesh_id[:12]}... listed and served (200), plan: 200, "
        f"{len(grasps)} grasps"
    )
    status, doc = get_json(base + "/v1/hands")
    check(status == 200, f"GET /v1/hands: {status} {doc}")
    check(hand_id in json.dumps(doc), f"hand {hand_id} not listed after the restart: {doc}")
    status, pose = get_json(base + "/viewer/demo-hand")
    check(status == 200, f"/viewer/demo-hand: {status} {pose}")
    grasps = hand_plan(base, {**pose, "id": hand_id}, "plan with the stored hand")
    print(f"  after the restart: hand {hand_id[:12]}... listed, plan: 200, {len(grasps)} grasps")


def run(base: str, wait_s: float, started: float, id_file: str | None = None) -> None:
    wait_ready(base, wait_s, started)

    status, doc = get_json(base + "/healthz")
    check(status == 200 and doc == {"status": "ok"}, f"/healthz: {status} {doc}")
    status, doc = get_json(base + "/readyz")
    check(status == 200, f"/readyz: {status} {doc}")
    print("  /healthz and /readyz: 200")

    check_page(base, "/docs")
    status, _, _ = request(base + "/viewer")
    if status == 404:
        print("  GET /viewer: 404 (no viewer in this version; not checked)")
    else:
        check_page(base, "/viewer")

    t = time.perf_counter()
    status, doc = post_json(base + "/v1/plan", plan_request({"id": "demo"}))
    check(status == 200, f"plan on demo: expected 200, got {status}: {str(doc)[:500]}")
    grasps = check_grasps(doc, "plan on demo")
    best = grasps[0]
    print(
        f"  POST /v1/plan (demo): 200 in {1000 * (time.perf_counter() - t):.0f} ms, "
        f"{len(grasps)} grasps, best epsilon {best['epsilon']:.4g} at candidate {best['candidate']}"
    )

    stl = torus_stl()
    status, _, body = request(
        base + "/v1/meshes?units=m", stl, {"content-type": "model/stl"}, timeout=120
    )
    up = json.loads(body)
    check(status == 201, f"upload STL: expected 201, got {status}: {str(up)[:500]}")
    check(up.get("vertices") == 1225 and up.get("watertight") is True, f"upload summary: {up}")
    status, doc = post_json(base + "/v1/plan", plan_request({"id": up["id"]}))
    check(status == 200, f"plan on the upload: {status}: {str(doc)[:500]}")
    uploaded = check_grasps(doc, "plan on the upload")
    print(
        f"  POST /v1/meshes (STL, {len(stl)} B): 201 id {up['id'][:12]}..., plan: 200, "
        f"{len(uploaded)} grasps"
    )
    hand_id = check_hands(base)
    if id_file:
        Path(id_file).write_text(f"{up['id']} {hand_id}\n")
    status, listing = get_json(base + "/v1/meshes")
    check(status == 200, f"GET /v1/meshes: {status} {listing}")
    check(up["id"] in [m["id"] for m in listing["meshes"]], f"upload not listed: {listing}")
    print(f"  GET /v1/meshes: 200, {listing['count']} meshes, durable store: {listing['durable']}")

    status, fc = post_json(
        base + "/v1/force-closure",
        {
            "mesh": {"id": up["id"]},
            "contacts": [{"position": p} for p in CONTACTS]
            + [{"position": uploaded[0]["position"]}],
            "friction": 0.5,
            "cone_edges": 8,
        },
    )
    check(status == 200 and fc.get("force_closure") is True, f"force-closure: {status} {fc}")
    check(
        math.isclose(fc["epsilon"], uploaded[0]["epsilon"], rel_tol=1e-6),
        f"force-closure epsilon {fc['epsilon']} != plan's {uploaded[0]['epsilon']}",
    )
    print(f"  POST /v1/force-closure (best grasp): force closure, epsilon {fc['epsilon']:.4g}")

    check_examples(base)

    status, headers, body = request(base + "/metrics")
    text = body.decode()
    check(status == 200 and "text/plain" in headers.get("content-type", ""), f"/metrics {status}")
    check(re.search(r"^\w+_bucket\{", text, re.MULTILINE) is not None, "/metrics: no histogram")
    print(f"  GET /metrics: 200, {len(text.splitlines())} lines")

    reference = host_reference(stl)
    if reference is None:
        print("  host cross-check: not run (this Python has no grasp-planner installed)")
        return
    ref = check_grasps(reference, "host CLI plan")
    check(
        [g["candidate"] for g in ref] == [g["candidate"] for g in uploaded],
        f"container and host rank different candidates: {[g['candidate'] for g in uploaded]} "
        f"vs {[g['candidate'] for g in ref]}",
    )
    for mine, theirs in zip(uploaded, ref, strict=True):
        check(
            math.isclose(mine["epsilon"], theirs["epsilon"], rel_tol=1e-9, abs_tol=1e-12),
            f"epsilon of candidate {mine['candidate']}: {mine['epsilon']} vs {theirs['epsilon']}",
        )
    print(f"  host cross-check: the host's CLI ranks the same {len(ref)} grasps, same epsilons")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", required=True, help="base URL of the running service")
    ap.add_argument("--wait", type=float, default=120, help="seconds to wait for /readyz")
    ap.add_argument("--started", type=float, default=None, help="epoch seconds of the start")
    ap.add_argument("--id-file", default=None, help="write the uploaded mesh and hand ids here")
    ap.add_argument("--stored-id", default=None, help='only check "MESH HAND" are stored')
    args = ap.parse_args()
    try:
        base, started = args.url.rstrip("/"), args.started or time.time()
        if args.stored_id:
            check_stored(base, args.wait, started, args.stored_id)
        else:
            run(base, args.wait, started, args.id_file)
    except CheckFailed as exc:
        print(f"FAILED: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
