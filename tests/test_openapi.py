"""openapi.yaml at the top level is the app's OpenAPI document (regenerate it with
`python scripts/export_openapi.py`)."""

from __future__ import annotations

import yaml

from service.api.commands import OPENAPI_PATH, openapi_yaml


def test_openapi_yaml_equals_the_app():
    assert OPENAPI_PATH.is_file(), "openapi.yaml is missing: run python scripts/export_openapi.py"
    want = openapi_yaml()
    got = OPENAPI_PATH.read_text(encoding="utf-8")
    assert got == want, "openapi.yaml differs from the app: run python scripts/export_openapi.py"


def test_openapi_documents_the_api():
    doc = yaml.safe_load(OPENAPI_PATH.read_text(encoding="utf-8"))
    paths = doc["paths"]
    for p in ("/v1/motions", "/v1/motions.glb", "/v1/motions.json", "/v1/motions/{motion_id}",
              "/v1/motions/{motion_id}.glb", "/v1/vocabulary", "/healthz", "/readyz", "/metrics", "/viewer"):
        assert p in paths, p
    post = paths["/v1/motions"]["post"]
    content = post["responses"]["200"]["content"]
    assert {"application/json", "model/gltf-binary", "model/gltf+json"} <= set(content)
    assert {"413", "422", "503"} <= set(post["responses"])
    schemas = doc["components"]["schemas"]
    req = schemas["MotionCreate"]["properties"]
    assert req["fps"]["minimum"] == 1 and req["fps"]["maximum"] == 120 and req["num_samples"]["maximum"] == 16
    assert "mug" in req["object"]["enum"] and "drink" in req["intent"]["enum"]
    assert "+Y up" in schemas["MotionResponse"]["properties"]["convention"]["description"]
    assert "[x, y, z, w]" in doc["info"]["description"]
