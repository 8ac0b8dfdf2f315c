"""The documentation site (mkdocs.yml, docs/): it builds with ``mkdocs build --strict`` (the
figures drawn from docs/data by docs/plots.py on the way), a broken link, anchor or API
reference fails that build, the built pages load nothing from another host, the API reference
covers ``planner.__all__``, and in a browser (headless Chromium, tests/browser.py) against a
local static server the pages show their content, the API signature of ``plan`` and the
figures, and search works offline.

The Python examples of the pages are run by ``tests/docs_site/test_readme.py``.
"""

from __future__ import annotations

import functools
import http.server
import os
import re
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from browser import chromium
from doc_pages import DOCS, ROOT
from playwright.sync_api import Browser, Page

import planner

TIMEOUT_MS = 30_000
ENV = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "PYTHONPATH": str(ROOT)}


def _build(config: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "-d", str(out)],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site, built strictly from the repository's mkdocs.yml into a temp dir."""
    out = tmp_path_factory.mktemp("site")
    built = _build(ROOT / "mkdocs.yml", out)
    assert built.returncode == 0, built.stderr
    return out


def test_the_site_builds_with_its_figures(site: Path) -> None:
    for name in ("table1", "synthesis", "load"):
        png = site / "img" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    assert (site / "index.html").exists() and (site / "reference" / "planning" / "index.html")
    assert not list(site.rglob("*.py")), "docs/*.py are excluded from the site"


def test_the_site_loads_nothing_from_another_host(site: Path) -> None:
    """Offline: no script, stylesheet, image or font from a CDN or Google Fonts."""
    pages = list(site.rglob("*.html"))
    assert len(pages) > 25
    for path in pages:
        html = path.read_text()
        for tag in re.findall(r"<(?:script|link|img|iframe|source)\b[^>]*>", html):
            if re.search(r'\brel="(?:canonical|alternate)"', tag):
                continue  # names the page, loads nothing
            for url in re.findall(r'\b(?:src|href)="([^"]+)"', tag):
                assert not re.match(r"(?:[a-z]+:)?//", url), f"{path}: {tag}"
        assert "fonts.googleapis" not in html and "fonts.gstatic" not in html, path
    for css in site.rglob("*.css"):
        assert not re.search(r"@import\s+url\(\s*['\"]?(?:https?:)?//", css.read_text()), css


def test_the_api_reference_covers_the_public_api(site: Path) -> None:
    """Every name of ``planner.__all__`` has its entry (``::: planner.NAME``), rendered."""
    text = "".join(p.read_text() for p in (DOCS / "reference").glob("*.md"))
    listed = set(re.findall(r"^::: planner\.(\w+)$", text, flags=re.M)) - {"errors"}
    assert listed == set(planner.__all__), listed ^ set(planner.__all__)
    html = "".join(p.read_text() for p in (site / "reference").rglob("*.html"))
    for name in planner.__all__:
        assert f'id="planner.{name}"' in html, name


# ------------------------------------------------------------------- the strict build fails


def _project(tmp: Path, page: str) -> Path:
    """A copy of the site's configuration over one page ``page`` (in ``tmp/docs``)."""
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    (tmp / "docs").mkdir()
    (tmp / "docs" / "index.md").write_text(page)
    (tmp / "docs" / "other.md").write_text("# Other\n\n## A section\n\nText.\n")
    config.update(docs_dir=str(tmp / "docs"), nav=["index.md", "other.md"], hooks=[])
    config["plugins"][1]["mkdocstrings"]["handlers"]["python"]["paths"] = [str(ROOT)]
    path = tmp / "mkdocs.yml"
    path.write_text(yaml.safe_dump(config))
    return path


GOOD = "# Index\n\n[other](other.md), [its section](other.md#a-section)\n\n::: planner.plan\n"


@pytest.mark.parametrize(
    "fault, message",
    [
        (None, None),
        ("[nowhere](no-such-page.md)", "no-such-page.md"),
        ("[a lost section](other.md#no-such-section)", "no-such-section"),
        ("::: planner.no_such_thing", "planner.no_such_thing"),
    ],
    ids=["as-is", "missing-page", "missing-anchor", "bad-api-reference"],
)
def test_a_broken_reference_fails_the_strict_build(
    tmp_path: Path, fault: str | None, message: str | None
) -> None:
    page = GOOD if fault is None else f"{GOOD}\n{fault}\n"
    built = _build(_project(tmp_path, page), tmp_path / "site")
    if fault is None:
        assert built.returncode == 0, built.stderr
        assert 'id="planner.plan"' in (tmp_path / "site" / "index.html").read_text()
    else:
        assert built.returncode != 0, built.stderr
        assert message in built.stderr, built.stderr


# ------------------------------------------------------------------------------- in a browser


@pytest.fixture(scope="module")
def served(site: Path) -> Iterator[str]:
    """The built site from a static server on 127.0.0.1 (a free port): its base URL."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, format: str, *args: Any) -> None:
            pass

    handler = functools.partial(Quiet, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with chromium() as b:
        yield b


@pytest.fixture
def page(browser: Browser, served: str) -> Iterator[Page]:
    """A page that fails its test on a script error or a request to any other host."""
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    p = context.new_page()
    errors: list[str] = []
    foreign: list[str] = []
    p.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    p.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    p.on("request", lambda r: None if r.url.startswith(served + "/") else foreign.append(r.url))
    try:
        yield p
        assert not errors, errors
        assert not foreign, f"the site asked other hosts: {foreign}"
    finally:
        context.close()


def _loaded(page: Page, selector: str) -> int:
    """The naturalWidth of the image ``selector`` once it has loaded (0: broken)."""
    image = page.locator(selector)
    image.scroll_into_view_if_needed(timeout=TIMEOUT_MS)
    page.wait_for_function(
        "el => el.complete", arg=image.element_handle(timeout=TIMEOUT_MS), timeout=TIMEOUT_MS
    )
    return int(image.evaluate("el => el.naturalWidth"))


def test_the_index_page_in_a_browser(page: Page, served: str) -> None:
    page.goto(served + "/")
    assert page.locator("article h1").first.inner_text().strip(" ¶\n") == "grasp-planner"
    assert "force closure" in page.locator("article").inner_text()
    nav = page.locator("nav.md-nav--primary").inner_text()
    for entry in ("Getting started", "Synthesis", "REST service", "Benchmarks", "API reference"):
        assert entry in nav, nav
    assert _loaded(page, 'article img[src$="screenshots/viewer.png"]') > 0


def test_the_api_reference_shows_the_signature_of_plan(page: Page, served: str) -> None:
    page.goto(served + "/reference/planning/")
    heading = page.locator('[id="planner.plan"]')
    assert heading.inner_text().strip().startswith("plan")
    signature = page.locator(".doc-signature").first.inner_text()
    assert signature.startswith("plan(") and "friction: float = 0.5" in signature, signature
    assert "method: Literal" in signature and "top_k" in signature, signature
    body = page.locator("article").inner_text()
    assert "Parameters" in body and "PlanResult" in body


def test_a_figure_of_the_benchmarks_loads(page: Page, served: str) -> None:
    page.goto(served + "/benchmarks/table1/")
    assert "Table I" in page.locator("article h1").first.inner_text()
    assert _loaded(page, 'article img[src$="img/table1.png"]') > 0
    page.goto(served + "/reliability/")
    assert _loaded(page, 'article img[src$="img/load.png"]') > 0


def test_search_works_offline(page: Page, served: str) -> None:
    page.goto(served + "/")
    query = page.locator("input.md-search__input")
    query.click()
    # as a person does: wait for the box to say it is ready ("Initializing search" until the
    # search worker has read its index), then type key by key (a value set at once, as
    # fill() does, is searched only if it is there before the index is read)
    page.wait_for_function(
        "() => { const m = document.querySelector('.md-search-result__meta');"
        " return m !== null && m.textContent.trim() === 'Type to start searching'; }",
        timeout=TIMEOUT_MS,
    )
    query.press_sequentially("certificate")
    first = page.locator(".md-search-result__item").first
    first.wait_for(timeout=TIMEOUT_MS)
    assert "ertificate" in page.locator(".md-search-result").inner_text()
