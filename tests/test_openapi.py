"""openapi.yaml at the top level is the app's OpenAPI document (regenerate it with
`imos openapi` or `python scripts/export_openapi.py`), and a schemathesis run with every check
against a real server finds nothing."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from service.api.commands import OPENAPI_PATH, openapi_yaml

REPO = Path(__file__).resolve().parents[1]


def test_openapi_yaml_equals_the_app():
    assert OPENAPI_PATH.is_file(), "openapi.yaml is missing: run python scripts/export_openapi.py"
    want = openapi_yaml()
    got = OPENAPI_PATH.read_text(encoding="utf-8")
    assert got == want, "openapi.yaml differs from the app: run python scripts/export_openapi.py"


def test_openapi_documents_the_api():
    doc = yaml.safe_load(OPENAPI_PATH.read_text(encoding="utf-8"))
    paths = doc["paths"]
    for p in ("/v1/motions", "/v1/motions.glb", "/v1/motions.json", "/v1/motions/{motion_id}",
              "/v1/motions/{motion_id}.glb", "/v1/motions/stream", "/v1/vocabulary", "/healthz", "/readyz", "/metrics",
              "/viewer"):
        assert p in paths, p
    post = paths["/v1/motions"]["post"]
    content = post["responses"]["200"]["content"]
    assert {"application/json", "model/gltf-binary", "model/gltf+json"} <= set(content)
    assert {"413", "422", "503"} <= set(post["responses"])
    schemas = doc["components"]["schemas"]
    req = schemas["MotionCreate"]["properties"]
    assert req["fps"]["minimum"] == 1 and req["fps"]["maximum"] == 120 and req["num_samples"]["maximum"] == 16
    assert "mug" in req["object"]["anyOf"][0]["enum"] and "free text" in req["intent"]["description"]  # intents: words or text
    assert req["object"]["anyOf"][1]["pattern"] == "^obj_[0-9a-f]{24}$"  # or an uploaded object's id
    assert {"/v1/objects", "/v1/objects/{object_id}"} <= set(paths)
    stream = paths["/v1/motions/stream"]["post"]["responses"]
    assert "application/x-ndjson" in stream["200"]["content"] and "Retry-After" in stream["503"]["headers"]
    for message in ("StreamHeaderMessage", "StreamFrameMessage", "StreamEndMessage"):
        assert message in schemas, message
    assert "+Y up" in schemas["MotionResponse"]["properties"]["convention"]["description"]
    assert "[x, y, z, w]" in doc["info"]["description"]


def test_openapi_spells_out_the_strict_request_and_its_errors():
    doc = yaml.safe_load(OPENAPI_PATH.read_text(encoding="utf-8"))
    post = doc["paths"]["/v1/motions"]["post"]
    assert {"400", "413", "415", "422", "503"} <= set(post["responses"])
    assert "Retry-After" in post["responses"]["503"]["headers"]
    for t in ("work_limit", "output_limit", "position_reach", "intent_unresolved"):  # documented with their 422
        assert t in post["responses"]["422"]["description"], t
    query = {p["name"]: p for p in doc["paths"]["/v1/motions.glb"]["get"]["parameters"]}
    assert query["object_position"]["schema"]["anyOf"][0]["pattern"].startswith("^")
    assert "mug" in query["object"]["schema"]["anyOf"][0]["enum"] and "free text" in query["intent"]["description"]
    by_id = doc["paths"]["/v1/motions/{motion_id}"]["get"]["parameters"][0]
    assert by_id["schema"]["pattern"] == "^[0-9a-f]{32}$"
    req = doc["components"]["schemas"]["MotionCreate"]["properties"]
    assert req["object_position"]["anyOf"][0]["items"] == {"type": "number", "minimum": -2.5, "maximum": 2.5}


# ---- schemathesis: every operation, every check, against a real server ------------------------------
EXAMPLES = int(os.environ.get("IMOS_SCHEMATHESIS_EXAMPLES", "10"))


@pytest.fixture(scope="module")
def server_url():
    from service.config import get_settings
    from tests.helpers_http import imos_serve

    if not (get_settings().model_dir / "manifest.json").is_file():
        pytest.xfail("no model bundle: the API cannot be run")
    with imos_serve({"IMOS_STORE_BACKEND": "memory"}) as (url, _):
        yield url


def test_schemathesis_all_checks_find_nothing(server_url, tmp_path):
    """`schemathesis run --checks all` (examples, coverage, fuzzing and stateful phases; seed 1;
    IMOS_SCHEMATHESIS_EXAMPLES per operation, 10 by default) with schemathesis.toml and the
    hooks of tests/schemathesis_hooks.py: no failure, no warning."""
    exe = Path(sys.executable).with_name("schemathesis")
    if not exe.is_file():
        pytest.fail("schemathesis is not installed (the test extra: pip install -c requirements.lock -e '.[test]')")
    env = {**os.environ, "SCHEMATHESIS_HOOKS": "tests.schemathesis_hooks", "PYTHONPATH": str(REPO)}
    out = subprocess.run([str(exe), "--config-file", str(REPO / "schemathesis.toml"), "--no-color", "run",
                          f"{server_url}/openapi.json", "--checks", "all", "--max-examples", str(EXAMPLES), "--seed",
                          "1", "--workers", "1", "--request-timeout", "60"],
                         capture_output=True, text=True, timeout=1800, cwd=tmp_path, env=env)  # its cache: tmp_path
    text = out.stdout + out.stderr
    assert out.returncode == 0, text[-6000:]
    assert " passed" in text and "failed" not in text.split("SUMMARY")[-1] and "Warnings:" not in text, text[-3000:]
