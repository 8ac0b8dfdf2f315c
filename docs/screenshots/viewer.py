"""Make docs/screenshots/viewer.png: the viewer showing the demo plan (the README's figure).

    python docs/screenshots/viewer.py [--out docs/screenshots/viewer.png]

Starts ``grasp-planner serve`` on a free port (tests/live_server.py), opens ``/viewer/demo`` in
headless Chromium with software WebGL (tests/browser.py), waits for the plan, selects grasp 4
(its finger is in sight from the default camera) and saves a 1280 x 800 screenshot.
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))

from browser import chromium  # noqa: E402
from live_server import start_server  # noqa: E402
from PIL import Image  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=str(ROOT / "docs/screenshots/viewer.png"))
    parser.add_argument("--select", type=int, default=4, help="rank of the grasp to select")
    args = parser.parse_args()
    server = start_server()
    try:
        with chromium(webgl=True) as browser:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(server.base_url + "/viewer/demo")
            page.wait_for_function(
                "['planned', 'error'].includes(document.body.dataset.state)", timeout=60_000
            )
            if page.evaluate("document.body.dataset.state") != "planned":
                print(page.text_content("#error"), file=sys.stderr)
                return 1
            page.locator(f"#grasps tbody tr[data-rank='{args.select}']").click()
            page.wait_for_timeout(500)
            png = page.screenshot()
    finally:
        server.stop()
    Image.open(io.BytesIO(png)).convert("RGB").save(args.out, optimize=True)
    print(f"{args.out}: {Path(args.out).stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
