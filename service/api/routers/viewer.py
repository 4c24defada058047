"""/viewer: a three.js page (vendored, no CDN) that fetches a motion's glb and plays it."""

from __future__ import annotations

from fastapi import APIRouter, FastAPI
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from service.config import PACKAGE_DIR

STATIC_DIR = PACKAGE_DIR / "static"

router = APIRouter(tags=["viewer"])


@router.get("/viewer", response_class=HTMLResponse, summary="A web page that generates and plays motions")
def viewer() -> HTMLResponse:
    return HTMLResponse((STATIC_DIR / "viewer.html").read_text(encoding="utf-8"),
                        headers={"Cache-Control": "no-cache"})


def mount_static(app: FastAPI) -> None:
    """/static: the viewer's script and style, and three.js under /static/vendor/three."""
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
