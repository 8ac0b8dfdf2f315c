"""The viewer's whole grasps of a hand (issue 25) in headless Chromium against a real
``grasp-planner serve``: the hand panel's *Synthesise* lists the grasps of ``POST /v1/grasps``
and draws the hand's collision geometry in the selected grasp's configuration (its wrist and
every joint), every fingertip on that grasp's contact; another row re-poses it; the address
reproduces the synthesis; a bad count is the service's problem."""

from __future__ import annotations

from typing import Any

import numpy as np
from live_server import LiveServer
from playwright.sync_api import Page
from test_viewer import TIMEOUT_MS, api, wait_state
from test_viewer_hand import _hand_pixels

from planner import demo_hand

TABLE_Z = -0.02  # under the torus
COUNT = 3


def _posed(page: Page, rank: int) -> None:
    page.wait_for_function(
        "viewer.state.synth && viewer.state.hand.posed"
        f" && viewer.state.hand.posed.grasp === {rank}",
        timeout=TIMEOUT_MS,
    )


def _tips(drawn: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """The drawn centre of each finger's fingertip sphere, by finger."""
    out = {}
    for f in demo_hand().fingers:
        (link,) = [d for d in drawn if d["link"] == f.tip.link]
        (sphere,) = [s for s in link["shapes"] if s["kind"] == "sphere"]
        out[f.name] = np.array(sphere["centre"])
    return out


def _check_drawn(page: Page, server: LiveServer, g: dict[str, Any]) -> None:
    """The hand on the screen is the server's posed shapes of grasp ``g`` (its wrist and
    joints), each fingertip sphere one radius out from its contact."""
    shapes = api(server, "/v1/hands/demo-hand/shapes", {"wrist": g["wrist"], "joints": g["joints"]})
    drawn = page.evaluate("viewer.handDrawn()")
    with_shapes = [link for link in shapes["links"] if link["shapes"]]
    assert [d["link"] for d in drawn] == [link["link"] for link in with_shapes]
    for d, link in zip(drawn, with_shapes, strict=True):
        centres = np.array([s["centre"] for s in d["shapes"]])
        expected = np.array([np.array(s["transform"])[:3, 3] for s in link["shapes"]])
        assert np.allclose(centres, expected, atol=1e-6)  # three.js keeps float32 matrices
    tips = _tips(drawn)
    for c in g["contacts"]:
        radius = demo_hand().finger(c["finger"]).tip.radius
        want = np.array(c["position"]) + radius * np.array(c["normal"])
        assert np.linalg.norm(tips[c["finger"]] - want) < 2e-4, c["finger"]  # IK 0.1 mm
    assert _hand_pixels(page) > 3000  # the hand's colours fill its box on the screen


def _rows(page: Page) -> list[list[str]]:
    return [
        [td.strip() for td in row.locator("td").all_text_contents()]
        for row in page.locator("#grasps tbody tr").all()
    ]


def test_synthesise_lists_the_grasps_and_draws_each_hand(page: Page, server: LiveServer) -> None:
    page.goto(server.base_url + f"/viewer?mesh=demo&table={TABLE_Z}")
    assert wait_state(page, "ready", "error") == "ready", page.text_content("#error")
    assert page.locator("#synth-form").is_hidden()  # with the hand panel only
    page.uncheck("#auto")  # no hand plan first: straight to the synthesis
    page.check("#hand-on")
    page.fill("#synth-count", str(COUNT))
    page.click("#synth-run")
    assert wait_state(page, "synthesised", "error") == "synthesised", page.text_content("#error")
    body = page.evaluate("viewer.state.synth.request")
    assert body["hand"] == {"id": "demo-hand"} and body["count"] == COUNT
    assert body["obstacles"][0]["point"][2] == TABLE_Z
    doc = page.evaluate("viewer.state.synth.doc")
    again = api(server, "/v1/grasps", body)  # the page shows the service's answer
    assert [g["wrist"] for g in doc["grasps"]] == [g["wrist"] for g in again["grasps"]]
    grasps = doc["grasps"]
    assert len(grasps) == COUNT, doc["warnings"]
    # the list a person reads: one row per grasp, rank, epsilon, margin, min μ, clearance
    assert page.locator("#last-column").text_content() == "clear mm"
    rows = _rows(page)
    assert [r[0] for r in rows] == [str(g["rank"]) for g in grasps]
    for r, g in zip(rows, grasps, strict=True):
        assert r[1] == f"{g['epsilon']:.4f}" and r[4] == f"{g['clearance'] * 1e3:.1f}"
    summary = str(page.text_content("#summary"))
    assert f"{COUNT} whole grasps of hand demo_hand (ff, mf, rf, th)" in summary
    # grasp 1 selected: the hand in its configuration, its contacts marked
    _posed(page, 1)
    _check_drawn(page, server, grasps[0])
    assert page.locator("#grasps tbody tr.selected").get_attribute("data-rank") == "1"
    # another row: the hand moves to that grasp's wrist and joints
    page.locator("#grasps tbody tr[data-rank='2']").click()
    _posed(page, 2)
    assert page.evaluate("viewer.state.hand.posed.joints") == grasps[1]["joints"]
    _check_drawn(page, server, grasps[1])
    terms = page.locator("#details dt").all_text_contents()
    values = dict(zip(terms, page.locator("#details dd").all_text_contents(), strict=True))
    assert str(page.text_content("#details-title")) == "Grasp 2: the whole hand"
    assert values["th_1"] == f"{grasps[1]['joints']['th_1']:.4f} rad"
    assert values["hand clearance"] == f"{grasps[1]['clearance'] * 1e3:.2f} mm"
    assert values["ff (ff_distal)"].endswith(f"candidate {grasps[1]['contacts'][0]['candidate']}")
    # the address reproduces the synthesis
    assert "synthesize=3" in page.url and "hand=demo-hand" in page.url
    other = page.context.new_page()
    other.goto(page.url)
    assert wait_state(other, "synthesised", "error") == "synthesised", other.text_content("#error")
    got = other.evaluate("viewer.state.synth.doc.grasps.map(g => g.wrist)")
    assert got == [g["wrist"] for g in grasps]
    assert other.is_checked("#hand-on")


def test_a_bad_count_is_the_services_problem(page: Page, server: LiveServer) -> None:
    page.goto(server.base_url + "/viewer?mesh=demo&hand=demo-hand&synthesize=0")
    assert wait_state(page, "error", "synthesised") == "error"
    error = str(page.text_content("#error"))
    assert "422" in error and "count" in error, error
    assert page.evaluate("viewer.state.synth") is None
