"""The headless browser the page tests rely on: it starts, runs scripts and has WebGL."""

from __future__ import annotations

from browser import chromium


def test_chromium_runs_scripts() -> None:
    with chromium() as b:
        page = b.new_page()
        page.set_content("<meta charset='utf-8'><p id=x></p><script>x.textContent = 6 * 7</script>")
        assert page.text_content("#x") == "42"


def test_chromium_has_software_webgl() -> None:
    with chromium(webgl=True) as b:
        page = b.new_page()
        page.set_content("<canvas id=c width=8 height=8></canvas>")
        kind = page.evaluate(
            "() => { const c = document.getElementById('c');"
            " if (c.getContext('webgl2')) return 'webgl2';"
            " return c.getContext('webgl') ? 'webgl' : null; }"
        )
        assert kind in ("webgl2", "webgl")
