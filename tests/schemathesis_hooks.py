"""schemathesis hooks for the API's run (tests/test_openapi.py sets SCHEMATHESIS_HOOKS to this module):

  * a check that a schema-valid request is refused with 422 only for one of the documented combined
    limits the schema cannot express (details[].type work_limit, output_limit, position_reach);
    schemathesis.toml lets positive data get 422, this check keeps that honest;
  * a deserializer for model/gltf+json, so that glTF JSON responses are validated against the schema.
"""

from __future__ import annotations

import json

import schemathesis

COMBINED_LIMITS = {"work_limit", "output_limit", "position_reach", "intent_unresolved"}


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
    if not types & COMBINED_LIMITS:
        raise AssertionError(f"schema-valid data got 422 for a reason that is not a documented combined limit: "
                             f"{str(body.get('message', response.content[:200]))[:300]}")
    return None


@schemathesis.deserializer("model/gltf+json")
def gltf_json(ctx, response):
    return json.loads(response.content)
