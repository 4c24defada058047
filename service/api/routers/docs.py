"""/docs: Swagger UI from this server's own files (service/static/vendor/swagger-ui, no CDN), so
the API documentation works offline. /openapi.json is FastAPI's."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from service.api.deps import url_prefix

router = APIRouter(include_in_schema=False)

ASSETS = "/static/vendor/swagger-ui"  # under the app's mount prefix
PAGE = """<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <title>IMoS motion synthesis - API</title>
  <link rel="icon" type="image/png" href="{assets}/favicon-32x32.png">
  <link rel="stylesheet" href="{assets}/swagger-ui.css">
</head>
<body>
  <div id="swagger-ui"></div>
  <script src="{assets}/swagger-ui-bundle.js"></script>
  <script>
    window.ui = SwaggerUIBundle({{
      url: "{prefix}/openapi.json", dom_id: "#swagger-ui", deepLinking: true,
      validatorUrl: null, presets: [SwaggerUIBundle.presets.apis], layout: "BaseLayout"
    }});
  </script>
</body>
</html>
"""


@router.get("/docs", response_class=HTMLResponse)
async def docs(request: Request) -> HTMLResponse:
    prefix = url_prefix(request)
    return HTMLResponse(PAGE.format(assets=prefix + ASSETS, prefix=prefix), headers={"Cache-Control": "no-cache"})
