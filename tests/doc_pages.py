"""Where the documentation's text lives, for the tests that run its examples or check its
tables: the README (the front door) and the site's pages under docs/ (``mkdocs.yml``).

A plain helper module (like ``browser`` and ``live_server``)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"

_FENCE = re.compile(r"^```python\n(.*?)^```", flags=re.S | re.M)


def pages() -> list[Path]:
    """The README and every Markdown page of the site."""
    return [README, *sorted(DOCS.rglob("*.md"))]


def page(name: str) -> str:
    """The text of a page of the site, by its path under docs/ (``"library/friction.md"``)."""
    return (DOCS / name).read_text()


def python_blocks(path: Path) -> list[tuple[int, str]]:
    """The ```` ```python ```` blocks of a Markdown file: (line of the fence, code)."""
    text = path.read_text()
    return [(text.count("\n", 0, m.start()) + 1, m.group(1)) for m in _FENCE.finditer(text)]


def python_block(path: Path, containing: str) -> str:
    """The one Python block of ``path`` whose code contains ``containing``."""
    found = [code for _, code in python_blocks(path) if containing in code]
    assert len(found) == 1, f"{path.name}: {len(found)} Python blocks contain {containing!r}"
    return found[0]


def block_after(text: str, after: str, fence: str) -> str:
    """The body of the first block opened by ``fence`` after the text ``after``."""
    start = text.index(fence, text.index(after)) + len(fence)
    return text[start : text.index("```", start)]
