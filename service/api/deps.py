"""FastAPI dependencies: the gateway (store, admission, generation workers), the settings and the
metrics of the app. Tests override `get_engine` (app.dependency_overrides) to inject another.
All are `async def`, so that no request waits for a thread to be resolved."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Request

from service.api.gateway import Gateway
from service.api.metrics import Metrics
from service.config import Settings


async def get_engine(request: Request) -> Gateway:
    return request.app.state.engine


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_metrics(request: Request) -> Metrics:
    return request.app.state.metrics


def url_prefix(request: Request) -> str:
    """The app's mount prefix behind a proxy (uvicorn --root-path), for the links we return."""
    return str(request.scope.get("root_path", "") or "").rstrip("/")


@asynccontextmanager
async def client_watch(request: Request) -> AsyncIterator[asyncio.Event]:
    """An event set when the client disconnects (the ASGI http.disconnect), watched while the
    request waits for, or runs on, a generation worker. The body has been read by then."""
    gone = asyncio.Event()

    async def watch() -> None:
        while True:
            message = await request.receive()
            if message["type"] == "http.disconnect":
                gone.set()
                return

    task = asyncio.ensure_future(watch())
    try:
        yield gone
    finally:
        task.cancel()
