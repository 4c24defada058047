"""The FastAPI application factory.

    create_app(settings=None, *, engine=None, load="background")

`load`: "background" (default; /healthz answers at once, /readyz turns 200 once the generation
workers have loaded and warmed the model), "sync" (start them before serving: tests, the CLI) or
"none" (never, e.g. to export the OpenAPI document). `engine` injects another gateway (tests);
the routers get it through the `service.api.deps.get_engine` dependency. The app's lifespan
stops the workers on shutdown (and starts them again on a later start-up).

Pure ASGI middleware, outermost first: metrics (and the request's start time), HEAD served as
GET without the body, and the request body's bounds (size: 413; a chunk slower than
IMOS_BODY_TIMEOUT_S: 408).
"""

from __future__ import annotations

import asyncio
import json
import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from starlette.exceptions import HTTPException

from service import __version__
from service.api.errors import error_body, install_error_handlers
from service.api.gateway import Gateway
from service.api.metrics import Metrics, MetricsMiddleware
from service.api.routers import docs, health, motions, objects, streams, viewer, vocabulary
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
frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES (1000 by default; frames = floor((keyframes - 1) x
fps / keyframe_fps) + 1; an FBX file <= 600), object_position within reach, request bodies <= IMOS_MAX_BODY_BYTES
(16 KiB by default; 413 above). The combined limits give 422 with the limit in `details[].type`
(work_limit, output_limit, position_reach).

**Load.** Generation runs on a fixed set of workers behind a bounded queue: when the queue is
full, or a request could not start before its deadline (IMOS_DEADLINE_S, 10 s), the answer is
503 with Retry-After at once. /healthz, /readyz and /metrics never wait on generation. HEAD is
served on every GET route.

**Errors** are JSON (`ErrorResponse`): what was wrong and what is accepted, with the nearest
valid names for an unknown intent or object; a body that is not JSON at all gets 400.
"""


class BodyTooLarge(HTTPException):
    def __init__(self, limit: int) -> None:
        super().__init__(413, f"request body larger than {limit} bytes")
        self.limit = limit


class BodyTooSlow(HTTPException):
    def __init__(self, timeout: float) -> None:
        super().__init__(408, f"no request body data for {timeout:g} s")
        self.timeout = timeout


async def _send_error(send, status: int, body: dict) -> None:
    data = json.dumps(body).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(data)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": data})


class BodyLimitMiddleware:
    """413 for a request body over `limit` bytes (by Content-Length up front, or while reading);
    408 when the client sends no body data for `timeout` s while the body is incomplete."""

    def __init__(self, app, limit: int, timeout: float = 10.0, paths: dict[str, int] | None = None) -> None:
        self.app, self.default_limit, self.timeout = app, int(limit), float(timeout)
        self.limit = self.default_limit
        self.paths = {p: int(n) for p, n in (paths or {}).items()}  # POST paths with their own limit (uploads)

    async def _reject(self, send, message: str, limit: int) -> None:
        await _send_error(send, 413, error_body("payload_too_large", message, accepted={"max_body_bytes": limit}))

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.paths.get(scope.get("path", ""), self.default_limit) if scope.get("method") == "POST" \
            else self.default_limit
        await self._bounded(scope, receive, send, limit)

    async def _bounded(self, scope, receive, send, limit: int):
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None:
            try:
                n = int(length)
            except ValueError:
                n = limit + 1
            if n > limit:
                await self._reject(send, f"request body of {length.decode(errors='replace')[:20]} bytes exceeds "
                                         f"the limit of {limit} bytes", limit)
                return
        seen = {"bytes": 0, "started": False, "complete": False}

        async def _receive():
            if seen["complete"]:  # after the body: only http.disconnect is left to wait for
                return await receive()
            try:
                message = await asyncio.wait_for(receive(), self.timeout)
            except asyncio.TimeoutError:
                raise BodyTooSlow(self.timeout) from None
            if message["type"] == "http.request":
                seen["bytes"] += len(message.get("body", b""))
                seen["complete"] = not message.get("more_body", False)
                if seen["bytes"] > limit:
                    raise BodyTooLarge(limit)
            return message

        async def _send(message):
            if message["type"] == "http.response.start":
                seen["started"] = True
            await send(message)

        try:
            await self.app(scope, _receive, _send)
        except BodyTooLarge:
            if not seen["started"]:
                await self._reject(send, f"request body exceeds the limit of {limit} bytes", limit)
        except BodyTooSlow as e:
            if not seen["started"]:
                await _send_error(send, 408, error_body("request_timeout", str(e.detail),
                                                        accepted={"body_timeout_s": self.timeout}))


class HeadAsGetMiddleware:
    """HEAD on any GET route: the GET's status and headers (Content-Length included), no body."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "HEAD":
            await self.app(scope, receive, send)
            return
        state = {"done": False}

        async def _send(message):
            if message["type"] == "http.response.body":
                if state["done"]:
                    return
                if message.get("more_body", False):
                    return  # drop the body; the final empty message ends the response
                state["done"] = True
                message = {"type": "http.response.body", "body": b""}
            await send(message)

        inner = {**scope, "method": "GET"}  # a copy: uvicorn reads the real method from its own scope
        try:
            await self.app(inner, receive, _send)
        finally:
            if "route" in inner:  # for the metrics' route label
                scope["route"] = inner["route"]


def _document_models(app: FastAPI, models: tuple) -> None:
    """Put models that only a `$ref` names (the stream's messages) into the OpenAPI components."""
    base = app.openapi

    def openapi() -> dict:
        if app.openapi_schema:
            return app.openapi_schema
        doc = base()
        schemas = doc.setdefault("components", {}).setdefault("schemas", {})
        for model in models:
            schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
            for name, sub in schema.pop("$defs", {}).items():
                schemas.setdefault(name, sub)
            schemas.setdefault(model.__name__, schema)
        return doc

    app.openapi = openapi


def create_app(settings: Settings | None = None, *, engine: Gateway | None = None, load: str = "background") -> FastAPI:
    settings = settings or get_settings()
    if load not in ("background", "sync", "none"):
        raise ValueError(f"load={load!r}; accepted: background, sync, none")
    metrics = engine.metrics if engine is not None else Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        gateway: Gateway = app.state.engine
        if load != "none" and gateway.state == "starting":
            gateway.start(background=True)
        await asyncio.to_thread(vocabulary.warm, settings.body_backend)
        try:
            yield
        finally:
            await asyncio.to_thread(gateway.stop)

    app = FastAPI(title="IMoS motion synthesis", version=__version__, description=DESCRIPTION, lifespan=lifespan,
                  docs_url=None, redoc_url=None,
                  openapi_tags=[
                      {"name": "motions", "description": "generate and fetch motions"},
                      {"name": "vocabulary", "description": "what can be asked for"},
                      {"name": "objects", "description": "your own objects: upload a mesh, use its id as object"},
                      {"name": "operations", "description": "probes and metrics"},
                      {"name": "viewer", "description": "a web page that plays motions"}])
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.engine = engine if engine is not None else Gateway(settings, metrics=metrics)
    install_error_handlers(app)
    app.include_router(streams.router)  # first: /v1/motions/stream is not a {motion_id} (OPTIONS's Allow: POST)
    app.include_router(motions.router)
    app.include_router(vocabulary.router)
    app.include_router(objects.router)  # after vocabulary's: /v1/objects/{name}.glb is matched first
    app.include_router(health.router)
    app.include_router(viewer.router)
    app.include_router(docs.router)
    viewer.mount_static(app)
    _document_models(app, streams.MESSAGES)
    origins = [o.strip() for o in settings.cors_origins.split(",") if o.strip()]
    if origins:
        app.add_middleware(CORSMiddleware, allow_origins=origins, allow_methods=["GET", "POST", "OPTIONS"],
                           allow_headers=["*"], expose_headers=["ETag", "X-Motion-Id", "X-Motion-Seed", "X-Resolved-Intent", "X-Intent-Similarity",
                                                                "Server-Timing", "Content-Location"])
    app.add_middleware(BodyLimitMiddleware, limit=settings.max_body_bytes, timeout=settings.body_timeout_s,
                       paths={"/v1/objects": settings.object_max_upload_bytes})
    app.add_middleware(HeadAsGetMiddleware)
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    if load == "sync":
        app.state.engine.load()
    return app
