"""/v1/motions: generate (POST), fetch by id, and the plain cacheable URL for front ends."""

from __future__ import annotations

import re
import time
from typing import Literal

from fastapi import APIRouter, Body, Depends, Path, Query, Request
from fastapi.responses import Response
from pydantic import ValidationError

from service import __version__, limits
from service.api.admission import ClientGone
from service.api.deps import client_watch, get_engine, url_prefix
from service.api.documents import MEDIA_TYPES, intent_fields, now_ms
from service.api.errors import ApiError, request_validation_error, short
from service.api.gateway import Gateway, RenderOptions, Served
from service.api.schemas import (
    INTENT_SCHEMA,
    MOTION_ID_PATTERN,
    OBJECT_SCHEMA,
    POSITION_QUERY_PATTERN,
    ErrorResponse,
    MotionCreate,
    MotionResponse,
)
from service.body.shape import PHENOTYPES, SHAPE_DOC
from service.limits import Hands

router = APIRouter(prefix="/v1", tags=["motions"])

_RETRY_AFTER = {"Retry-After": {"description": "seconds to wait before retrying", "schema": {"type": "integer"}}}
_ERRORS = {
    406: {"model": ErrorResponse, "description": "the Accept header names no format this endpoint serves"},
    413: {"model": ErrorResponse, "description": "request body too large"},
    415: {"model": ErrorResponse, "description": "the body is not sent as application/json"},
    422: {"model": ErrorResponse, "description": "invalid request: what was wrong and what is accepted "
          "(nearest valid names for an unknown intent or object). Also for a schema-valid request over a "
          "combined limit (details[].type): work_limit (num_samples x keyframes <= 240), output_limit "
          "(frames x num_samples <= IMOS_MAX_OUTPUT_FRAMES; <= 600 for fbx), position_reach (object_position out of reach "
          "for the body shape), unknown_uploaded_object (an upload id with no uploaded object: never uploaded, "
          "or evicted), sample_range (bvh: sample below num_samples), chain_limit (segments: a segment's "
          "keyframes taken from the request's over the segment limit, or the chain over its keyframe limit), "
          "chain_hands (an offhand segment in a chain that holds the object with both hands), chain_place "
          "(place anywhere but as the last segment after another); and for free text "
          "near no intent: "
          "intent_unresolved (details[].nearest and "
          "details[].scores: the nearest intents and their cosine similarity)"},
    500: {"model": ErrorResponse, "description": "a generation worker failed (a fault, never bad input)"},
    501: {"model": ErrorResponse, "description": "format fbx on a server without Blender's Python module (error "
          "fbx_unavailable; the message says how to install it: `make blender`)"},
    503: {"model": ErrorResponse, "headers": _RETRY_AFTER, "description": "not ready (the model is loading or "
          "failed to load), or shed: the queue is full (error overloaded) or the request could not start "
          "before its deadline (error deadline); always with Retry-After"},
}
_QUERY_ERRORS = {k: v for k, v in _ERRORS.items() if k not in (413, 415)}
_POST_ERRORS = {400: {"model": ErrorResponse, "description": "the body is not well-formed JSON (error malformed_json)"},
                **_ERRORS}
_CONTENT = {
    "application/json": {"schema": {"$ref": "#/components/schemas/MotionResponse"}},
    "model/gltf-binary": {"schema": {"type": "string", "format": "binary"},
                          "description": "glb: skinned body (or skeleton), one animation per sample, the object"},
    "model/gltf+json": {"schema": {"type": "object"}, "description": "glTF JSON with the buffer embedded"},
    "application/vnd.autodesk.fbx": {"schema": {"type": "string", "format": "binary"}, "description":
                                     "binary FBX: the rig with a prop bone, the skinned body (unless include_mesh is "
                                     "false) and the object bound to the prop, one take per sample, at fps"},
    "application/x-bvh": {"schema": {"type": "string"}, "description": "BVH text: the skeleton and a prop joint "
                          "(the object's pose), one sample, metres, +Y up"},
}
_MOTION_RESPONSES = {200: {"content": _CONTENT, "description": "the motion; headers X-Motion-Id and "
                           "X-Motion-Seed name it (also for glTF), Server-Timing gives the stages"}, **_POST_ERRORS}
_ID_RE = re.compile(MOTION_ID_PATTERN)
_MESH_DOC = "glb, gltf, fbx: the skinned body mesh (false: the rig and the object only)"
_SKELETON_DOC = ("glb, gltf, fbx, bvh: the rig the file is written on: game_engine (Unreal-mannequin names) or "
                 "mixamo (Anny's Mixamo rig of the same body, mixamorig:* bone names)")
_SAMPLE_DOC = "bvh: which sample the file holds (a BVH has one take); below num_samples"
_ACCEPTED_MEDIA = {"media_types": list(MEDIA_TYPES.values()), "format": list(MEDIA_TYPES)}


# ---- content negotiation, caching headers ------------------------------------------------
def negotiate(accept: str | None, explicit: str | None = None, default: str = "json") -> str:
    """The output format: `explicit` when given, else the best of the Accept header."""
    if explicit:
        return explicit
    if not accept or not accept.strip():
        return default
    by_media = {v: k for k, v in MEDIA_TYPES.items()}
    best, best_q = None, 0.0
    for part in accept.split(","):
        fields = [f.strip() for f in part.split(";")]
        media = fields[0].lower()
        q = 1.0
        for f in fields[1:]:
            if f.lower().startswith("q="):
                try:
                    q = float(f[2:])
                except ValueError:
                    q = 0.0
        if not q > 0 or q != q:
            continue
        if media in by_media:
            fmt = by_media[media]
        elif media in ("*/*", "application/*"):
            fmt = default if media == "*/*" else "json"
        elif media == "model/*":
            fmt = "glb"
        else:
            continue
        if q > best_q:
            best, best_q = fmt, q
    if best is None:
        raise ApiError(406, "not_acceptable", f"cannot serve Accept: {short(accept)}; this endpoint serves "
                       + ", ".join(MEDIA_TYPES.values()), accepted=_ACCEPTED_MEDIA)
    return best


def etag_for(motion_id: str, fmt: str, include_mesh: bool, include_positions: bool, skeleton: str = "game_engine",
             sample: int = 0) -> str:
    opt = ("m" if include_mesh else "s") if fmt != "json" else ("p" if include_positions else "r")
    if fmt != "json" and skeleton != "game_engine":
        opt += f"-{skeleton}"
    if fmt == "bvh":
        opt += f"-{sample}"
    return f'W/"{motion_id}-{fmt}-{opt}-{__version__}"'


def _matches(if_none_match: str | None, etag: str) -> bool:
    if not if_none_match:
        return False
    if if_none_match.strip() == "*":
        return True
    def bare(t: str) -> str:
        t = t.strip()
        return t[2:] if t.startswith("W/") else t
    return any(bare(t) == bare(etag) for t in if_none_match.split(","))


def _server_timing(timings: dict[str, float]) -> str:
    return ", ".join(f"{re.sub(r'[^A-Za-z0-9_-]', '-', k)};dur={v:.3f}" for k, v in timings.items())


def _respond(engine: Gateway, request: Request, served: Served, *, started: float, cache_control: str,
             etag: str | None, vary: bool) -> Response:
    item, fmt = served.item, _format_of(served.media_type)
    timings = dict(served.timings_ms)
    timings["total"] = now_ms(started)
    engine.metrics.stage("total", timings["total"])
    ext = "" if fmt == "json" else f".{fmt}"
    headers = {
        "X-Motion-Id": item.id,
        "X-Motion-Seed": str(item.seed),
        "X-Resolved-Intent": item.spec["intent"],
        "X-Intent-Similarity": str(intent_fields(item.spec)["intent_similarity"]),
        "Content-Location": f"{url_prefix(request)}/v1/motions/{item.id}{ext}",
        "Server-Timing": _server_timing(timings),
        "Cache-Control": cache_control,
        "X-Cache": "hit" if served.cached else "miss",
    }
    if fmt != "json":
        spec = item.spec
        headers["Content-Disposition"] = f'inline; filename="{spec["intent"]}-{spec["object"]}-{item.seed}.{fmt}"'
    if etag:
        headers["ETag"] = etag
    if vary:
        headers["Vary"] = "Accept"
    return Response(served.content, media_type=served.media_type, headers=headers)


def _format_of(media_type: str) -> str:
    return {v: k for k, v in MEDIA_TYPES.items()}[media_type]


async def _serve(request: Request, work) -> Served | Response:
    """Run `work(gone)` (gone: set when the client disconnects); a departed client gets 499
    (nobody reads it: it only counts in the metrics)."""
    async with client_watch(request) as gone:
        try:
            return await work(gone)
        except ClientGone:
            request.state.error_code = "client_disconnected"
            return Response(status_code=499)


def _not_modified(etag: str, cache_control: str) -> Response:
    return Response(status_code=304, headers={"ETag": etag, "Cache-Control": cache_control})


# ---- POST /v1/motions -----------------------------------------------------------------------
@router.post("/motions", response_model=MotionResponse, responses=_MOTION_RESPONSES,
             summary="Synthesise a motion (JSON or glTF)")
async def create_motion(request: Request, body: MotionCreate = Body(...),
                        engine: Gateway = Depends(get_engine)) -> Response:
    """Synthesise full-body motion handling `object` with `intent`, for the body `shape`.

    The format is `format` when given, else the best match of the Accept header
    (`application/json`, `model/gltf-binary`, `model/gltf+json`), else JSON. The same request,
    seed and model always give the same motion and the same `id`; fetch it again with
    `GET /v1/motions/{id}` (JSON) or `GET /v1/motions/{id}.glb`.
    """
    started = _started(request)
    fmt = negotiate(request.headers.get("accept"), body.format)
    spec = await engine.resolve(body)
    engine.check_output(spec, fmt=fmt)
    options = RenderOptions(fmt, body.include_mesh, body.include_positions, url_prefix(request), body.skeleton,
                            body.sample)
    served = await _serve(request, lambda gone: engine.obtain(spec, options, started=started, gone=gone))
    if isinstance(served, Response):
        return served
    return _respond(engine, request, served, started=started, cache_control="no-store",
                    etag=etag_for(served.item.id, fmt, body.include_mesh, body.include_positions, body.skeleton,
                                  body.sample),
                    vary=body.format is None)


def _started(request: Request) -> float:
    """perf_counter when the request's headers were in (set by the app's timing middleware)."""
    return (request.scope.get("state") or {}).get("started", time.perf_counter())


# ---- GET /v1/motions.{glb,gltf,json}?intent=...&object=... ----------------------------------
async def _query_request(
    intent: str = Query(..., min_length=1, max_length=64, description="an intent word, or free text resolved "
                        "to the nearest intent (as in POST /v1/motions)", examples=["drink"],
                        json_schema_extra=INTENT_SCHEMA),
    object: str = Query(..., max_length=64, description="an object name, or an uploaded object's id",
                        examples=["mug"], json_schema_extra=OBJECT_SCHEMA),
    seed: int = Query(0, ge=0, le=limits.SEED_MAX, description="random seed (0 when left out, so the URL is cacheable)"),
    num_samples: int = Query(1, ge=1, le=limits.SAMPLES_MAX, description="independent samples (animations)"),
    keyframes: int = Query(limits.KEYFRAMES_DEFAULT, ge=limits.KEYFRAMES_MIN, le=limits.KEYFRAMES_MAX),
    fps: float = Query(limits.FPS_DEFAULT, ge=limits.FPS_MIN, le=limits.FPS_MAX),
    hands: Hands = Query("auto"),
    in_place: bool = Query(False, description="remove the root's horizontal translation"),
    include_mesh: bool = Query(True, description=_MESH_DOC),
    include_positions: bool = Query(False, description="JSON: world joint positions per frame"),
    skeleton: Literal["game_engine", "mixamo"] = Query("game_engine", description=_SKELETON_DOC),
    sample: int = Query(0, ge=0, lt=limits.SAMPLES_MAX, description=_SAMPLE_DOC),
    object_position: str | None = Query(None, max_length=100, pattern=POSITION_QUERY_PATTERN,
                                        description="x,y,z metres in the character's frame (e.g. 0.25,0.9,0.35), "
                                        "each in [-2.5, 2.5]; must be within reach"),
    gender: float | None = Query(None, ge=0, le=1, description=SHAPE_DOC["gender"]),
    age: float | None = Query(None, ge=0, le=1, description=SHAPE_DOC["age"]),
    muscle: float | None = Query(None, ge=0, le=1, description=SHAPE_DOC["muscle"]),
    weight: float | None = Query(None, ge=0, le=1, description=SHAPE_DOC["weight"]),
    height: float | None = Query(None, ge=0, le=1, description=SHAPE_DOC["height"]),
    proportions: float | None = Query(None, ge=0, le=1, description=SHAPE_DOC["proportions"]),
) -> MotionCreate:
    values = dict(locals())
    shape = {n: values.pop(n) for n in PHENOTYPES}
    data = {k: v for k, v in values.items() if v is not None}
    data["shape"] = {k: v for k, v in shape.items() if v is not None}
    if object_position is not None:
        try:
            data["object_position"] = [float(x) for x in object_position.split(",")]
        except ValueError:
            raise ApiError(422, "invalid_request", "object_position must be three comma-separated numbers (x,y,z)",
                           details=[{"loc": ["query", "object_position"], "msg": "not a list of numbers",
                                     "type": "list_parsing", "accepted": "x,y,z in metres"}]) from None
    try:
        return MotionCreate.model_validate(data)
    except ValidationError as e:
        raise request_validation_error(e, prefix=("query",)) from None


def _get_by_query(fmt: str):
    async def handler(request: Request, req: MotionCreate = Depends(_query_request),
                      engine: Gateway = Depends(get_engine)) -> Response:
        started = _started(request)
        spec = await engine.resolve(req, loc="query")
        motion_id = engine.motion_id(spec)
        engine.check_output(spec, loc="query", fmt=fmt)
        cache = f"public, max-age={engine.settings.cache_max_age_s}"
        etag = etag_for(motion_id, fmt, req.include_mesh, req.include_positions, req.skeleton, req.sample)
        if _matches(request.headers.get("if-none-match"), etag):  # the URL's motion always exists
            return _not_modified(etag, cache)
        options = RenderOptions(fmt, req.include_mesh, req.include_positions, url_prefix(request), req.skeleton,
                                req.sample)
        served = await _serve(request, lambda gone: engine.obtain(spec, options, started=started, gone=gone))
        if isinstance(served, Response):
            return served
        return _respond(engine, request, served, started=started, cache_control=cache, etag=etag, vary=False)

    handler.__name__ = f"get_motion_by_query_{fmt}"
    return handler


for _fmt in ("glb", "gltf", "fbx", "bvh", "json"):
    router.add_api_route(
        f"/motions.{_fmt}", _get_by_query(_fmt), methods=["GET"],
        response_model=MotionResponse if _fmt == "json" else None,
        responses={200: {"content": {MEDIA_TYPES[_fmt]: _CONTENT[MEDIA_TYPES[_fmt]]}}, 304: {"description": "not modified"},
                   **_QUERY_ERRORS} if _fmt != "json" else {304: {"description": "not modified"}, **_QUERY_ERRORS},
        response_class=Response,
        summary=f"The motion for a query, as {_fmt} (a plain cacheable URL with ETag)",
        description="Same parameters as POST /v1/motions, in the query string (shape by phenotype name, "
                    "object_position as x,y,z); seed defaults to 0 so the URL names one motion. Sends ETag and "
                    "Cache-Control; If-None-Match gives 304.")


# ---- GET /v1/motions/{id}[.glb|.gltf|.json] -------------------------------------------------
_ID_PATH = Path(..., description="a motion id (32 hex digits) from POST /v1/motions", examples=["0" * 32],
                json_schema_extra={"pattern": MOTION_ID_PATTERN})


async def _by_id(request: Request, engine: Gateway, motion_id: str, fmt: str, include_mesh: bool,
                 include_positions: bool, vary: bool, skeleton: str = "game_engine", sample: int = 0) -> Response:
    started = _started(request)
    if not _ID_RE.fullmatch(motion_id):
        raise ApiError(404, "unknown_motion", f"{short(motion_id)!r} is not a motion id (32 hex digits)",
                       accepted={"id": MOTION_ID_PATTERN})
    cache = f"public, max-age={engine.settings.cache_max_age_s}, immutable"
    etag = etag_for(motion_id, fmt, include_mesh, include_positions, skeleton, sample)
    if _matches(request.headers.get("if-none-match"), etag) and await engine.known(motion_id):
        return _not_modified(etag, cache)
    options = RenderOptions(fmt, include_mesh, include_positions, url_prefix(request), skeleton, sample)
    served = await _serve(request, lambda gone: engine.fetch(motion_id, options, started=started, gone=gone))
    if isinstance(served, Response):
        return served
    return _respond(engine, request, served, started=started, cache_control=cache, etag=etag, vary=vary)


_ID_RESPONSES = {404: {"model": ErrorResponse, "description": "unknown motion id (If-None-Match too: a 304 "
                       "only for an id this server knows)"},
                 410: {"model": ErrorResponse, "description": "made by another model and no longer stored"},
                 304: {"description": "not modified"}, **_QUERY_ERRORS}


def _fetch_with_suffix(fmt: str):
    async def handler(request: Request, motion_id: str = _ID_PATH,
                      include_mesh: bool = Query(True, description=_MESH_DOC),
                      include_positions: bool = Query(False, description="JSON: world joint positions per frame"),
                      skeleton: Literal["game_engine", "mixamo"] = Query("game_engine", description=_SKELETON_DOC),
                      sample: int = Query(0, ge=0, lt=limits.SAMPLES_MAX, description=_SAMPLE_DOC),
                      engine: Gateway = Depends(get_engine)) -> Response:
        return await _by_id(request, engine, motion_id, fmt, include_mesh, include_positions, vary=False,
                            skeleton=skeleton, sample=sample)

    handler.__name__ = f"get_motion_{fmt}"
    return handler


for _fmt in ("glb", "gltf", "fbx", "bvh", "json"):
    router.add_api_route(
        f"/motions/{{motion_id}}.{_fmt}", _fetch_with_suffix(_fmt), methods=["GET"],
        response_model=MotionResponse if _fmt == "json" else None, response_class=Response,
        responses={200: {"content": {MEDIA_TYPES[_fmt]: _CONTENT[MEDIA_TYPES[_fmt]]}}, **_ID_RESPONSES}
        if _fmt != "json" else _ID_RESPONSES,
        summary=f"A generated motion by id, as {_fmt} (regenerated if it left the store)")


@router.get("/motions/{motion_id}", response_model=MotionResponse, response_class=Response,
            responses={200: {"content": _CONTENT}, **_ID_RESPONSES},
            summary="A generated motion by id (JSON; glTF by the Accept header)")
async def get_motion(request: Request, motion_id: str = _ID_PATH,
                     include_mesh: bool = Query(True, description="glTF: the skinned body mesh"),
                     include_positions: bool = Query(False, description="JSON: world joint positions per frame"),
                     engine: Gateway = Depends(get_engine)) -> Response:
    fmt = negotiate(request.headers.get("accept"))
    return await _by_id(request, engine, motion_id, fmt, include_mesh, include_positions, vary=True)
