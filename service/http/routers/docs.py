"""``GET /docs``: Swagger UI 5 from this service's own static files (no CDN)."""

from __future__ import annotations

import html
import json

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from service.http.deps import SettingsDep

router = APIRouter()


def _docs_link(docs_url: str) -> str:
    """A line above Swagger UI that links to the documentation site (none without a URL)."""
    if not docs_url:
        return ""
    url = html.escape(docs_url, quote=True)
    return (
        '<p id="grasp-docs-link" style="font-family: sans-serif; margin: 1em 20px 0">'
        f'The manual (library, CLI, service, benchmarks): <a href="{url}">{url}</a>'
        " (<code>make docs-serve</code> serves it locally)</p>\n"
    )


def _swagger_page(root: str, openapi_url: str, docs_url: str = "") -> str:
    """The /docs page: Swagger UI 5 from this service's own static files (no CDN), with a link
    to the documentation site at ``docs_url`` (none when empty)."""
    assets = f"{root}/static/swagger"
    config = {
        "url": openapi_url,
        "dom_id": "#swagger-ui",
        "layout": "BaseLayout",
        "deepLinking": True,
        "docExpansion": "list",
        "defaultModelsExpandDepth": 0,
        "displayRequestDuration": True,
        "showExtensions": True,
        "showCommonExtensions": True,
        "validatorUrl": None,
    }
    settings = json.dumps(config).replace("<", "\\u003c")
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>grasp-planner API</title>
<link rel="stylesheet" href="{assets}/swagger-ui.css">
<link rel="icon" type="image/png" href="{assets}/favicon-32x32.png">
<style>.swagger-ui .renderedMarkdown th {{ padding-right: 1em; }}</style>
</head>
<body>
{_docs_link(docs_url)}<div id="swagger-ui"></div>
<script src="{assets}/swagger-ui-bundle.js" charset="utf-8"></script>
<script>
window.ui = SwaggerUIBundle(Object.assign({settings},
  {{presets: [SwaggerUIBundle.presets.apis]}}));
</script>
</body>
</html>
"""


@router.get("/docs", include_in_schema=False)
async def docs(request: Request, settings: SettingsDep) -> HTMLResponse:
    root = str(request.scope.get("root_path", "")).rstrip("/")
    openapi_url = root + (request.app.openapi_url or "/openapi.json")
    return HTMLResponse(_swagger_page(root, openapi_url, settings.docs_url))
