"""Take docs/screenshots/docs.png: the /docs page of a fresh service in headless Chromium.

    .venv/bin/python docs/screenshots/docs_page.py [OUT.png]

Starts ``grasp-planner serve`` on a free port (tests/live_server.py), opens /docs at 1100 px
wide with Playwright driving Debian's Chromium (tests/browser.py), waits until Swagger UI has
rendered every operation, and saves the whole page.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))

from browser import chromium  # noqa: E402
from live_server import start_server  # noqa: E402


def main(out: Path) -> None:
    server = start_server()
    try:
        with chromium() as browser:
            page = browser.new_page(viewport={"width": 1100, "height": 800})
            page.goto(server.base_url + "/docs")
            page.locator(".opblock").nth(7).wait_for(timeout=30_000)
            page.screenshot(path=str(out), full_page=True)
    finally:
        server.stop()
    print(f"wrote {out} ({out.stat().st_size // 1024} KB)")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "screenshots" / "docs.png")
