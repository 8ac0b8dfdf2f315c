"""Make docs/screenshots/viewer.png: the viewer showing the demo plan (the README's figure),
with ``--hand`` docs/screenshots/viewer-hand.png: the demo hand's plan, with ``--forces``
docs/screenshots/viewer-forces.png: the demo plan holding 300 g, the contact forces drawn, or
with ``--synthesis`` docs/screenshots/viewer-synthesis.png: whole grasps of the demo hand.

    python docs/screenshots/viewer.py [--out docs/screenshots/viewer.png]
    python docs/screenshots/viewer.py --hand [--select 3]
    python docs/screenshots/viewer.py --forces [--select 4]
    python docs/screenshots/viewer.py --synthesis [--select 2]

Starts ``grasp-planner serve`` on a free port (tests/live_server.py), opens ``/viewer/demo`` in
headless Chromium with software WebGL (tests/browser.py), waits for the plan, selects grasp 4
(its finger is in sight from the default camera) and saves a 1280 x 800 screenshot. With
``--hand``: the demo hand on the demo torus (``hand=demo-hand``, a table at z = -0.02 m), the
hand drawn in the selected grasp's configuration. With ``--forces``: ``mass=0.3`` in the address,
the selected grasp's forces (``POST /v1/forces``) drawn as arrows. With ``--synthesis``: five
whole grasps of the demo hand on the demo torus (``hand=demo-hand&synthesize=5``, the table),
the hand drawn in the selected grasp's configuration (its wrist and every joint).
"""

from __future__ import annotations

import argparse
import io
import sys
import urllib.request
from pathlib import Path
from urllib.parse import urlsplit

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))

from browser import chromium  # noqa: E402
from live_server import start_server  # noqa: E402
from PIL import Image  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", help="default docs/screenshots/viewer[-hand|-forces].png")
    parser.add_argument("--select", type=int, help="rank of the grasp to select (4; hand: 3)")
    parser.add_argument("--hand", action="store_true", help="the demo hand's plan")
    parser.add_argument("--forces", action="store_true", help="the demo plan holding 300 g")
    parser.add_argument("--synthesis", action="store_true", help="whole grasps of the demo hand")
    args = parser.parse_args()
    kind = (
        "hand" if args.hand else "forces" if args.forces else "synthesis" if args.synthesis else ""
    )
    name = f"viewer-{kind}.png" if kind else "viewer.png"
    out = args.out or str(ROOT / "docs/screenshots" / name)
    select = args.select or (3 if args.hand else 2 if args.synthesis else 4)
    path = "/viewer?mesh=demo&table=-0.02&hand=demo-hand" if args.hand else "/viewer/demo"
    if args.synthesis:
        path = "/viewer?mesh=demo&table=-0.02&hand=demo-hand&synthesize=5"
    done = "synthesised" if args.synthesis else "planned"
    server = start_server()
    try:
        if args.forces:  # the demo plan's address (a redirect), with the load
            with urllib.request.urlopen(server.base_url + path, timeout=30) as r:
                path = urlsplit(r.url)._replace(scheme="", netloc="").geturl() + "&mass=0.3"
        with chromium(webgl=True) as browser:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(server.base_url + path)
            page.wait_for_function(
                f"['{done}', 'error'].includes(document.body.dataset.state)", timeout=60_000
            )
            if page.evaluate("document.body.dataset.state") != done:
                print(page.text_content("#error"), file=sys.stderr)
                return 1
            page.locator(f"#grasps tbody tr[data-rank='{select}']").click()
            if args.hand or args.synthesis:
                page.wait_for_function(
                    f"viewer.state.hand.posed && viewer.state.hand.posed.grasp === {select}",
                    timeout=60_000,
                )
            if args.forces:
                page.wait_for_function(
                    f"viewer.state.forces && viewer.state.forces.grasp === {select}"
                    " && ['drawn', 'infeasible', 'error'].includes(document.body.dataset.forces)",
                    timeout=60_000,
                )
            page.wait_for_timeout(500)
            png = page.screenshot()
    finally:
        server.stop()
    Image.open(io.BytesIO(png)).convert("RGB").save(out, optimize=True)
    print(f"{out}: {Path(out).stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
