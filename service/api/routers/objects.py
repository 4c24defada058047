"""POST /v1/objects (upload a mesh) and GET /v1/objects/{id} (what was inferred).

The body is the file itself (no multipart): `curl --data-binary @mug.glb -H 'Content-Type:
model/gltf-binary' .../v1/objects?name=mug`. The format comes from `format`, else the file name's
extension (`filename`), else the Content-Type, else the bytes. The options are query parameters.
The work (reading, decimation, inference) runs in a thread, at most UPLOAD_CONCURRENCY at a time
(503 + Retry-After beyond), never on a generation worker; the object is then stored
(service/objects/store.py) and every worker reads it by id. The meshes are at
GET /v1/objects/{id}.glb (service/api/routers/vocabulary.py, with the library's).
"""

from __future__ import annotations

import asyncio
import logging
import re
import threading
import time

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import Response

from service.api.deps import url_prefix
from service.api.errors import ApiError, short
from service.api.schemas import UPLOAD_ID_PATTERN, ErrorResponse, ObjectUpload
from service.vocabulary import INTENTS

router = APIRouter(prefix="/v1", tags=["objects"])
log = logging.getLogger("service.api")

UPLOAD_CONCURRENCY = 2
# A file name is a label for its extension: letters, digits, ".", "_", "-", " ", no path, no "..",
# one of the accepted extensions. FastAPI checks the patterns (422), and they are in the OpenAPI document.
# (No look-ahead: the validator's regex has none. A "." is followed by a character that is not one.)
FILENAME_PATTERN = r"^[A-Za-z0-9](\.?[A-Za-z0-9_ -])*\.(glb|gltf|obj|stl|ply|GLB|GLTF|OBJ|STL|PLY)$"
NAME_PATTERN = r"^[A-Za-z0-9](\.?[A-Za-z0-9_ -])*$"
_NUMBER = r"-?[0-9]{1,6}(\.[0-9]{1,9})?"
POINT_PATTERN = rf"^{_NUMBER},{_NUMBER},{_NUMBER}$"
_WORD = "(" + "|".join(INTENTS) + ")"
INTENTS_PATTERN = rf"^{_WORD}(,{_WORD})*$"
# What only the file's contents can make wrong (details[].type of a 422; tests/schemathesis_hooks.py).
CONTENT_ERRORS = ("empty", "not_a_mesh", "unknown_format", "not_finite", "degenerate", "non_manifold",
                  "implausible_size", "external_reference", "no_grasp_site", "unprocessable_mesh")
CONTENT_TYPES = {"model/gltf-binary": "glb", "model/gltf+json": "gltf", "model/obj": "obj", "model/stl": "stl",
                 "application/sla": "stl", "model/x-stl": "stl", "application/vnd.ms-pki.stl": "stl",
                 "model/ply": "ply", "application/ply": "ply", "text/plain": None, "application/octet-stream": None}
_slots = threading.BoundedSemaphore(UPLOAD_CONCURRENCY)
_store_lock = threading.Lock()


def object_store(request: Request):
    """The app's upload store (made on first use; IMOS_OBJECT_DIR and its bounds)."""
    app = request.app
    with _store_lock:
        store = getattr(app.state, "object_store", None)
        if store is None:
            from service.objects.store import DiskObjectStore, use_object_dir

            s = app.state.settings
            use_object_dir(s.object_dir)  # thread workers read by id from the same folder
            store = app.state.object_store = DiskObjectStore(s.object_dir, s.object_max_items, s.object_max_bytes)
    return store


def _invalid(param: str, message: str, accepted) -> ApiError:
    return ApiError(422, "invalid_request", message, details=[{"loc": ["query", param], "msg": message,
                                                               "type": "invalid_option", "accepted": accepted}])


def _upload_format(fmt: str | None, filename: str | None, content_type: str, data: bytes) -> str:
    from service.objects.upload import FORMATS, sniff_format

    if fmt is not None:
        return fmt
    if filename is not None:
        return filename.rsplit(".", 1)[1].lower()
    mime = content_type.split(";")[0].strip().lower()
    if CONTENT_TYPES.get(mime):
        return CONTENT_TYPES[mime]
    if mime and mime not in CONTENT_TYPES:
        raise ApiError(415, "unsupported_media_type", f"Content-Type {short(mime)!r} is not a mesh type; accepted: "
                       f"{', '.join(CONTENT_TYPES)} (or give format=)", accepted={"content_types": list(CONTENT_TYPES)})
    sniffed = sniff_format(data)
    if sniffed is None:
        message = (f"the format could not be told from the file; give format= (one of {', '.join(FORMATS)}) or a "
                   "filename with its extension")
        raise ApiError(422, "unknown_format", message, details=[{"loc": ["body"], "msg": message,
                                                                 "type": "unknown_format"}],
                       accepted={"formats": list(FORMATS)})
    return sniffed


def _point(text: str | None):
    """x,y,z (the query's pattern has checked it)."""
    return None if text is None else tuple(float(v) for v in text.split(","))


def object_document(obj, *, prefix: str, created: bool, timings: dict | None = None) -> dict:
    from service.objects.resemblance import mapping

    spec = obj.spec
    doc = {"id": obj.id, "name": obj.name, "created": created, "kind": obj.kind, "intents": list(obj.intents),
           "grasp": "two_hands" if spec.two_handed else "one_hand",
           "extents": [round(float(e), 5) for e in spec.extents],
           "mesh": {"vertices": len(obj.full_mesh.vertices), "faces": len(obj.full_mesh.faces)},
           "decimated": {"vertices": len(spec.mesh.vertices), "faces": len(spec.mesh.faces)},
           "sites": [{k: (v if isinstance(v, str) else [round(float(x), 5) for x in v]) for k, v in s.to_dict().items()}
                     for s in spec.sites],
           "points": {k: [round(float(x), 5) for x in v] for k, v in spec.points.items()},
           "condition": mapping(obj.library_distances, obj.intents), "inferred": obj.inferred, "source": obj.source,
           "links": {"self": f"{prefix}/v1/objects/{obj.id}", "mesh": f"{prefix}/v1/objects/{obj.id}.glb"}}
    if timings is not None:
        doc["timings_ms"] = timings
    return doc


def _ingest(store, data: bytes, options) -> tuple[object, bool, dict]:
    """Prepare and store (the thread's work): (object, created, timings)."""
    from service.objects.upload import object_id

    t0 = time.perf_counter()
    existing = store.get(object_id(data, options))
    if existing is not None:
        return existing, False, {"total": round(1000 * (time.perf_counter() - t0), 3)}
    from service.objects.upload import UploadError, prepare

    try:
        obj = prepare(data, options)
    except UploadError:
        raise
    except Exception as e:  # geometry the inference cannot handle (a degenerate hull, ...): the client's file
        log.warning("upload: could not process a %s file of %d bytes", options.format, len(data), exc_info=True)
        raise UploadError(422, "unprocessable_mesh", f"the mesh could not be processed ({type(e).__name__}: "
                          f"{str(e)[:160]}); is it one closed solid?") from None
    t1 = time.perf_counter()
    created = store.put(obj)
    t2 = time.perf_counter()
    return obj, created, {"prepare": round(1000 * (t1 - t0), 3), "store": round(1000 * (t2 - t1), 3),
                          "total": round(1000 * (t2 - t0), 3)}


def ingest_sync(store, data: bytes, options):
    """What POST /v1/objects does, for callers in this process (the benchmark): (object, created, timings)."""
    return _ingest(store, data, options)


@router.post("/objects", status_code=201, response_model=ObjectUpload, response_class=Response,
             summary="Upload a mesh (GLB/glTF, OBJ, STL, PLY): get an object id to use in POST /v1/motions",
             openapi_extra={"requestBody": {"required": True, "content": {
                 t: {"schema": {"type": "string", "format": "binary"}} for t in
                 ("model/gltf-binary", "model/gltf+json", "model/obj", "model/stl", "model/ply",
                  "application/octet-stream")}}},
             responses={200: {"model": ObjectUpload, "description": "already stored (the same file and options)"},
                        413: {"model": ErrorResponse, "description": "over IMOS_OBJECT_MAX_UPLOAD_BYTES or the "
                              "face limit"},
                        415: {"model": ErrorResponse, "description": "not one of the accepted formats"},
                        422: {"model": ErrorResponse, "description": "what the file's contents make wrong, in "
                              "details[].type: " + ", ".join(CONTENT_ERRORS) + " (not a mesh, empty, degenerate, "
                              "non-manifold beyond repair, an implausible size, external file references); or an "
                              "option out of its pattern"},
                        503: {"model": ErrorResponse, "description": "uploads busy (Retry-After)"}})
async def post_object(
    request: Request,
    format: str | None = Query(None, description="glb, gltf, obj, stl or ply (default: from filename, "
                               "Content-Type or the bytes)", json_schema_extra={"enum": ["glb", "gltf", "obj", "stl", "ply"]}),
    filename: str | None = Query(None, max_length=100, pattern=FILENAME_PATTERN, description="the file's name, for "
                                 "its extension only (no path: '/', '\\\\' and '..' are refused)"),
    name: str | None = Query(None, max_length=64, pattern=NAME_PATTERN,
                             description="a label (letters, digits, '.', '_', '-', ' ')"),
    units: str | None = Query(None, description="the file's length unit (default: inferred from the size)",
                              json_schema_extra={"enum": ["m", "cm", "mm", "in"]}),
    scale: float = Query(1.0, gt=0, le=1000, description="multiplies the units"),
    up: str | None = Query(None, description="the file's up axis (default: +y for glb/gltf/obj, +z for stl/ply; "
                           "auto: the most stable flat side down)",
                           json_schema_extra={"enum": ["+y", "-y", "+z", "-z", "+x", "-x", "auto"]}),
    grasp: str | None = Query(None, description="one_hand or two_hands (default: from the size)",
                              json_schema_extra={"enum": ["one_hand", "two_hands"]}),
    intents: str | None = Query(None, max_length=400, pattern=INTENTS_PATTERN, description="comma-separated "
                                "intents it supports (default: inferred from its kind)"),
    use_point: str | None = Query(None, max_length=100, pattern=POINT_PATTERN, description="x,y,z: the functional "
                                  "point in the file's coordinates (default: inferred: a rim, a cap, a working end)"),
) -> Response:
    from service.api.documents import dumps
    from service.objects.upload import FORMATS, UploadError, UploadOptions

    checks = (("format", format, FORMATS), ("units", units, ("m", "cm", "mm", "in")),
              ("up", up, ("+y", "-y", "+z", "-z", "+x", "-x", "auto")), ("grasp", grasp, ("one_hand", "two_hands")))
    for param, value, accepted in checks:
        if value is not None and value not in accepted:
            raise _invalid(param, f"{param} {short(value)!r} is not accepted; accepted: {', '.join(accepted)}",
                           list(accepted))
    data = await request.body()
    limit = request.app.state.settings.object_max_upload_bytes
    if len(data) > limit:  # the body middleware stops it sooner; this holds when mounted without it
        raise ApiError(413, "payload_too_large", f"upload of {len(data)} bytes exceeds {limit} bytes",
                       accepted={"max_upload_bytes": limit})
    fmt = _upload_format(format, filename, request.headers.get("content-type", ""), data)
    listed = None if intents is None else tuple(intents.split(","))
    options = UploadOptions(format=fmt, name=name, units=units, scale=scale, up=up, grasp=grasp, intents=listed,
                            use_point=_point(use_point))
    if not _slots.acquire(blocking=False):
        raise ApiError(503, "busy", f"{UPLOAD_CONCURRENCY} uploads are being processed; retry shortly",
                       headers={"Retry-After": "2"})
    try:
        obj, created, timings = await asyncio.to_thread(_ingest, object_store(request), data, options)
    except UploadError as e:
        raise ApiError(e.status, e.code, e.message, details=[{"loc": ["body"], "msg": e.message, "type": e.code}],
                       accepted=e.accepted) from None
    finally:
        _slots.release()
    doc = object_document(obj, prefix=url_prefix(request), created=created, timings=timings)
    return Response(dumps(doc), status_code=201 if created else 200, media_type="application/json",
                    headers={"Location": doc["links"]["self"]})


@router.get("/objects/{object_id}", response_model=ObjectUpload, response_class=Response,
            summary="An uploaded object: what was inferred, the condition mapping, links",
            responses={404: {"model": ErrorResponse, "description": "no uploaded object has this id"}})
async def get_uploaded(request: Request, object_id: str = Path(..., pattern=UPLOAD_ID_PATTERN, max_length=28,
                                                                examples=["obj_0123456789abcdef01234567"])) -> Response:
    from service.api.documents import dumps

    obj = await asyncio.to_thread(object_store(request).get, object_id)
    if obj is None:
        raise ApiError(404, "unknown_object", f"no uploaded object has the id {object_id!r} (never uploaded, or "
                       "evicted: upload it again)")
    doc = object_document(obj, prefix=url_prefix(request), created=False)
    return Response(dumps(doc), media_type="application/json", headers={"Cache-Control": "public, max-age=3600"})
