"""The viewer tests' page: one live server per module (the shared one: planner workers are
costly to start), one WebGL Chromium per module, a fresh window per test that fails the test on
any JavaScript error. A module that needs its own server or browser defines the fixture."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from browser import VIEWPORT, chromium
from live_server import LiveServer, shared_server
from playwright.sync_api import Browser, Page


@pytest.fixture(scope="module")
def server() -> Iterator[LiveServer]:
    with shared_server() as s:
        yield s


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with chromium(webgl=True) as b:
        yield b


@pytest.fixture
def page(browser: Browser) -> Iterator[Page]:
    context = browser.new_context(viewport=VIEWPORT)
    p = context.new_page()
    errors: list[str] = []
    p.on("pageerror", lambda e: errors.append(str(e)))
    try:
        yield p
    finally:
        context.close()
    assert not errors, errors
