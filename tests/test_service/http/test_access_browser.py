"""Tokens in the browser, against a real ``grasp-planner serve`` with ``GRASP_API_TOKENS``: the
docs page's Authorize button (headless Chromium, tests/browser.py) and the viewer's token
prompt (with software WebGL), used the way a person uses them. The server lets each client
have one request going (``GRASP_CLIENT_CONCURRENCY=1``), so the viewer, which opens a mesh
with two requests at once, also meets a 429 and must wait and retry as it is told."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from browser import chromium
from live_server import LiveServer, start_server
from playwright.sync_api import Browser, BrowserContext, Page

from planner.geometry.objects import box602
from service.models import DEMO_PLAN

RW = "rw-token-0123456789abcdef"
RO = "ro-token-fedcba9876543210"
WRONG = "not-a-token-of-this-service-42"
TIMEOUT_MS = 60_000


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    live = start_server(
        env={"GRASP_API_TOKENS": f"{RW} rw alice, {RO} ro viewer", "GRASP_CLIENT_CONCURRENCY": "1"},
        log_dir=tmp_path_factory.mktemp("server"),
    )
    try:
        yield live
    finally:
        live.stop()
        log = live.stderr(10**6)
        for secret in (RW, RO, WRONG):
            assert secret not in log


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with chromium(webgl=True) as b:
        yield b


@pytest.fixture
def context(browser: Browser) -> Iterator[BrowserContext]:
    ctx = browser.new_context(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    ctx.on("weberror", lambda e: errors.append(str(e.error)))
    try:
        yield ctx
    finally:
        ctx.close()
    assert not errors, errors


# ------------------------------------------------------------------------------ /docs


def _execute(page: Page, op_id: str, path: str, base: str) -> tuple[int, Any, dict[str, str]]:
    """Execute the expanded operation; the status and body the page shows, and the headers
    the browser sent."""
    op = page.locator(f"[id$='-{op_id}']").first
    with page.expect_response(lambda r: r.url.split("?")[0] == base + path) as answer:
        op.locator("button.execute").click()
    sent = answer.value.request.all_headers()
    status = answer.value.status
    cell = op.locator(".live-responses-table .response .response-col_status").first
    page.wait_for_function(
        "([el, s]) => el.textContent.trim() === s",
        arg=[cell.element_handle(), str(status)],
        timeout=TIMEOUT_MS,
    )
    shown = op.locator(".live-responses-table .response-col_description pre").first
    return int(cell.text_content() or "0"), json.loads(shown.text_content() or "null"), sent


def _try_out(page: Page, tag: str, op_id: str) -> None:
    op = page.locator(f"#operations-{tag}-{op_id}")
    op.locator(".opblock-summary").click()
    op.locator("button.try-out__btn").click()
    op.locator("button.execute").wait_for(timeout=TIMEOUT_MS)


def _authorize(page: Page, token: str) -> None:
    page.locator(".auth-wrapper button.authorize").click()
    modal = page.locator(".modal-ux")
    modal.locator("#auth-bearer-value").fill(token)
    modal.locator("button.modal-btn.authorize").click()
    modal.locator("button.btn-done").click()
    modal.wait_for(state="detached")


def test_the_docs_page_authorize_button(
    context: BrowserContext, server: LiveServer, tmp_path: Path
) -> None:
    page = context.new_page()
    page.goto(server.base_url + "/docs")
    page.locator(".opblock").first.wait_for(timeout=TIMEOUT_MS)
    # every /v1 operation shows its lock; the health ones do not
    assert page.locator("#operations-planning-plan .authorization__btn").count() == 1
    assert page.locator("#operations-health-healthz .authorization__btn").count() == 0
    assert "press Authorize" in (page.text_content(".info") or "")
    # without a token: the 401 problem on the page
    _try_out(page, "planning", "plan")
    status, body, sent = _execute(page, "plan", "/v1/plan", server.base_url)
    assert status == 401 and body["type"].endswith("/unauthorized"), body
    assert "authorization" not in sent
    # a read-only token: plans, but may not upload
    _authorize(page, RO)
    assert "locked" in (page.locator(".auth-wrapper button.authorize").get_attribute("class") or "")
    status, body, sent = _execute(page, "plan", "/v1/plan", server.base_url)
    assert status == 200 and body["grasps"], body
    assert sent["authorization"] == f"Bearer {RO}"
    _try_out(page, "meshes", "uploadMesh")
    stl = tmp_path / "box.stl"
    stl.write_bytes(bytes(box602().export(file_type="stl")))
    page.locator("#operations-meshes-uploadMesh input[type=file]").set_input_files(str(stl))
    status, body, _ = _execute(page, "uploadMesh", "/v1/meshes", server.base_url)
    assert status == 403 and body["type"].endswith("/read-only-token"), body
    assert "the token 'viewer' is read-only" in body["detail"]
    # log out, authorize with the read-write token: the upload is stored
    page.locator(".auth-wrapper button.authorize").click()
    page.locator(".modal-ux button:has-text('Logout')").click()
    page.locator(".modal-ux button.btn-done").click()
    _authorize(page, RW)
    status, body, sent = _execute(page, "uploadMesh", "/v1/meshes", server.base_url)
    assert status == 201 and body["faces"] == 1200, body
    assert sent["authorization"] == f"Bearer {RW}"
    # the page keeps no token beyond itself
    assert page.evaluate("JSON.stringify(localStorage)") == "{}"


# ----------------------------------------------------------------------------- /viewer


def _wait_state(page: Page, *states: str) -> str:
    page.wait_for_function(
        "states => states.includes(document.body.dataset.state)",
        arg=list(states),
        timeout=TIMEOUT_MS,
    )
    return str(page.evaluate("document.body.dataset.state"))


def _demo(server: LiveServer) -> str:
    from service.http.viewer import viewer_query

    return f"{server.base_url}/viewer?{viewer_query(DEMO_PLAN)}"


def _answer_prompt(page: Page, token: str) -> None:
    dialog = page.locator("#auth")
    dialog.wait_for(state="visible", timeout=TIMEOUT_MS)
    page.fill("#auth-token", token)
    page.click("#auth-ok")


def test_the_viewer_asks_for_a_token_and_keeps_it_for_the_session(
    context: BrowserContext, server: LiveServer, tmp_path: Path
) -> None:
    page = context.new_page()
    sent: list[str | None] = []
    page.on(
        "request",
        lambda r: sent.append(r.headers.get("authorization")) if "/v1/" in r.url else None,
    )
    statuses: list[int] = []
    page.on("response", lambda r: statuses.append(r.status) if "/v1/" in r.url else None)
    page.goto(_demo(server))
    # the service answers 401: one prompt (for the two requests that opened the mesh)
    page.locator("#auth").wait_for(state="visible", timeout=TIMEOUT_MS)
    assert "needs a token" in (page.text_content("#auth-detail") or "")
    assert page.locator("#auth[open]").count() == 1
    # a wrong token: asked again, saying so
    _answer_prompt(page, WRONG)
    page.wait_for_function(
        "document.getElementById('auth-detail').textContent.startsWith('That token was refused')",
        timeout=TIMEOUT_MS,
    )
    assert page.locator("#auth").is_visible()
    # a read-only token: the plan from the address runs
    _answer_prompt(page, RO)
    assert _wait_state(page, "planned", "error") == "planned", page.text_content("#error")
    assert page.locator("#grasps tbody tr").count() == DEMO_PLAN["top_k"]
    assert not page.locator("#auth").is_visible()
    assert page.evaluate("sessionStorage.getItem('grasp-planner.token')") == RO
    assert page.evaluate("JSON.stringify(localStorage)") == "{}"
    assert RO not in page.url and WRONG not in page.url
    assert page.locator("#access").is_visible()
    assert f"Bearer {RO}" in sent and f"Bearer {WRONG}" in sent
    # the two requests that open a mesh race for a cap of 1: whether one of them meets a 429
    # (then waits Retry-After and retries) depends on timing, so the outcome is what is pinned:
    # the page planned above and its last request succeeded
    assert statuses[-1] == 200, statuses
    # a reload keeps it (same tab): no prompt
    page.reload()
    assert _wait_state(page, "planned", "error") == "planned"
    assert not page.locator("#auth").is_visible()
    # an upload with the read-only token: the 403 problem on the view
    stl = tmp_path / "box.stl"
    stl.write_bytes(bytes(box602().export(file_type="stl")))
    page.set_input_files("#file", str(stl))
    _wait_state(page, "error")
    assert (page.text_content("#error .title") or "").startswith(
        "Upload of box.stl: Read-only token (HTTP 403)"
    )
    assert "needs a read-write token" in (page.text_content("#error .detail") or "")
    # another tab (a new session) has no token: asked again
    other = context.new_page()
    other.goto(_demo(server))
    other.locator("#auth").wait_for(state="visible", timeout=TIMEOUT_MS)
    _answer_prompt(other, RW)
    assert _wait_state(other, "planned", "error") == "planned"
    other.set_input_files("#file", str(stl))
    other.wait_for_function(
        "document.body.dataset.state === 'ready' && viewer.state.meshId !== 'demo'",
        timeout=TIMEOUT_MS,
    )
    assert other.evaluate("viewer.state.summary.faces") == 1200
    # "forget it" drops the token: the next request asks again
    other.click("#forget-token")
    assert other.evaluate("sessionStorage.getItem('grasp-planner.token')") is None
    other.fill("#mesh-id", "demo")
    other.click("#mesh-form button")
    other.locator("#auth").wait_for(state="visible", timeout=TIMEOUT_MS)


def test_cancelling_the_prompt_shows_the_problem(
    context: BrowserContext, server: LiveServer
) -> None:
    page = context.new_page()
    page.goto(f"{server.base_url}/viewer")
    page.locator("#auth").wait_for(state="visible", timeout=TIMEOUT_MS)
    page.click("#auth-cancel")
    assert _wait_state(page, "error") == "error"
    assert page.text_content("#error .title") == "Mesh demo: Unauthorized (HTTP 401)"
    assert "Authorization: Bearer" in (page.text_content("#error .detail") or "")
    assert not page.locator("#auth").is_visible()
