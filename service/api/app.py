"""The FastAPI application factory.

    create_app(settings=None, *, engine=None, load="background")

`load`: "background" (default; /healthz answers at once, /readyz turns 200 once the model is
loaded and warmed), "sync" (load before serving: tests, the CLI) or "none" (never load, e.g. to
export the OpenAPI document). `engine` injects another engine (tests); the routers get it
through the `service.api.deps.get_engine` dependency.
"""

from __future__ import annotations

import json
import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from starlette.exceptions import HTTPException

from service import __version__
from service.api.engine import Engine
from service.api.errors import error_body, install_error_handlers
from service.api.metrics import Metrics, MetricsMiddleware
from service.api.routers import health, motions, viewer, vocabulary
from service.config import Settings, get_settings

log = logging.getLogger("service.api")

DESCRIPTION = """\
Synthesises full-body human motion handling a hand-held object, driven by an intent
("drink" + "mug"), after IMoS (Ghosh et al., Eurographics 2023), on CPU with open assets
(the Anny body model). Output: JSON (joint rotations, root and object trajectories) or glTF
(skinned body, one animation per sample, the animated object).

**Conventions.** glTF's frame: right-handed, +Y up, metres, the character facing +Z, its left at
+X. Rotations are unit quaternions `[x, y, z, w]`, local to the parent joint (node-local rotation
= bind rotation composed with the motion's rotation, exactly what the glTF animates).

**Limits.** keyframes 2-60, fps 1-120, num_samples 1-16, num_samples x keyframes <= 240,
request bodies <= IMOS_MAX_BODY_BYTES (16 KiB by default; 413 above).

**Errors** are JSON (`ErrorResponse`): what was wrong and what is accepted, with the nearest
valid names for an unknown intent or object.
"""


class BodyTooLarge(HTTPException):
    def __init__(self, limit: int) -> None:
        super().__init__(413, f"request body larger than {limit} bytes")
        self.limit = limit


class BodyLimitMiddleware:
    """413 for a request body over `limit` bytes: by Content-Length up front, or while reading."""

    def __init__(self, app, limit: int) -> None:
        self.app, self.limit = app, int(limit)

    async def _reject(self, send, message: str) -> None:
        body = json.dumps(error_body("payload_too_large", message, accepted={"max_body_bytes": self.limit})).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None:
            try:
                n = int(length)
            except ValueError:
                n = self.limit + 1
            if n > self.limit:
                await self._reject(send, f"request body of {length.decode(errors='replace')} bytes exceeds the "
                                         f"limit of {self.limit} bytes")
                return
        seen = {"bytes": 0, "started": False}

        async def _receive():
            message = await receive()
            if message["type"] == "http.request":
                seen["bytes"] += len(message.get("body", b""))
                if seen["bytes"] > self.limit:
                    raise BodyTooLarge(self.limit)
            return message

        async def _send(message):
            if message["type"] == "http.response.start":
                seen["started"] = True
            await send(message)

        try:
            await self.app(scope, _receive, _send)
        except BodyTooLarge:
            if not seen["started"]:
                await self._reject(send, f"request body exceeds the limit of {self.limit} bytes")


def create_app(settings: Settings | None = None, *, engine: Engine | None = None, load: str = "background") -> FastAPI:
    settings = settings or get_settings()
    if load not in ("background", "sync", "none"):
        raise ValueError(f"load={load!r}; accepted: background, sync, none")
    metrics = engine.metrics if engine is not None else Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        eng: Engine = app.state.engine
        if load == "background" and eng.state == "starting":
            eng.start(background=True)
        yield

    app = FastAPI(title="IMoS motion synthesis", version=__version__, description=DESCRIPTION, lifespan=lifespan,
                  openapi_tags=[
                      {"name": "motions", "description": "generate and fetch motions"},
                      {"name": "vocabulary", "description": "what can be asked for"},
                      {"name": "operations", "description": "probes and metrics"},
                      {"name": "viewer", "description": "a web page that plays motions"}])
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.engine = engine if engine is not None else Engine(settings, metrics=metrics)
    install_error_handlers(app)
    app.include_router(motions.router)
    app.include_router(vocabulary.router)
    app.include_router(health.router)
    app.include_router(viewer.router)
    viewer.mount_static(app)
    origins = [o.strip() for o in settings.cors_origins.split(",") if o.strip()]
    if origins:
        app.add_middleware(CORSMiddleware, allow_origins=origins, allow_methods=["GET", "POST", "OPTIONS"],
                           allow_headers=["*"], expose_headers=["ETag", "X-Motion-Id", "X-Motion-Seed",
                                                                "Server-Timing", "Content-Location"])
    app.add_middleware(BodyLimitMiddleware, limit=settings.max_body_bytes)
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    if load == "sync":
        app.state.engine.load()
    return app
