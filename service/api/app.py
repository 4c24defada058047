"""The FastAPI application factory."""

from __future__ import annotations

from fastapi import FastAPI

from service import __version__


def create_app() -> FastAPI:
    app = FastAPI(title="IMoS motion synthesis", version=__version__)

    @app.get("/healthz")
    def healthz() -> dict:
        return {"status": "ok"}

    return app
