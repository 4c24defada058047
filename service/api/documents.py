"""What the API sends about a motion: its bytes (orjson), media types, links, the JSON response
document (with the intent it understood and a chain's segments), and the server's timings."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import orjson

from service.api.store import StoredMotion


def dumps(obj: Any) -> bytes:
    """JSON bytes of a document (orjson: ~5x faster than the standard library on motions)."""
    return orjson.dumps(obj)


# FBX and BVH have no registered media types; these name them apart for Accept (files go by suffix).
MEDIA_TYPES = {"json": "application/json", "glb": "model/gltf-binary", "gltf": "model/gltf+json",
               "fbx": "application/vnd.autodesk.fbx", "bvh": "application/x-bvh"}


def now_ms(start: float) -> float:
    return round((time.perf_counter() - start) * 1000.0, 3)


@dataclass
class Rendered:
    content: bytes
    media_type: str
    timings_ms: dict[str, float]


def links(prefix: str, motion_id: str) -> dict[str, str]:
    base = f"{prefix}/v1/motions/{motion_id}"
    return {"json": base, "glb": f"{base}.glb", "gltf": f"{base}.gltf", "fbx": f"{base}.fbx", "bvh": f"{base}.bvh"}


def intent_fields(spec: dict) -> dict:
    """What the response says it understood: the resolved intent, the similarity, the free text."""
    text = spec.get("intent_text")
    return {"resolved_intent": spec["intent"], "intent_similarity": 1.0 if text is None else spec["intent_similarity"],
            "intent_text": text}


def json_document(item: StoredMotion, doc: dict, *, cached: bool, prefix: str, timings: dict[str, float]) -> dict:
    for s in doc["samples"]:
        obj = s["object"]
        s["object"] = {"name": obj["name"], "mesh": f"{prefix}/v1/objects/{obj['name']}.glb",
                       "translation": obj["translation"], "rotation": obj["rotation"]}
    return {
        "id": item.id,
        "seed": item.seed,
        **intent_fields(item.spec),
        "model": item.model,
        "fps": doc["fps"],
        "num_frames": doc["num_frames"],
        "duration_s": doc["duration_s"],
        "convention": doc["convention"],
        "request": item.spec,
        "skeleton": doc["skeleton"],
        "samples": doc["samples"],
        "timings_ms": timings,
        "cached": cached,
        "links": links(prefix, item.id),
        **chain_fields(item),
    }


def chain_fields(item: StoredMotion) -> dict:
    """A chain's segments on its time line (service/runtime/chain.py), or nothing for one intent."""
    if not item.spec.get("segments"):
        return {}
    from service.runtime.chain import Segment, segment_ranges

    keyframe_fps = float(item.keyframe_fps or item.model["keyframe_fps"])
    return {"segments": segment_ranges([Segment(**s) for s in item.spec["segments"]], keyframe_fps,
                                       float(item.spec["fps"]))}
