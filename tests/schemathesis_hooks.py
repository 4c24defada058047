"""schemathesis hooks for the API's run (tests/test_openapi.py sets SCHEMATHESIS_HOOKS to this module):

  * a check that a schema-valid request is refused with 422 only for one of the documented combined
    limits the schema cannot express (details[].type work_limit, output_limit, position_reach);
    schemathesis.toml lets positive data get 422, this check keeps that honest;
  * free-text intents: half the random texts generated for `intent` are turned into vocabulary words
    (random text is mostly refused, 422 intent_unresolved), so that generated requests make motions;
  * a deserializer for model/gltf+json, so that glTF JSON responses are validated against the schema;
  * for the stream (application/x-ndjson): its first line is validated against the schema of a line,
    and a check that the lines come in order (header, every frame numbered, end).
"""

from __future__ import annotations

import json
import zlib

import schemathesis

from service.api.routers.objects import CONTENT_ERRORS
from service.vocabulary import INTENTS

COMBINED_LIMITS = {"work_limit", "output_limit", "position_reach", "intent_unresolved", "unknown_uploaded_object",
                   "sample_range",  # bvh: sample below num_samples
                   "chain_limit", "chain_hands", "chain_place"}  # segments: the chain's total keyframes, offhand
                                                                   # with both hands, place not last
UPLOAD_CONTENT = set(CONTENT_ERRORS)  # POST /v1/objects: what only the uploaded file's contents can make wrong


@schemathesis.check
def valid_data_refused_only_by_combined_limits(ctx, response, case):
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive or response.status_code != 422:
        return None
    try:
        body = json.loads(response.content)
        types = {d.get("type") for d in body.get("details", [])}
    except (ValueError, AttributeError):
        types, body = set(), {}
    if not types & COMBINED_LIMITS and not (case.path == "/v1/objects" and types & UPLOAD_CONTENT):
        raise AssertionError(f"schema-valid data got 422 for a reason that is not a documented combined limit: "
                             f"{str(body.get('message', response.content[:200]))[:300]}")
    return None


@schemathesis.hook
def map_body(ctx, body):
    """Half the random texts generated for `intent` become vocabulary words (chosen by the text's
    crc32, so a run stays reproducible): random text is mostly refused as near no intent (422
    intent_unresolved, by design), and the stateful phase needs motions made to fetch by id."""
    text = body.get("intent") if isinstance(body, dict) else None
    if isinstance(text, str) and 1 <= len(text) <= 64 and text not in INTENTS:
        code = zlib.crc32(text.encode("utf-8", "surrogatepass"))
        if code % 2 == 0:
            return {**body, "intent": INTENTS[code // 2 % len(INTENTS)]}
    return body


@schemathesis.deserializer("model/gltf+json")
def gltf_json(ctx, response):
    return json.loads(response.content)


@schemathesis.deserializer("application/x-ndjson")
def ndjson_first_message(ctx, response):
    """A stream's first line (its header), validated against the schema of one line."""
    return json.loads(response.content.split(b"\n", 1)[0])


@schemathesis.check
def stream_lines_in_order(ctx, response, case):
    """POST /v1/motions/stream: a header, its num_frames frames numbered in order, then end (or error)."""
    if response.status_code != 200 or not response.headers.get("content-type", [""])[0].startswith(
            "application/x-ndjson"):
        return None
    lines = [json.loads(x) for x in response.content.splitlines() if x]
    kinds = [m.get("type") for m in lines]
    frames = [m["frame"] for m in lines if m.get("type") == "frame"]
    if kinds[0] != "header" or kinds[-1] not in ("end", "error") or frames != list(range(len(frames))):
        raise AssertionError(f"stream out of order: {kinds[:3]} ... {kinds[-2:]}")
    if kinds[-1] == "end" and len(frames) != lines[0]["num_frames"]:
        raise AssertionError(f"{len(frames)} frames for num_frames {lines[0]['num_frames']}")
    return None
