"""The viewer's Load panel (issue 24) in headless Chromium against a real ``grasp-planner
serve``: the selected grasp's contact forces (``POST /v1/forces``) drawn as arrows in newtons
to the legend's scale, re-solved for another grasp, and an impossible load named, not drawn."""

from __future__ import annotations

import colorsys
import json
import re
from typing import Any
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pytest
from live_server import LiveServer
from playwright.sync_api import Page
from test_viewer import TIMEOUT_MS, api, demo_link, stage_pixels

from planner.geometry.objects import torus1225
from service.cli import main as cli_main

MASS = 0.3  # kg, the mug
SHARE = 0.3  # the largest arrow over the object's bounding-box diagonal (viewer.js FORCE_SHARE)


def diagonal() -> float:
    v = np.asarray(torus1225().vertices)
    return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))


def forces_state(page: Page, rank: int) -> str:
    """Wait until the forces of grasp ``rank`` are answered; their state (drawn, infeasible,
    error)."""
    page.wait_for_function(
        """rank => ['drawn', 'infeasible', 'error'].includes(document.body.dataset.forces)
          && viewer.state.forces && viewer.state.forces.grasp === rank""",
        arg=rank,
        timeout=TIMEOUT_MS,
    )
    return str(page.evaluate("document.body.dataset.forces"))


def set_load(page: Page, mass: str, max_force: str = "") -> None:
    page.fill("#load [name=mass]", mass)
    page.fill("#load [name=max_force]", max_force)
    page.dispatch_event("#load", "change")


def details(page: Page) -> dict[str, str]:
    terms = page.locator("#details dt").all_text_contents()
    return dict(zip(terms, page.locator("#details dd").all_text_contents(), strict=True))


def arrow_pixels(page: Page) -> int:
    """Pixels of the arrows' violet (viewer.js FORCE_RGB, hue 262) on the 3D view."""
    rgb = stage_pixels(page).reshape(-1, 3).astype(float) / 255.0
    uniq, inverse = np.unique(rgb, axis=0, return_inverse=True)
    hsv = np.array([colorsys.rgb_to_hsv(*p) for p in uniq])[inverse.ravel()]
    h, s, v = hsv[:, 0] * 360, hsv[:, 1], hsv[:, 2]
    return int(np.count_nonzero((s > 0.5) & (v > 0.3) & (h >= 250) & (h <= 275)))


def check_arrows(page: Page, server: LiveServer, rank: int) -> dict[str, Any]:
    """The drawn arrows are the server's forces for grasp ``rank`` at its contacts, to the
    page's stated scale; returns the server's answer."""
    plan = page.evaluate("viewer.state.plan")
    g = plan["grasps"][rank - 1]
    body = page.evaluate("viewer.state.forces.body")
    # what was asked: the plan's fixed contacts and this grasp's, the plan's friction law
    contacts = [*plan["fixed_contacts"], g]
    asked = [{"position": c["position"], "normal": c["normal"]} for c in contacts]
    assert body["contacts"] == asked
    assert body["load"] == {"mass_kg": MASS}
    # the plan went with the same load: its grasp carries the grip force, not asked again
    assert page.evaluate("viewer.state.request.load") == {"mass_kg": MASS}
    assert body["grip"] is False and "grip_force" in g
    assert (body["friction"], body["cone_edges"]) == (0.5, 8)
    assert body["friction_model"] == plan["friction_model"]
    assert body["torsional_friction"] == plan["torsional_friction"]
    doc = api(server, "/v1/forces", {**body, "grip": True})  # the same question, by the test
    assert g["grip_force"] == pytest.approx(doc["grip"]["force"], rel=1e-4)  # two server paths
    assert doc["feasible"] and doc["status"] == "optimal"
    forces = np.array(doc["forces"])
    scale = page.evaluate("viewer.state.forces.scale")  # metres per newton
    drawn = page.evaluate("viewer.forcesDrawn()")
    assert len(drawn) == len(contacts) == len(forces)  # one arrow per contact
    for arrow, c, f in zip(drawn, doc["contacts"], forces, strict=True):
        assert arrow["meshes"] == (2 if np.linalg.norm(f) > 0 else 0)  # a shaft and a head
        assert np.allclose(arrow["origin"], c["position"], atol=1e-6)  # float32 matrices
        assert np.allclose(np.subtract(arrow["tip"], arrow["origin"]), f * scale, atol=1e-6)
    # the scale: the largest arrow is SHARE of the object's size, and the legend says it
    tips, origins = (np.array([a[k] for a in drawn]) for k in ("tip", "origin"))
    lengths = np.linalg.norm(tips - origins, axis=1)
    assert lengths.max() == pytest.approx(SHARE * diagonal(), rel=1e-5)
    legend = str(page.text_content("#forces-legend"))
    largest = float(np.linalg.norm(forces, axis=1).max())
    assert f"grasp {rank} · 1 N = {scale * 1e3:.3g} mm · largest {largest:.3f} N" in legend
    # the numbers in the details
    values = details(page)
    shown = [float(x) for x in values["normal forces"].removesuffix(" N").split(", ")]
    assert shown == pytest.approx(doc["normal_forces"], abs=5e-4)
    assert values["largest normal force"] == f"{doc['objective']:.3f} N"
    assert values["arrows"] == f"1 N = {scale * 1e3:.3g} mm"
    assert values["grip force"] == f"{g['grip_force']:.3f} N (every direction)"
    return doc


def test_a_load_draws_the_selected_grasp_s_forces_as_arrows(page: Page, server: LiveServer) -> None:
    page.goto(demo_link(server))
    page.wait_for_function("document.body.dataset.state === 'planned'", timeout=TIMEOUT_MS)
    page.locator("#grasps tbody tr[data-rank='4']").click()  # in sight of the default camera
    page.wait_for_timeout(300)
    assert page.evaluate("document.body.dataset.forces") == "off"  # no mass: no forces
    assert page.evaluate("viewer.forcesDrawn()") == []
    before = arrow_pixels(page)
    set_load(page, str(MASS))
    assert forces_state(page, 4) == "drawn", page.text_content("#error")
    first = check_arrows(page, server, 4)
    page.wait_for_timeout(300)
    assert arrow_pixels(page) > before + 400, before  # the arrows are on the screen
    assert parse_qs(urlsplit(page.url).query)["mass"] == [str(MASS)]
    # another grasp: solved again, drawn again
    page.locator("#grasps tbody tr[data-rank='2']").click()
    assert forces_state(page, 2) == "drawn", page.text_content("#error")
    second = check_arrows(page, server, 2)
    assert not np.allclose(second["forces"], first["forces"], atol=1e-3)
    assert second["contacts"][-1]["position"] != first["contacts"][-1]["position"]
    # no mass: the arrows go
    set_load(page, "")
    page.wait_for_function("document.body.dataset.forces === 'off'", timeout=TIMEOUT_MS)
    assert page.evaluate("viewer.forcesDrawn()") == []
    assert page.locator("#forces-legend").count() == 0
    assert "mass" not in parse_qs(urlsplit(page.url).query)


def test_the_address_reproduces_the_load(page: Page, server: LiveServer) -> None:
    page.goto(demo_link(server) + f"&mass={MASS}&max_force=20")
    assert forces_state(page, 1) == "drawn", page.text_content("#error")
    assert page.input_value("#load [name=mass]") == str(MASS)
    assert page.input_value("#load [name=max_force]") == "20"
    body = page.evaluate("viewer.state.forces.body")
    assert body["max_force"] == 20 and body["payload"] is False  # the plan has it
    assert page.evaluate("viewer.state.request.max_force") == 20
    g = page.evaluate("viewer.state.plan.grasps[0]")
    doc = api(server, "/v1/forces", {**body, "payload": True})
    assert page.evaluate("viewer.forcesDrawn().length") == len(doc["forces"])
    assert g["payload"] == pytest.approx(doc["payload"]["mass_kg"], rel=1e-4)
    values = details(page)
    assert values["load"] == f"{MASS:.3f} kg, gravity \N{MINUS SIGN}z, ≤ 20.00 N per finger"
    worst = ", ".join(f"{x:.2f}" for x in g["payload_direction"])
    assert values["payload"] == f"{g['payload']:.3f} kg (worst direction ({worst}))"
    # ranked by payload: the plan's order
    page.select_option("#params [name=rank_by]", "payload")
    page.wait_for_function(
        "viewer.state.request.rank_by === 'payload' && document.body.dataset.state === 'planned'",
        timeout=TIMEOUT_MS,
    )
    payloads = page.evaluate("viewer.state.plan.grasps.map(g => g.payload)")
    assert payloads == sorted(payloads, reverse=True)
    assert "rank_by=payload" in page.url


def test_the_cli_s_viewer_link_carries_the_load(  # type: ignore[no-untyped-def]
    page: Page, server: LiveServer, capsys
) -> None:
    argv = ["demo", "--mass", str(MASS), "--max-force", "20", "--json", "--quiet"]
    assert cli_main([*argv, "--viewer", server.base_url]) == 0
    out = capsys.readouterr()
    doc = json.loads(out.out)
    link = re.search(r"viewer: (\S+)", out.err)
    assert link is not None, out.err
    query = parse_qs(urlsplit(link.group(1)).query)
    assert (query["mass"], query["max_force"]) == ([str(MASS)], ["20.0"])
    page.goto(link.group(1))
    assert forces_state(page, 1) == "drawn", page.text_content("#error")
    shown = page.evaluate("viewer.state.plan.grasps")
    assert [g["grip_force"] for g in shown] == pytest.approx(
        [g["grip_force"] for g in doc["grasps"]]
    )
    assert [g["payload"] for g in shown] == pytest.approx([g["payload"] for g in doc["grasps"]])


def test_an_impossible_load_is_named_and_not_drawn(page: Page, server: LiveServer) -> None:
    page.goto(demo_link(server) + f"&mass={MASS}")
    assert forces_state(page, 1) == "drawn", page.text_content("#error")
    assert page.evaluate("viewer.forcesDrawn().length") == 4
    # fingers of 0.01 N cannot hold 300 g: the server says infeasible, with a certificate
    set_load(page, str(MASS), "0.01")
    page.wait_for_function("viewer.state.forces.body.max_force === 0.01", timeout=TIMEOUT_MS)
    assert forces_state(page, 1) == "infeasible"
    doc = api(server, "/v1/forces", page.evaluate("viewer.state.forces.body"))
    assert doc["status"] == "infeasible" and doc["certificate"] is not None
    assert max(doc["certificate"]["bound_multipliers"]) > 0  # the finger limit is what fails
    assert page.evaluate("viewer.forcesDrawn()") == []
    message = "Grasp 1 cannot hold 0.300 kg: not with at most 0.01 N per finger"
    assert message in str(page.text_content("#forces-legend"))
    assert message in details(page)["forces"]
    page.wait_for_timeout(300)
    assert arrow_pixels(page) < 50


def test_a_bad_mass_is_the_service_s_problem(page: Page, server: LiveServer) -> None:
    page.goto(demo_link(server))
    page.wait_for_function("document.body.dataset.state === 'planned'", timeout=TIMEOUT_MS)
    set_load(page, "-1")  # the plan goes with the load: its 422 names the field
    page.wait_for_function("document.body.dataset.state === 'error'", timeout=TIMEOUT_MS)
    error = str(page.text_content("#error"))
    assert "422" in error and "load.mass_kg" in error
    page.wait_for_function(
        "document.querySelector('#load [name=mass]').closest('label').classList.contains('bad')",
        timeout=TIMEOUT_MS,
    )
    assert page.evaluate("viewer.forcesDrawn()") == []
    # corrected, it plans again (the failed plan left none to replan from)
    set_load(page, str(MASS))
    page.wait_for_function("document.body.dataset.state === 'planned'", timeout=TIMEOUT_MS)
    assert page.locator("#load .bad").count() == 0
