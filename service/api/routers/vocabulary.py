"""/v1/vocabulary (intents, objects, body shape, limits) and /v1/objects/{name}.glb (meshes)."""

from __future__ import annotations

import asyncio
from functools import lru_cache

from fastapi import APIRouter, Depends, Path, Request
from fastapi.responses import Response

from service.api.deps import get_settings, url_prefix
from service.api.errors import ApiError, short
from service.api.schemas import FORMATS, OBJECT_SCHEMA, ErrorResponse, Vocabulary, limits
from service.limits import HANDS
from service.body.shape import SHAPE_DOC, shape_params_info
from service.config import Settings
from service.objects.ids import is_upload_id
from service.vocabulary import INTENTS, OBJECTS, PAIRS, TWO_HANDED_PAIRS, nearest

router = APIRouter(prefix="/v1", tags=["vocabulary"])

_RIGS = {"anny": "game_engine", "smplx": "smplx"}


@lru_cache(maxsize=4)
def vocabulary(prefix: str, body_model: str) -> bytes:
    from service.api.documents import MEDIA_TYPES, dumps
    from service.objects import object_summary

    by_intent: dict[str, list[str]] = {i: [] for i in INTENTS}
    by_object: dict[str, list[str]] = {o: [] for o in OBJECTS}
    for i, o in PAIRS:
        by_intent[i].append(o)
        by_object[o].append(i)
    doc = {
        "intents": [{"name": i, "objects": by_intent[i],
                     "two_handed_objects": [o for o in by_intent[i] if (i, o) in TWO_HANDED_PAIRS]} for i in INTENTS],
        "objects": [{**object_summary(o), "intents": by_object[o], "mesh": f"{prefix}/v1/objects/{o}.glb"}
                    for o in OBJECTS],
        "pairs": [list(p) for p in PAIRS],
        "body": {"model": body_model, "rig": _RIGS.get(body_model, ""),
                 "shape": {n: {"min": lo, "max": hi, "default": d, "description": SHAPE_DOC.get(n, "")}
                           for n, (lo, hi, d) in shape_params_info().items()}},
        "hands": list(HANDS),
        "formats": {f: MEDIA_TYPES[f] for f in FORMATS},
        "limits": limits(),
    }
    assert set(doc["formats"]) == set(FORMATS)
    return dumps(doc)


def warm(body_model: str) -> None:
    """Build the vocabulary document once at start-up (it takes a moment: the object summaries)."""
    vocabulary("", body_model)


@router.get("/vocabulary", response_model=Vocabulary, response_class=Response,
            summary="Intents, objects (sizes, grasp types, one- or two-handed), body shape parameters, limits")
async def get_vocabulary(request: Request, settings: Settings = Depends(get_settings)) -> Response:
    doc = await asyncio.to_thread(vocabulary, url_prefix(request), settings.body_backend)  # built once
    return Response(doc, media_type="application/json", headers={"Cache-Control": "public, max-age=3600"})


@lru_cache(maxsize=64)
def object_glb(name: str) -> bytes:
    """The object's mesh alone as a glb (object frame: origin at the base centre, +Y up, metres);
    an uploaded object's full mesh for its id (the content-addressed id names one mesh forever)."""
    from service.export.gltf import object_to_glb
    from service.objects import output_mesh

    return object_to_glb(name, output_mesh(name))


@router.get("/objects/{name}.glb", response_class=Response, summary="An object's mesh (glb)",
            responses={200: {"content": {"model/gltf-binary": {"schema": {"type": "string", "format": "binary"}}}},
                       404: {"model": ErrorResponse, "description": "unknown object (nearest names given)"}})
async def get_object_mesh(request: Request, name: str = Path(..., max_length=64, examples=["mug"],
                                                             json_schema_extra=OBJECT_SCHEMA)) -> Response:
    if is_upload_id(name):  # an uploaded object (service/api/routers/objects.py)
        from service.api.routers.objects import object_store

        if not await asyncio.to_thread(object_store(request).has, name):
            raise ApiError(404, "unknown_object", f"no uploaded object has the id {name!r} (never uploaded, or "
                           "evicted: upload it again)")
    elif name not in OBJECTS:
        near = nearest(name, OBJECTS)
        raise ApiError(404, "unknown_object", f"unknown object {short(name)!r}; nearest valid names: {', '.join(near)}",
                       details=[{"loc": ["path", "name"], "msg": "unknown object", "type": "unknown_object",
                                 "nearest": near}], accepted={"objects": list(OBJECTS)})
    return Response(await asyncio.to_thread(object_glb, name), media_type="model/gltf-binary",
                    headers={"Cache-Control": "public, max-age=86400", "ETag": f'W/"object-{name}"'})
