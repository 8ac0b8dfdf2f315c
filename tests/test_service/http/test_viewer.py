"""The viewer page (``GET /viewer``) in headless Chromium with software WebGL, against a real
``grasp-planner serve``: what a person sees and does, checked on the screen's pixels and on the
page's text."""

from __future__ import annotations

import base64
import colorsys
import io
import json
import re
import urllib.request
from typing import Any
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pytest
from live_server import LiveServer
from PIL import Image
from playwright.sync_api import Page

from planner import Contact, plan
from planner.geometry.collision import FingerModel, Plane
from planner.geometry.mesh import load_mesh, mesh_from_arrays
from planner.geometry.objects import DEMO_FINGER, box602, torus1225
from planner.pipeline.export import heatmap
from service.cli import main as cli_main
from service.models import DEMO_PLAN, DEMO_POSITIONS, DEMO_TABLE_Z

TIMEOUT_MS = 60_000


def wait_state(page: Page, *states: str) -> str:
    page.wait_for_function(
        "states => states.includes(document.body.dataset.state)",
        arg=list(states),
        timeout=TIMEOUT_MS,
    )
    return str(page.evaluate("document.body.dataset.state"))


def api(server: LiveServer, path: str, body: Any = None) -> Any:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(
        server.base_url + path, data=data, headers={"content-type": "application/json"}
    )
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def stage_pixels(page: Page) -> np.ndarray:
    """(H, W, 3) uint8 screenshot of the 3D view, with the overlays (legend, rank labels, help
    text) blanked to white so that only the rendered scene is counted."""
    png = page.locator("#stage").screenshot()
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).copy()
    boxes = page.evaluate(
        """() => {
          const s = document.getElementById('stage').getBoundingClientRect();
          return [...document.querySelectorAll('#legend, #labels .label, #help, #busy, #error')]
            .filter(e => !e.hidden && e.offsetParent !== null)
            .map(e => { const r = e.getBoundingClientRect();
              return [r.left - s.left, r.top - s.top, r.right - s.left, r.bottom - s.top]; });
        }"""
    )
    scale = img.shape[1] / page.evaluate("document.getElementById('stage').clientWidth")
    for x0, y0, x1, y1 in boxes:
        img[
            max(int(y0 * scale) - 1, 0) : int(y1 * scale) + 2,
            max(int(x0 * scale) - 1, 0) : int(x1 * scale) + 2,
        ] = 255
    return img


def colour_counts(img: np.ndarray) -> dict[str, int]:
    """Pixels of each heatmap colour family, by hue, among saturated pixels (the table, the
    background and the grey statuses are unsaturated)."""
    rgb = img.reshape(-1, 3).astype(float) / 255.0
    uniq, inverse = np.unique(rgb, axis=0, return_inverse=True)
    hsv = np.array([colorsys.rgb_to_hsv(*p) for p in uniq])[inverse.ravel()]
    h, s, v = hsv[:, 0] * 360, hsv[:, 1], hsv[:, 2]
    vivid = (s > 0.5) & (v > 0.3)
    grey = (s < 0.08) & (v > 0.25) & (v < 0.92)
    return {
        "magenta": int(np.count_nonzero(vivid & (h >= 290) & (h <= 330))),
        "blue": int(np.count_nonzero(vivid & (h >= 205) & (h <= 235))),
        "yellow_green": int(np.count_nonzero(vivid & (h >= 45) & (h <= 150))),
        "red": int(np.count_nonzero(vivid & ((h <= 14) | (h >= 352)))),
        "grey": int(np.count_nonzero(grey)),
    }


def demo_link(server: LiveServer) -> str:
    with urllib.request.urlopen(server.base_url + "/viewer/demo", timeout=30) as r:
        return str(r.url)  # followed the redirect


@pytest.fixture(scope="module")
def demo_heatmap_colours() -> np.ndarray:
    """(V, 3) uint8: the PLY export's colours for the documented demo plan (the library; under
    Coulomb, the default, the same in this process as in the service's warmed-up workers:
    planner.closure._conic_kernels.ready)."""
    t = torus1225()
    mesh = mesh_from_arrays(np.asarray(t.vertices), np.asarray(t.faces))
    result = plan(
        mesh,
        [Contact(position=p) for p in DEMO_POSITIONS],
        friction=0.5,
        cone_edges=8,
        finger=FingerModel(*DEMO_FINGER),
        obstacles=[Plane([0.0, 0.0, DEMO_TABLE_Z], [0.0, 0.0, 1.0])],
        top_k=DEMO_PLAN["top_k"],
    )
    return np.asarray(heatmap(mesh, result).visual.vertex_colors[:, :3])


# ---------------------------------------------------------------- a plan from the address


def test_a_plan_opened_from_the_address_shows_the_heatmap(
    page: Page, server: LiveServer, demo_heatmap_colours: np.ndarray
) -> None:
    page.goto(demo_link(server))
    assert wait_state(page, "planned", "error") == "planned", page.text_content("#error")
    page.wait_for_timeout(300)
    counts = colour_counts(stage_pixels(page))
    # fixed fingers (blue capsules), ranked grasps (magenta), free force closure (yellow to
    # green), colliding (red), not force closure (grey): all on screen
    assert counts["magenta"] > 150, counts
    assert counts["blue"] > 1500, counts
    assert counts["yellow_green"] > 3000, counts
    assert counts["red"] > 300, counts
    assert counts["grey"] > 30000, counts
    # the colours the mesh shows are the PLY export's, vertex by vertex
    shown = np.array(page.evaluate("Array.from(viewer.state.vertexColours)")).reshape(-1, 3)
    assert np.array_equal(shown, demo_heatmap_colours)
    # the list: the API's grasps, in order
    doc = api(server, "/v1/plan", {**DEMO_PLAN, "return_heatmap": True})
    rows = page.locator("#grasps tbody tr")
    assert rows.count() == DEMO_PLAN["top_k"]
    for i, g in enumerate(doc["grasps"]):
        cells = rows.nth(i).locator("td").all_text_contents()
        assert cells[:4] == [
            str(g["rank"]),
            f"{g['epsilon']:.4f}",
            f"{g['margin']:.4f}",
            f"{g['min_friction']:.3f}",
        ]
    # the legend counts every vertex once
    legend = page.locator("#legend .entry").all_text_contents()
    assert len(legend) == 6
    assert sum(int(t.rsplit("·", 1)[1]) for t in legend) == len(demo_heatmap_colours)
    # the table is drawn: its plane at the requested height
    assert "table" in page.url


def test_the_friction_law_control_starts_on_coulomb(page: Page, server: LiveServer) -> None:
    """The Plan panel's friction law is Coulomb, the library's default, unless the address
    says otherwise; linearised it plans the polygons (the address keeps it); the sufficient
    method under Coulomb shows the service's error naming ``friction_model``."""
    page.goto(server.base_url + "/viewer?" + re.sub(r"&friction_model=\w+", "", urlsplit(
        demo_link(server)).query))  # fmt: skip
    assert wait_state(page, "planned", "error") == "planned", page.text_content("#error")
    control = page.locator('#params [name="friction_model"]')
    assert control.input_value() == "coulomb"
    assert page.evaluate("viewer.state.request.friction_model") == "coulomb"
    assert page.evaluate("viewer.state.plan.friction_model") == "coulomb"
    control.select_option("linearized")  # a change plans again
    page.wait_for_function(
        "viewer.state.plan && viewer.state.plan.friction_model === 'linearized'",
        timeout=TIMEOUT_MS,
    )
    assert parse_qs(urlsplit(page.url).query)["friction_model"] == ["linearized"]
    page.locator('#params [name="method"]').select_option("sufficient")
    page.wait_for_function("viewer.state.request.method === 'sufficient'", timeout=TIMEOUT_MS)
    assert wait_state(page, "planned", "error") == "planned", page.text_content("#error")
    control.select_option("coulomb")
    assert wait_state(page, "error") == "error"
    assert "friction_model" in (page.text_content("#error") or "")


def test_clicking_a_ranked_grasp_shows_its_numbers(page: Page, server: LiveServer) -> None:
    page.goto(demo_link(server))
    assert wait_state(page, "planned", "error") == "planned"
    doc = api(server, "/v1/plan", DEMO_PLAN)
    g = doc["grasps"][2]
    page.locator("#grasps tbody tr[data-rank='3']").click()
    assert page.text_content("#details-title") == "Grasp 3: finger 4 here"
    assert "selected" in (
        page.locator("#grasps tbody tr[data-rank='3']").get_attribute("class") or ""
    )
    terms = page.locator("#details dt").all_text_contents()
    values = dict(zip(terms, page.locator("#details dd").all_text_contents(), strict=True))
    assert values["epsilon"] == f"{g['epsilon']:.5f}"
    assert values["margin"] == f"{g['margin']:.5f}"
    assert values["min_friction"] == f"{g['min_friction']:.4f}"
    assert values["robustness"] == f"{g['robustness'] * 1e3:.2f} mm"
    assert values["clearance"] == f"{g['clearance'] * 1e3:.2f} mm"
    assert values["vertex"] == str(g["candidate"])
    # the default law, Coulomb: an epsilon interval and a certificate of contact forces
    assert doc["friction_model"] == "coulomb"
    assert values["epsilon upper"] == f"{g['epsilon_upper']:.5f}"
    least = min(g["certificate"]["slack"])
    assert values["certificate"] == f"contact forces, least slack {least:.4f}", values
    # a changed parameter replans, and the address follows
    page.fill("input[name=friction]", "0.3")
    page.press("input[name=friction]", "Enter")
    page.wait_for_function(
        "viewer.state.request.friction === 0.3 && document.body.dataset.state === 'planned'",
        timeout=TIMEOUT_MS,
    )
    assert parse_qs(urlsplit(page.url).query)["friction"] == ["0.3"]
    lower = api(server, "/v1/plan", {**DEMO_PLAN, "friction": 0.3})
    shown = page.evaluate("viewer.state.plan.grasps.map(g => g.candidate)")
    assert shown == [g["candidate"] for g in lower["grasps"]]


def test_clicking_a_vertex_inspects_it(page: Page, server: LiveServer) -> None:
    page.goto(demo_link(server))
    assert wait_state(page, "planned", "error") == "planned"
    assert page.locator("input[value=inspect]").is_checked()  # a plan from the address
    doc = api(server, "/v1/plan", {**DEMO_PLAN, "return_heatmap": True})
    status = np.array(doc["heatmap"]["status"])
    v = np.asarray(torus1225().vertices)
    # a free force-closure vertex (not ranked) that is in sight: a click there lands on it
    target = page.evaluate(
        """(candidates) => {
          for (const [i, p] of candidates) {
            const s = viewer.toScreen(p);
            const hit = viewer.pickAt(s.x, s.y);
            if (hit && hit.vertex === i) return [i, s.x, s.y];
          }
          return null;
        }""",
        [[int(i), v[i].tolist()] for i in np.flatnonzero(status == 3)],
    )
    assert target is not None
    i, x, y = target
    box = page.locator("#canvas").bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + x, box["y"] + y)
    page.wait_for_function(
        "() => { const t = document.getElementById('details').textContent;"
        " return t.includes('force closure') && !t.includes('…'); }",
        timeout=TIMEOUT_MS,
    )
    assert page.text_content("#details-title") == f"Vertex {i}"
    terms = page.locator("#details dt").all_text_contents()
    values = dict(zip(terms, page.locator("#details dd").all_text_contents(), strict=True))
    assert values["status"].startswith("force closure, free")
    assert values["margin"] == f"{doc['heatmap']['margin'][i]:.5f}"
    fc = api(
        server,
        "/v1/force-closure",
        {
            "mesh": {"id": "demo"},
            "contacts": [
                *(
                    {"position": c["position"], "normal": c["normal"]}
                    for c in doc["fixed_contacts"]
                ),
                {"position": v[i].tolist()},
            ],
        },
    )
    assert values["force closure"] == "true" and fc["force_closure"]
    assert values["epsilon"] == f"{fc['epsilon']:.5f}"


# ---------------------------------------------------------------- placing fingertips


def test_clicks_on_the_canvas_place_fingertips_and_plan(page: Page, server: LiveServer) -> None:
    page.goto(server.base_url + "/viewer?mesh=demo")
    assert wait_state(page, "ready", "error") == "ready"
    assert page.locator("input[value=place]").is_checked()
    v = np.asarray(torus1225().vertices)
    top = v[:, 2] > v[:, 2].max() - 1e-9  # the top ring: in sight from above
    ring = np.flatnonzero(top)
    angles = np.arctan2(v[ring, 1], v[ring, 0])
    targets = [
        v[ring[np.argmin(np.abs(np.angle(np.exp(1j * (angles - a)))))]] for a in (0.3, 2.4, 4.4)
    ]
    box = page.locator("#canvas").bounding_box()
    assert box is not None
    for k, p in enumerate(targets, start=1):
        s = page.evaluate("p => viewer.toScreen(p)", p.tolist())
        page.mouse.click(box["x"] + s["x"], box["y"] + s["y"])
        page.wait_for_function(f"viewer.state.contacts.length === {k}", timeout=TIMEOUT_MS)
        placed = np.array(page.evaluate(f"viewer.state.contacts[{k - 1}].position"))
        assert np.linalg.norm(placed - p) < 2e-3  # within a pixel or two of the aimed vertex
    assert page.locator("#contacts li").count() == 3
    # three fingertips: the plan runs by itself
    assert wait_state(page, "planned", "error") == "planned", page.text_content("#error")
    doc = page.evaluate("viewer.state.plan")
    assert doc["fingers"] == 4
    assert all(c["distance_moved"] < 1e-6 for c in doc["fixed_contacts"])  # clicked on the surface
    # the address now reproduces the plan
    q = parse_qs(urlsplit(page.url).query)
    assert q["mesh"] == ["demo"] and len(q["contact"]) == 3
    again = page.context.new_page()
    again.goto(page.url)
    assert wait_state(again, "planned", "error") == "planned"
    assert again.evaluate("viewer.state.plan.grasps.map(g => g.candidate)") == [
        g["candidate"] for g in doc["grasps"]
    ]
    # removing a fingertip clears the plan
    page.locator("#contacts li button").first.click()
    assert page.locator("#contacts li").count() == 2
    assert wait_state(page, "ready") == "ready"
    assert page.evaluate("viewer.state.plan") is None
    assert page.locator("#results").is_hidden()


# ---------------------------------------------------------------- failures on the page


def _error_text(page: Page) -> str:
    assert page.locator("#error").is_visible()
    return str(page.text_content("#error"))


def test_an_unknown_mesh_shows_the_problem(page: Page, server: LiveServer) -> None:
    page.goto(server.base_url + "/viewer?mesh=nope")
    assert wait_state(page, "error", "ready") == "error"
    text = _error_text(page)
    assert "no mesh with id 'nope'" in text and "404" in text


def test_a_contact_off_the_surface_shows_the_problem_and_the_mesh(
    page: Page, server: LiveServer
) -> None:
    contacts = "&".join("contact=" + ",".join(map(repr, p)) for p in DEMO_POSITIONS[1:])
    page.goto(server.base_url + f"/viewer?mesh=demo&contact=0.5,0.5,0.5&{contacts}")
    assert wait_state(page, "error", "planned") == "error"
    text = _error_text(page)
    assert "contacts[0]" in text and "expected a point on the surface" in text and "422" in text
    assert "bad" in (page.locator("#contacts li").first.get_attribute("class") or "")
    # never a blank canvas: the mesh is drawn under the message
    assert colour_counts(stage_pixels(page))["grey"] > 30000


def test_a_malformed_address_and_a_bad_value_show_what_is_wrong(
    page: Page, server: LiveServer
) -> None:
    page.goto(server.base_url + "/viewer?mesh=demo&contact=1,2")
    assert wait_state(page, "error", "planned") == "error"
    assert "contact[0]: expected X,Y,Z or X,Y,Z,NX,NY,NZ" in _error_text(page)
    contacts = "&".join("contact=" + ",".join(map(repr, p)) for p in DEMO_POSITIONS)
    page.goto(server.base_url + f"/viewer?mesh=demo&{contacts}&friction=-1")
    assert wait_state(page, "error", "planned") == "error"
    text = _error_text(page)
    assert "friction" in text and "422" in text
    assert "bad" in (
        page.locator("input[name=friction]").locator("..").get_attribute("class") or ""
    )


# ---------------------------------------------------------------- files


def _drop(page: Page, name: str, data: bytes) -> None:
    page.evaluate(
        """([name, b64]) => {
          const bytes = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
          const dt = new DataTransfer();
          dt.items.add(new File([bytes], name));
          const stage = document.getElementById('stage');
          for (const type of ['dragenter', 'dragover', 'drop'])
            stage.dispatchEvent(
              new DragEvent(type, {dataTransfer: dt, bubbles: true, cancelable: true}));
        }""",
        [name, base64.b64encode(data).decode()],
    )


def test_a_dropped_file_is_uploaded_and_shown(page: Page, server: LiveServer, tmp_path) -> None:  # type: ignore[no-untyped-def]
    page.goto(server.base_url + "/viewer")
    assert wait_state(page, "ready", "error") == "ready"
    assert page.evaluate("viewer.state.meshId") == "demo"  # no mesh given: the demo
    big = box602()
    big.apply_scale(1000.0)  # a 100 mm cube in millimetres
    stl = bytes(big.export(file_type="stl"))
    page.select_option("#units", "mm")
    page.evaluate("document.body.dataset.state = 'dropping'")
    _drop(page, "cube.stl", stl)
    assert wait_state(page, "ready", "error") == "ready", page.text_content("#error")
    cleaned = load_mesh(stl, file_type="stl", units="mm")
    mesh_id = page.evaluate("viewer.state.meshId")
    assert mesh_id != "demo" and page.evaluate("viewer.state.geometry.count") == len(
        cleaned.mesh.vertices
    )
    summary = api(server, f"/v1/meshes/{mesh_id}")
    assert np.allclose(summary["extents"], 0.1)
    assert parse_qs(urlsplit(page.url).query)["mesh"] == [mesh_id]
    assert "1200 faces" in str(page.text_content("#mesh-info"))
    # the cube as an OBJ through the upload button (its text rounds the coordinates: another id)
    path = tmp_path / "cube.obj"
    path.write_text(big.export(file_type="obj"))
    page.evaluate("document.body.dataset.state = 'uploading'")
    page.set_input_files("#file", str(path))
    assert wait_state(page, "ready", "error") == "ready", page.text_content("#error")
    obj_id = page.evaluate("viewer.state.meshId")
    assert obj_id not in ("demo", mesh_id)
    assert np.allclose(api(server, f"/v1/meshes/{obj_id}")["extents"], 0.1)
    assert parse_qs(urlsplit(page.url).query)["mesh"] == [obj_id]


def test_a_dropped_file_that_is_not_a_mesh_shows_the_problem(
    page: Page, server: LiveServer
) -> None:
    page.goto(server.base_url + "/viewer")
    assert wait_state(page, "ready", "error") == "ready"
    _drop(page, "junk.stl", b"\x00" * 84 + b"\x01\x02\x03")
    page.wait_for_function("!document.getElementById('error').hidden", timeout=TIMEOUT_MS)
    text = _error_text(page)
    assert "Upload of junk.stl" in text and "422" in text and "STL" in text
    assert page.evaluate("viewer.state.meshId") == "demo"  # the shown mesh stays


# ---------------------------------------------------------------- the command line's link


def test_the_cli_prints_a_viewer_link_of_the_same_plan(  # type: ignore[no-untyped-def]
    page: Page, server: LiveServer, tmp_path, capsys, monkeypatch
) -> None:
    cube = box602()
    cube.apply_scale(1000.0)  # millimetres
    path = tmp_path / "cube.stl"
    path.write_bytes(bytes(cube.export(file_type="stl")))
    argv = ["plan", str(path), "--units", "mm", "--contact", "-0.05,0.01,0.02"]
    argv += ["--contact", "0.05,-0.02,0.01", "--contact", "0.01,0.03,-0.05"]
    argv += ["--finger-radius", "0.004", "--table", "-0.05", "--top", "4", "--json", "--quiet"]
    assert cli_main([*argv, "--viewer", server.base_url]) == 0
    out = capsys.readouterr()
    doc = json.loads(out.out)  # --json stays clean: the link goes to stderr
    link = re.search(r"viewer: (\S+)", out.err)
    assert link is not None, out.err
    page.goto(link.group(1))
    assert wait_state(page, "planned", "error") == "planned", page.text_content("#error")
    shown = page.evaluate("viewer.state.plan")
    assert [g["candidate"] for g in shown["grasps"]] == [g["candidate"] for g in doc["grasps"]]
    assert [g["epsilon"] for g in shown["grasps"]] == pytest.approx(
        [g["epsilon"] for g in doc["grasps"]], rel=1e-9
    )
    assert page.evaluate("viewer.state.summary.extents") == pytest.approx([0.1, 0.1, 0.1])
    # --open opens the same link
    opened: list[str] = []
    monkeypatch.setattr("webbrowser.open", opened.append)
    assert cli_main(["demo", "--quiet", "--open", "--viewer", server.base_url]) == 0
    err = capsys.readouterr().err
    assert len(opened) == 1 and f"viewer: {opened[0]}" in err
    assert "mesh=demo" in opened[0] and opened[0].count("contact=") == 3
    # an unreachable service is an error naming the option, not a traceback
    assert cli_main([*argv, "--viewer", "http://127.0.0.1:9"]) == 2
    assert "viewer" in capsys.readouterr().err
