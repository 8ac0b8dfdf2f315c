"""Headless Chromium for the tests that look at a page the way a person does.

A plain helper module (like ``live_server``): the browser tests import :func:`chromium`. The
browser is Debian's ``chromium`` (``make test`` installs it through apt when it is missing);
Playwright for Python drives it with ``executable_path``, because Playwright cannot download its
own browser build here. A missing browser is a failure, never a silent skip.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from playwright.sync_api import Browser, sync_playwright

#: where Debian puts the browser; ``GRASP_TEST_CHROMIUM`` overrides it
CHROMIUM = os.environ.get("GRASP_TEST_CHROMIUM", "/usr/bin/chromium")

#: flags for a closed network: without the background-networking ones Chromium keeps trying
#: (and failing) to reach the internet at every start
BASE_ARGS = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
#: the viewer tests' window (tests/test_service/http/conftest.py)
VIEWPORT = {"width": 1280, "height": 800}
#: software WebGL (SwiftShader), for pages that draw with three.js
WEBGL_ARGS = ("--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist")


def chromium_path() -> str:
    """The browser's executable; raises with the install command when it is missing."""
    path = Path(CHROMIUM)
    if not path.exists() and shutil.which("chromium") is None:
        raise RuntimeError(
            f"headless browser tests need Chromium at {CHROMIUM}; install it with "
            "`apt-get install -y chromium` (make test does this as root)"
        )
    return str(path) if path.exists() else str(shutil.which("chromium"))


@contextlib.contextmanager
def chromium(webgl: bool = False) -> Iterator[Browser]:
    """A headless Chromium browser (WebGL in software when ``webgl``), closed on exit."""
    args = [*BASE_ARGS, *(WEBGL_ARGS if webgl else ())]
    if webgl:
        args.remove("--disable-gpu")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), headless=True, args=args)
        try:
            yield browser
        finally:
            browser.close()
