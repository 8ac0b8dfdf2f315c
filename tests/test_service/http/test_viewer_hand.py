"""The viewer's hand panel (issue 23) in headless Chromium against a real ``grasp-planner
serve``: the demo hand plans, the legend counts the candidates out of the finger's reach, and
the hand drawn is the server's posed collision geometry in the selected grasp's configuration."""

from __future__ import annotations

import colorsys
from typing import Any

import numpy as np
import pytest
from live_server import LiveServer
from playwright.sync_api import Page
from test_viewer import TIMEOUT_MS, api, stage_pixels, wait_state

from planner import (
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandPose,
    Plane,
    demo_hand,
    plan,
    torus1225,
)
from planner.pipeline.export import STATUS_LABELS, vertex_states

TABLE_Z = -0.02  # under the torus, as in docs/library/hand-plan.md
TOP_K = 10  # the viewer's default


@pytest.fixture(scope="module")
def library_result():  # type: ignore[no-untyped-def]
    """The same hand plan, run with the library."""
    pose = HandPose(demo_hand(), DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    table = Plane((0.0, 0.0, TABLE_Z), (0.0, 0.0, 1.0))
    return plan(torus1225(), hand=pose, finger=DEMO_HAND_FREE, obstacles=[table], top_k=TOP_K)


def _tip(drawn: list[dict[str, Any]]) -> np.ndarray:
    """The drawn centre of the n-th finger's fingertip sphere (its tip link's sphere)."""
    tip = demo_hand().finger(DEMO_HAND_FREE).tip
    (link,) = [d for d in drawn if d["link"] == tip.link]
    (sphere,) = [s for s in link["shapes"] if s["kind"] == "sphere"]
    return np.array(sphere["centre"])


def _posed(page: Page, rank: int) -> None:
    page.wait_for_function(
        f"viewer.state.hand.posed && viewer.state.hand.posed.grasp === {rank}",
        timeout=TIMEOUT_MS,
    )


def _hand_pixels(page: Page) -> int:
    """Pixels of the hand's colours (orange links, violet n-th finger) inside the box the hand
    takes on the canvas."""
    img = stage_pixels(page)
    box = page.evaluate("viewer.handScreenBox()")
    scale = img.shape[1] / page.evaluate("document.getElementById('stage').clientWidth")
    h, w = img.shape[:2]
    x0, x1 = max(int(box["x0"] * scale), 0), min(int(box["x1"] * scale) + 1, w)
    y0, y1 = max(int(box["y0"] * scale), 0), min(int(box["y1"] * scale) + 1, h)
    assert x1 - x0 > 50 and y1 - y0 > 50, box  # the hand is in view
    region = img[y0:y1, x0:x1].reshape(-1, 3).astype(float) / 255.0
    uniq, inverse = np.unique(region, axis=0, return_inverse=True)
    hsv = np.array([colorsys.rgb_to_hsv(*p) for p in uniq])[inverse.ravel()]
    hue, sat, val = hsv[:, 0] * 360, hsv[:, 1], hsv[:, 2]
    vivid = (sat > 0.4) & (val > 0.25)
    orange = vivid & (hue >= 18) & (hue <= 42)
    violet = vivid & (hue >= 285) & (hue <= 320)
    return int(np.count_nonzero(orange | violet))


def test_the_demo_hand_plans_and_is_drawn_in_the_selected_grasp(  # type: ignore[no-untyped-def]
    page: Page, server: LiveServer, library_result
) -> None:
    page.goto(server.base_url + "/viewer?mesh=demo")
    assert wait_state(page, "ready", "error") == "ready", page.text_content("#error")
    assert page.locator("#hand-form").is_hidden()  # off by default
    page.fill("input[name=table]", str(TABLE_Z))
    page.check("#hand-on")
    assert wait_state(page, "planned", "error") == "planned", page.text_content("#error")
    # prefilled with the library's demo pose, as the server gives it
    position = [float(x) for x in page.input_value("#hand-position").split(",")]
    quaternion = [float(x) for x in page.input_value("#hand-quaternion").split(",")]
    assert (tuple(position), tuple(quaternion)) == DEMO_HAND_WRIST
    joints = dict(line.split("=") for line in page.input_value("#hand-joints").split("\n"))
    assert {k: float(v) for k, v in joints.items()} == DEMO_HAND_JOINTS
    assert page.input_value("#hand-finger") == DEMO_HAND_FREE
    # the plan went with the hand (no contacts, no fingertip model): the API's answer
    req = page.evaluate("viewer.state.request")
    assert "contacts" not in req and "finger" not in req
    assert req["hand"]["id"] == "demo-hand" and req["hand"]["finger"] == DEMO_HAND_FREE
    doc = page.evaluate("viewer.state.plan")
    assert [g["candidate"] for g in doc["grasps"]] == [g.candidate for g in library_result.grasps]
    assert len(doc["grasps"]) >= 3
    # the legend: the reach status with its count, as the library's heatmap has it
    status = vertex_states(torus1225(), library_result).status
    out_of_reach = int(np.count_nonzero(status == 6))
    assert out_of_reach > 0
    entry = page.locator("#legend .entry[data-status='6']")
    assert entry.text_content() == f"{STATUS_LABELS[6]} · {out_of_reach}"
    colliding = page.locator("#legend .entry[data-status='2']").text_content()
    assert colliding == f"{STATUS_LABELS[2]} · {int(np.count_nonzero(status == 2))}"
    # the hand drawn: every link of the server's shapes document, posed for grasp 1
    _posed(page, 1)
    g1 = doc["grasps"][0]
    shapes = api(
        server,
        "/v1/hands/demo-hand/shapes",
        {"wrist": req["hand"]["wrist"], "joints": {**DEMO_HAND_JOINTS, **g1["joints"]}},
    )
    drawn = page.evaluate("viewer.handDrawn()")
    with_shapes = [link for link in shapes["links"] if link["shapes"]]
    assert [d["link"] for d in drawn] == [link["link"] for link in with_shapes]
    assert len(drawn) == len(demo_hand().links)
    for d, link in zip(drawn, with_shapes, strict=True):
        assert [s["kind"] for s in d["shapes"]] == [s["kind"] for s in link["shapes"]]
        centres = np.array([s["centre"] for s in d["shapes"]])
        expected = np.array([np.array(s["transform"])[:3, 3] for s in link["shapes"]])
        assert np.allclose(centres, expected, atol=1e-6)  # three.js keeps float32 matrices
    radius = demo_hand().finger(DEMO_HAND_FREE).tip.radius

    def contact_tip(g: dict[str, Any]) -> np.ndarray:
        return np.array(g["position"]) + radius * np.array(g["normal"])

    assert np.linalg.norm(_tip(drawn) - contact_tip(g1)) < 2e-4  # IK 0.1 mm, float32
    assert _hand_pixels(page) > 3000
    # another grasp re-poses the hand: its fingertip goes to that grasp's contact
    g3 = doc["grasps"][2]
    assert np.linalg.norm(contact_tip(g3) - contact_tip(g1)) > 2e-3
    page.locator("#grasps tbody tr[data-rank='3']").click()
    _posed(page, 3)
    drawn3 = page.evaluate("viewer.handDrawn()")
    assert np.linalg.norm(_tip(drawn3) - contact_tip(g3)) < 2e-4
    assert page.evaluate("viewer.state.hand.posed.joints") == {**DEMO_HAND_JOINTS, **g3["joints"]}
    terms = page.locator("#details dt").all_text_contents()
    values = dict(zip(terms, page.locator("#details dd").all_text_contents(), strict=True))
    assert values["finger"] == DEMO_HAND_FREE
    assert values["th_1"] == f"{g3['joints']['th_1']:.4f} rad"
    assert _hand_pixels(page) > 3000


def test_the_hand_panel_s_address_reproduces_the_plan(page: Page, server: LiveServer) -> None:
    page.goto(server.base_url + f"/viewer?mesh=demo&table={TABLE_Z}")
    assert wait_state(page, "ready", "error") == "ready"
    page.check("#hand-on")
    assert wait_state(page, "planned", "error") == "planned", page.text_content("#error")
    candidates = page.evaluate("viewer.state.plan.grasps.map(g => g.candidate)")
    assert "hand=demo-hand" in page.url and "nth=th" in page.url
    again = page.context.new_page()
    again.goto(page.url)
    assert wait_state(again, "planned", "error") == "planned", again.text_content("#error")
    assert again.evaluate("viewer.state.plan.grasps.map(g => g.candidate)") == candidates
    assert again.is_checked("#hand-on")


def test_a_bad_joint_value_names_the_joint(page: Page, server: LiveServer) -> None:
    page.goto(server.base_url + "/viewer?mesh=demo")
    assert wait_state(page, "ready", "error") == "ready"
    page.uncheck("#auto")
    page.check("#hand-on")
    page.wait_for_function("viewer.state.hand.posed !== null", timeout=TIMEOUT_MS)
    text = page.input_value("#hand-joints").replace("ff_1=0.451165189", "ff_1=9")
    page.fill("#hand-joints", text)
    page.evaluate("document.body.dataset.state = 'editing'")
    page.click("#plan")
    assert wait_state(page, "error", "planned") == "error"
    error = str(page.text_content("#error"))
    assert "ff_1" in error and "422" in error
    assert "bad" in (page.locator("#hand-joints").locator("..").get_attribute("class") or "")


def test_the_cli_s_viewer_link_of_a_hand_plan_shows_the_same_plan(  # type: ignore[no-untyped-def]
    page: Page, server: LiveServer, tmp_path, capsys
) -> None:
    """``plan --hand ... --viewer URL`` uploads the mesh and the hand model and prints a link
    that opens the hand panel on the same plan: the same grasps, the same joints."""
    import json
    import re

    from planner.hands import demo_hand_path
    from service.cli import main as cli_main

    path = tmp_path / "torus.stl"
    torus1225().export(path)
    position, quaternion = DEMO_HAND_WRIST
    argv = ["plan", str(path), "--hand", str(demo_hand_path()), "--finger", DEMO_HAND_FREE]
    argv += ["--wrist", ",".join(repr(float(v)) for v in (*position, *quaternion))]
    argv += ["--joints", ",".join(f"{k}={v!r}" for k, v in DEMO_HAND_JOINTS.items())]
    argv += ["--table", str(TABLE_Z), "--top", str(TOP_K), "--json", "--quiet"]
    assert cli_main([*argv, "--viewer", server.base_url]) == 0
    out = capsys.readouterr()
    doc = json.loads(out.out)
    link = re.search(r"viewer: (\S+)", out.err)
    assert link is not None, out.err
    assert "hand=" in link.group(1) and "contact=" not in link.group(1)
    page.goto(link.group(1))
    assert wait_state(page, "planned", "error") == "planned", page.text_content("#error")
    assert page.is_checked("#hand-on")
    shown = page.evaluate("viewer.state.plan")
    assert [g["candidate"] for g in shown["grasps"]] == [g["candidate"] for g in doc["grasps"]]
    for mine, theirs in zip(shown["grasps"], doc["grasps"], strict=True):
        assert mine["joints"] == pytest.approx(theirs["joints"], abs=1e-12)
        assert mine["epsilon"] == pytest.approx(theirs["epsilon"], rel=1e-9)
