"""The /docs page in a real browser (headless Chromium, tests/browser.py) against a real
server (tests/live_server.py), used the way a person uses it: every operation of the OpenAPI
document is on the page, and "Try it out" then "Execute" on the built-in examples, and an upload
through the form, answer on the page.

Every test also checks that the page raised no script error and asked nothing of any other
host (the page must work in an offline lab). A missing browser fails these tests; it never
skips them.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx2
import pytest
from browser import chromium
from live_server import LiveServer, shared_server
from playwright.sync_api import Browser, Locator, Page

from planner.geometry.objects import box602
from service.models import FC_EXAMPLES, GRASPS_EXAMPLES, PLAN_EXAMPLES

TIMEOUT_MS = 30_000


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with shared_server(log_dir=tmp_path_factory.mktemp("server")) as live:
        yield live


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with chromium() as b:
        yield b


@pytest.fixture(scope="module")
def document(server: LiveServer) -> dict[str, Any]:
    r = httpx2.get(server.base_url + "/openapi.json", timeout=30.0)
    assert r.status_code == 200
    doc: dict[str, Any] = r.json()
    return doc


@pytest.fixture(scope="module")
def mesh_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The 1200-face box as an STL and an OBJ file, as a user would pick them."""
    d = tmp_path_factory.mktemp("meshes")
    box = box602()
    stl, obj = d / "box.stl", d / "box.obj"
    stl.write_bytes(bytes(box.export(file_type="stl")))
    obj.write_text(str(box.export(file_type="obj")))
    return {"stl": stl, "obj": obj}


@dataclass
class DocsPage:
    """The docs page, opened, with what it did that it should not."""

    page: Page
    base_url: str
    errors: list[str] = field(default_factory=list)
    foreign: list[str] = field(default_factory=list)
    #: statuses a test provokes on purpose (Chromium logs each as a console error)
    expected_statuses: set[int] = field(default_factory=set)

    def operation(self, tag: str, operation_id: str) -> Locator:
        """An operation's block, expanded, with "Try it out" pressed."""
        op = self.page.locator(f"#operations-{tag}-{operation_id}")
        op.locator(".opblock-summary").click()
        op.locator("button.try-out__btn").click()
        op.locator("button.execute").wait_for(timeout=TIMEOUT_MS)
        return op

    def execute(self, op: Locator, path: str) -> tuple[int, Any]:
        """Press Execute; wait for the answer to reach the page; return the status code and
        the body as the page shows them."""
        with self.page.expect_response(
            lambda r: r.url.split("?")[0] == self.base_url + path, timeout=TIMEOUT_MS
        ) as answer:
            op.locator("button.execute").click()
        status = answer.value.status
        # the page renders the answer after it arrives: wait for this status in its table
        cell = op.locator(".live-responses-table .response .response-col_status").first
        cell.wait_for(timeout=TIMEOUT_MS)
        self.page.wait_for_function(
            "([el, s]) => el.textContent.trim() === s",
            arg=[cell.element_handle(), str(status)],
            timeout=TIMEOUT_MS,
        )
        shown = op.locator(".live-responses-table .response-col_description pre").first
        return int(cell.text_content() or "0"), json.loads(shown.text_content() or "null")

    def check_clean(self) -> None:
        provoked = tuple(
            f"console error: Failed to load resource: the server responded with a status of {s} "
            for s in self.expected_statuses
        )
        errors = [e for e in self.errors if not (provoked and e.startswith(provoked))]
        assert not errors, errors
        assert not self.foreign, f"the page asked other hosts: {self.foreign}"


@pytest.fixture
def docs(browser: Browser, server: LiveServer) -> Iterator[DocsPage]:
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    opened = DocsPage(page, server.base_url)
    page.on("pageerror", lambda e: opened.errors.append(f"page error: {e}"))
    page.on(
        "console",
        lambda m: (
            opened.errors.append(f"console {m.type}: {m.text}") if m.type == "error" else None
        ),
    )
    page.on(
        "request",
        lambda r: None if r.url.startswith(server.base_url + "/") else opened.foreign.append(r.url),
    )
    page.goto(server.base_url + "/docs")
    page.locator(".opblock").first.wait_for(timeout=TIMEOUT_MS)
    try:
        yield opened
        opened.check_clean()
    finally:
        context.close()


def _operations(document: dict[str, Any]) -> set[tuple[str, str, str]]:
    return {
        (method.upper(), path, op["summary"])
        for path, item in document["paths"].items()
        for method, op in item.items()
    }


def test_every_operation_is_rendered(docs: DocsPage, document: dict[str, Any]) -> None:
    page = docs.page
    assert "Unable to render this definition" not in (page.text_content("body") or "")
    assert page.locator(".swagger-ui .errors-wrapper").count() == 0
    shown = set(
        tuple(row)
        for row in page.eval_on_selector_all(
            ".opblock",
            """els => els.map(o => [
                o.querySelector('.opblock-summary-method').textContent.trim(),
                o.querySelector('.opblock-summary-path').getAttribute('data-path'),
                o.querySelector('.opblock-summary-description').textContent.trim()])""",
        )
    )
    assert shown == _operations(document)
    assert len(shown) >= 8
    title = page.locator(".info .title").text_content() or ""
    assert title.startswith("grasp-planner") and "OAS 3.1" in title
    # the problem types table of the description
    info = page.locator(".info").text_content() or ""
    for kind in ("malformed-body", "unknown-mesh", "invalid-input", "overloaded", "deadline"):
        assert kind in info


def test_try_it_out_plan_shows_grasps(docs: DocsPage, server: LiveServer) -> None:
    op = docs.operation("planning", "plan")
    status, body = docs.execute(op, "/v1/plan")
    assert status == 200
    assert 1 <= len(body["grasps"]) <= PLAN_EXAMPLES["demo"]["value"]["top_k"]
    assert [g["rank"] for g in body["grasps"]] == list(range(1, len(body["grasps"]) + 1))
    # the page shows the service's answer to the built-in example, as curl would get it
    direct = httpx2.post(server.base_url + "/v1/plan", json=PLAN_EXAMPLES["demo"]["value"])
    assert [g["candidate"] for g in body["grasps"]] == [
        g["candidate"] for g in direct.json()["grasps"]
    ]


@pytest.mark.parametrize("example", ["inline-arrays", "inline-file"])
def test_try_it_out_plan_inline_mesh_examples(
    docs: DocsPage, server: LiveServer, example: str
) -> None:
    """The examples menu of the request body offers the inline mesh forms; they run too."""
    op = docs.operation("planning", "plan")
    op.locator(".opblock-section-request-body select.examples-select-element").select_option(
        example
    )
    status, body = docs.execute(op, "/v1/plan")
    assert status == 200 and body["grasps"], body
    direct = httpx2.post(server.base_url + "/v1/plan", json=PLAN_EXAMPLES[example]["value"])
    assert body == {**direct.json(), "timings_ms": body["timings_ms"]}


def test_try_it_out_force_closure(docs: DocsPage) -> None:
    op = docs.operation("planning", "forceClosure")
    status, body = docs.execute(op, "/v1/force-closure")
    assert status == 200
    assert body["force_closure"] is True and body["epsilon"] > 0 and body["margin"] > 0
    # the default friction law is Coulomb: a certificate of contact forces, one per contact,
    # each strictly inside its cone, and an upper bound of the epsilon
    assert body["friction_model"] == "coulomb"
    assert body["epsilon_upper"] >= body["epsilon"]
    contacts = FC_EXAMPLES["demo"]["value"]["contacts"]
    assert len(contacts) == 4
    assert len(body["certificate"]["forces"]) == len(contacts)
    assert min(body["certificate"]["slack"]) > 0


def test_try_it_out_grasps(docs: DocsPage, server: LiveServer) -> None:
    """The synthesis example runs from the page: whole grasps of the demo torus, the same as
    curl gets (the example ends on its own, well within its time budget: deterministic)."""
    op = docs.operation("planning", "grasps")
    status, body = docs.execute(op, "/v1/grasps")
    example = GRASPS_EXAMPLES["demo"]["value"]
    assert status == 200, body
    assert len(body["grasps"]) == example["count"], body["warnings"]
    assert all(len(g["contacts"]) == example["fingers"] for g in body["grasps"])
    direct = httpx2.post(server.base_url + "/v1/grasps", json=example, timeout=120.0).json()
    assert body == {**direct, "timings_ms": body["timings_ms"]}


def _upload(docs: DocsPage, path: Path, **query: str) -> tuple[int, Any]:
    op = docs.operation("meshes", "uploadMesh")
    assert op.locator("select.content-type").first.input_value() == "multipart/form-data"
    for name, value in query.items():
        op.locator(f"tr[data-param-name='{name}'] select").select_option(value)
    op.locator("input[type=file]").set_input_files(str(path))
    return docs.execute(op, "/v1/meshes")


def test_upload_an_stl_through_the_form(docs: DocsPage, mesh_files: dict[str, Path]) -> None:
    status, body = _upload(docs, mesh_files["stl"])
    assert status == 201, body
    assert body["faces"] == 1200 and body["watertight"] and abs(body["volume"] - 1e-3) < 1e-9


def test_upload_an_obj_with_the_form_defaults(docs: DocsPage, mesh_files: dict[str, Path]) -> None:
    """The form's defaults once sent format=stl with every file: an OBJ came back 422."""
    status, body = _upload(docs, mesh_files["obj"])
    assert status == 201, body
    assert body["faces"] == 1200 and abs(body["volume"] - 1e-3) < 1e-9


def test_upload_in_millimetres(docs: DocsPage, mesh_files: dict[str, Path]) -> None:
    status, body = _upload(docs, mesh_files["obj"], units="mm")
    assert status == 201, body
    assert body["extents"] == pytest.approx([1e-4] * 3, rel=1e-6)


def test_upload_with_a_conflicting_format_names_both(
    docs: DocsPage, mesh_files: dict[str, Path]
) -> None:
    docs.expected_statuses.add(422)
    status, body = _upload(docs, mesh_files["obj"], format="stl")
    assert status == 422 and body["field"] == "format", body
    assert "'stl'" in body["detail"] and "the file name 'box.obj' says 'obj'" in body["detail"]
