"""FastAPI dependencies: the engine (model, store, rendering), the settings and the metrics of
the app. Tests override `get_engine` (app.dependency_overrides) to inject another engine."""

from __future__ import annotations

from fastapi import Request

from service.api.engine import Engine
from service.api.metrics import Metrics
from service.config import Settings


def get_engine(request: Request) -> Engine:
    return request.app.state.engine


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_metrics(request: Request) -> Metrics:
    return request.app.state.metrics


def url_prefix(request: Request) -> str:
    """The app's mount prefix behind a proxy (uvicorn --root-path), for the links we return."""
    return str(request.scope.get("root_path", "") or "").rstrip("/")
