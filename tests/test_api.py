"""The REST API against the real runtime and the configured model bundle (IMOS_MODEL_DIR,
default service/models/default), on the default generation workers (processes): JSON, glb and
gltf (the Khronos validator on real responses), Accept negotiation, ETag/304, HEAD, fetch by id
and regeneration after eviction, ids, bad input (never a 500; strict types, malformed JSON 400,
the output bound), readiness with a broken bundle, metrics, the vocabulary, /docs offline, the
CLI path. Load behaviour (queue, deadline, disconnects, timeouts) is in test_serving.py."""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.gateway import Gateway
from service.config import Settings, get_settings

REPO = Path(__file__).resolve().parents[1]
JS_DIR = REPO / "tests" / "js"
NUM_JOINTS = 53
BASE = {"intent": "drink", "object": "mug", "keyframes": 15, "fps": 30}


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def model_dir() -> Path:
    return get_settings().model_dir


def require_bundle() -> Path:
    d = model_dir()
    if not (d / "manifest.json").is_file():
        pytest.xfail(f"no model bundle at {d} (IMOS_MODEL_DIR): the bundled default model has not landed, so the "
                     "API cannot be tested against the real runtime")
    return d


@pytest.fixture(scope="module")
def settings(tmp_path_factory) -> Settings:
    require_bundle()
    return get_settings().replace(store_dir=tmp_path_factory.mktemp("store"), store_backend="disk",
                   max_body_bytes=4096, cors_origins="*")


@pytest.fixture(scope="module")
def app(settings):
    app = create_app(settings, load="sync")
    engine: Gateway = app.state.engine
    assert engine.ready, f"the model did not load: {engine.error}"
    return app


@pytest.fixture(scope="module")
def client(app):
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def post(client, **body):
    return client.post("/v1/motions", json={**BASE, **body})


def validate(*paths: Path) -> list[dict]:
    node = shutil.which("node")
    ok = node is not None and (JS_DIR / "node_modules" / "gltf-validator").is_dir()
    if not ok:
        msg = "node / gltf-validator missing; scripts/install_test_tools.sh installs them"
        pytest.fail(msg) if in_ci() else pytest.skip(msg)
    proc = subprocess.run([node, str(JS_DIR / "validate.mjs"), *map(str, paths)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode in (0, 1), proc.stderr
    return [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]


# ---- happy paths --------------------------------------------------------------------------------
def test_post_json(client):
    r = post(client, seed=3)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/json")
    d = r.json()
    assert d["seed"] == 3 and len(d["id"]) == 32 and r.headers["X-Motion-Id"] == d["id"]
    assert d["model"]["name"] and d["model"]["version"] and d["model"]["body_model"] == "anny"
    assert d["convention"]["up"] == "+Y" and "+Z" in d["convention"]["forward"]
    assert d["fps"] == 30.0 and d["request"]["keyframes"] == 15 and d["request"]["shape"]["height"] == 0.5
    sk = d["skeleton"]
    assert len(sk["joints"]) == NUM_JOINTS == len(sk["parents"]) == len(sk["bind_rotations"])
    assert sk["parents"][0] == -1 and sk["joints"][0] == "Root"
    (s,) = d["samples"]
    f = s["num_frames"]
    assert f == d["num_frames"] and f >= 15
    assert d["duration_s"] == pytest.approx((f - 1) / 30.0, abs=1e-4)
    q = np.array(s["rotations"])
    assert q.shape == (f, NUM_JOINTS, 4)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-4)
    assert np.array(s["root_translation"]).shape == (f, 3)
    assert "positions" not in s or s["positions"] is None
    obj = s["object"]
    assert obj["name"] == "mug" and obj["mesh"] == "/v1/objects/mug.glb"
    assert np.array(obj["translation"]).shape == (f, 3) and np.array(obj["rotation"]).shape == (f, 4)
    assert len(s["holding"]) == f and set(s["holding"]) <= {"none", "left", "right", "both"}
    assert s["holding"][0] != "none"  # frame 0 is the grasp
    assert isinstance(s["flags"], list)
    t = d["timings_ms"]
    assert {"generate", "export", "total"} <= set(t) and all(v >= 0 for v in t.values())
    assert any(k.startswith("generate.") for k in t)
    assert d["links"]["glb"] == f"/v1/motions/{d['id']}.glb"
    assert "generate" in r.headers["Server-Timing"]


def test_integers_are_json_schema_integers(client):
    """3.0 is an integer in JSON Schema (the API accepts it as 3); true and "3" are not."""
    a = post(client, seed=3, keyframes=4).json()
    b = post(client, seed=3.0, keyframes=4.0).json()
    assert a["id"] == b["id"] and b["seed"] == 3 and b["request"]["keyframes"] == 4


def test_server_picks_and_returns_the_seed(client):
    r = client.post("/v1/motions", json={"intent": "lift", "object": "apple", "keyframes": 4})
    assert r.status_code == 200, r.text
    seed = r.json()["seed"]
    assert isinstance(seed, int) and 0 <= seed < 2**31 and r.headers["X-Motion-Seed"] == str(seed)


def test_same_request_same_id_and_motion(client, app):
    a = post(client, seed=11, keyframes=6).json()
    b = post(client, seed=11, keyframes=6, format="json", include_mesh=False).json()
    assert a["id"] == b["id"] and b["cached"] is True
    assert a["samples"] == b["samples"]
    c = post(client, seed=12, keyframes=6).json()
    assert c["id"] != a["id"]
    # the id is the hash of the normalised request: defaults spelled out give the same id
    d = post(client, seed=11, keyframes=6, hands="auto", shape={"height": 0.5}, num_samples=1, in_place=False).json()
    assert d["id"] == a["id"]
    # evicted from the store, then asked again: regenerated, bit for bit the same motion
    engine = app.state.engine
    engine.store.evict(a["id"])
    e = post(client, seed=11, keyframes=6).json()
    assert e["cached"] is False and e["samples"] == a["samples"]


def test_glb_gltf_and_skeleton_pass_the_khronos_validator(client, tmp_path):
    r1 = post(client, seed=5, format="glb", num_samples=2, keyframes=8)
    assert r1.status_code == 200, r1.text
    assert r1.headers["content-type"] == "model/gltf-binary" and r1.content[:4] == b"glTF"
    assert r1.headers["Content-Disposition"] == 'inline; filename="drink-mug-5.glb"'
    r2 = client.post("/v1/motions", json={**BASE, "seed": 5, "num_samples": 2, "keyframes": 8},
                     headers={"Accept": "model/gltf+json"})
    assert r2.status_code == 200 and r2.headers["content-type"] == "model/gltf+json"
    assert r2.headers["X-Motion-Id"] == r1.headers["X-Motion-Id"]
    gltf = r2.json()
    assert gltf["asset"]["version"] == "2.0" and len(gltf["animations"]) == 2
    assert len(gltf["skins"]) == 1 and any(n.get("name") == "object_mug" for n in gltf["nodes"])
    r3 = post(client, seed=5, format="glb", include_mesh=False, keyframes=8)
    assert r3.status_code == 200 and len(r3.content) < len(r1.content) / 4
    (tmp_path / "a.glb").write_bytes(r1.content)
    (tmp_path / "b.gltf").write_bytes(r2.content)
    (tmp_path / "c.glb").write_bytes(r3.content)
    for rep in validate(tmp_path / "a.glb", tmp_path / "b.gltf", tmp_path / "c.glb"):
        assert rep["errors"] == 0, rep["messages"]


def test_options_positions_in_place_samples(client, body):
    d = post(client, seed=7, keyframes=6, include_positions=True, num_samples=2, in_place=True).json()
    assert len(d["samples"]) == 2
    for s in d["samples"]:
        p = np.array(s["positions"])
        assert p.shape == (s["num_frames"], NUM_JOINTS, 3)
        root = np.array(s["root_translation"])
        assert np.allclose(p[:, 0], root, atol=1e-4)  # joint 0 is the root
        assert not root[:, [0, 2]].any()  # in place: the root over the origin (x = z = 0)
    assert d["samples"][0]["rotations"] != d["samples"][1]["rotations"]  # independent samples


def test_accept_negotiation(client):
    body = {**BASE, "seed": 3}
    cases = {"application/json": "application/json", "model/gltf-binary": "model/gltf-binary",
             "model/gltf+json": "model/gltf+json", "*/*": "application/json",
             "text/html, model/gltf-binary;q=0.9, application/json;q=0.5": "model/gltf-binary",
             "application/json;q=0.2, model/gltf+json;q=0.8": "model/gltf+json"}
    for accept, media in cases.items():
        r = client.post("/v1/motions", json=body, headers={"Accept": accept})
        assert r.status_code == 200 and r.headers["content-type"].startswith(media), (accept, r.headers)
        assert "Accept" in r.headers.get("Vary", "")
    # an explicit format wins over the Accept header
    r = client.post("/v1/motions", json={**body, "format": "glb"}, headers={"Accept": "application/json"})
    assert r.headers["content-type"] == "model/gltf-binary"
    r = client.post("/v1/motions", json=body, headers={"Accept": "text/html"})
    assert r.status_code == 406
    assert "model/gltf-binary" in r.json()["accepted"]["media_types"]


def test_cacheable_get_url_etag_304(client):
    url = "/v1/motions.glb?intent=drink&object=mug&seed=3&keyframes=6"
    r = client.get(url)
    assert r.status_code == 200 and r.content[:4] == b"glTF", r.text[:300]
    etag, cc = r.headers["ETag"], r.headers["Cache-Control"]
    assert etag and "public" in cc and "max-age=" in cc
    r304 = client.get(url, headers={"If-None-Match": etag})
    assert r304.status_code == 304 and r304.content == b"" and r304.headers["ETag"] == etag
    assert client.get(url, headers={"If-None-Match": '"something-else"'}).status_code == 200
    j = client.get("/v1/motions.json?intent=drink&object=mug&seed=3&keyframes=6&height=0.5")
    assert j.status_code == 200 and j.json()["id"] == r.headers["X-Motion-Id"]  # same motion, same id
    assert j.headers["ETag"] != etag
    assert client.get("/v1/motions.json?intent=drink&object=mug&seed=3&keyframes=6",
                      headers={"If-None-Match": j.headers["ETag"]}).status_code == 304
    # the same motion as POST gives
    p = post(client, seed=3, keyframes=6).json()
    assert p["id"] == j.json()["id"] and p["samples"] == j.json()["samples"]
    # seed defaults to 0 in the URL form, so the URL names one motion
    a = client.get("/v1/motions.json?intent=lift&object=apple&keyframes=4").json()
    assert a["seed"] == 0


def test_fetch_by_id_and_regenerate_on_store_miss(client, app):
    d = post(client, seed=21, keyframes=6).json()
    mid = d["id"]
    g = client.get(f"/v1/motions/{mid}")
    assert g.status_code == 200 and g.json()["cached"] is True and g.json()["samples"] == d["samples"]
    assert "immutable" in g.headers["Cache-Control"] and g.headers["ETag"]
    assert client.get(f"/v1/motions/{mid}", headers={"If-None-Match": g.headers["ETag"]}).status_code == 304
    glb = client.get(f"/v1/motions/{mid}.glb")
    assert glb.status_code == 200 and glb.content[:4] == b"glTF"
    assert client.get(f"/v1/motions/{mid}.json").json()["samples"] == d["samples"]
    assert client.get(f"/v1/motions/{mid}", headers={"Accept": "model/gltf-binary"}).content[:4] == b"glTF"
    # the motion leaves the store (eviction): the next fetch regenerates it, bit for bit
    engine = app.state.engine
    engine.store.evict(mid)
    assert engine.store.get(mid) is None
    again = client.get(f"/v1/motions/{mid}")
    assert again.status_code == 200 and again.json()["cached"] is False
    assert again.json()["samples"] == d["samples"] and again.json()["seed"] == 21
    assert engine.store.get(mid) is not None
    # unknown ids
    r = client.get("/v1/motions/" + "0" * 32)
    assert r.status_code == 404 and r.json()["error"] == "unknown_motion"
    r = client.get("/v1/motions/not-an-id.glb")
    assert r.status_code == 404 and r.json()["error"] == "unknown_motion"


def test_store_bounds(tmp_path, client, app):
    from service.api.store import DiskStore

    item = app.state.engine.store.get(post(client, seed=3).json()["id"])
    store = DiskStore(tmp_path, max_items=2, max_bytes=10**9, max_age_s=3600)
    for i in range(4):
        store.put(replace(item, id=f"{i:032x}"))
    st = store.stats()
    assert st["items"] == 2 and st["records"] == 4  # records outlive their motions
    assert store.get(f"{0:032x}") is None and store.get_record(f"{0:032x}") is not None
    assert store.get(f"{3:032x}") is not None
    assert len(list((tmp_path / "motions").glob("*.npz"))) == 2  # evicted files are gone from disk
    old = DiskStore(tmp_path / "age", max_items=10, max_bytes=10**9, max_age_s=0.0)
    old.put(replace(item, id="f" * 32, created=0.0))
    assert old.get("f" * 32) is None and old.get_record("f" * 32) is not None
    tiny = DiskStore(tmp_path / "bytes", max_items=10, max_bytes=1, max_age_s=3600)
    tiny.put(replace(item, id="e" * 32))
    assert tiny.stats()["items"] == 0


def test_store_reopens_its_folder_and_never_scans_on_write(tmp_path, client, app, monkeypatch):
    from service.api import store as store_mod

    item = app.state.engine.store.get(post(client, seed=3).json()["id"])
    a = store_mod.DiskStore(tmp_path, max_items=3, max_bytes=10**9, max_age_s=3600)
    for i in range(5):
        a.put(replace(item, id=f"{i:032x}"))

    def no_scan(*args):
        raise AssertionError("a write scanned the store folder")

    b = store_mod.DiskStore(tmp_path, max_items=3, max_bytes=10**9, max_age_s=3600)  # reads the folder once
    assert b.stats() == a.stats() and b.get(f"{4:032x}") is not None and b.get(f"{1:032x}") is None
    monkeypatch.setattr(store_mod, "_scan", no_scan)
    monkeypatch.setattr(store_mod.os, "scandir", no_scan)
    for i in range(5, 40):
        b.put(replace(item, id=f"{i:032x}"))
    assert b.stats()["items"] == 3 and b.get(f"{39:032x}") is not None


# ---- bad input: 4xx with what is accepted, never a 500 ---------------------------------------------
def _err(r, status: int) -> dict:
    assert r.status_code == status, (r.status_code, r.text[:500])
    assert r.headers["content-type"].startswith("application/json")
    body = r.json()
    assert body["error"] and body["message"]
    return body


def test_unknown_names_give_the_nearest(client):
    b = _err(post(client, object="mugg"), 422)
    (item,) = b["details"]
    assert item["loc"] == ["body", "object"] and "mug" in item["nearest"] and "mug" in b["message"]
    b = _err(post(client, intent="drnk"), 422)
    assert "drink" in b["details"][0]["nearest"]
    b = _err(client.get("/v1/motions.glb?intent=drink&object=cupp"), 422)
    assert "cup" in b["details"][0]["nearest"]
    b = _err(client.get("/v1/objects/mugg.glb"), 404)
    assert "mug" in b["details"][0]["nearest"]


@pytest.mark.parametrize("body, where", [
    ({"fps": 0}, "fps"), ({"fps": 500}, "fps"), ({"fps": -1}, "fps"),
    ({"num_samples": 0}, "num_samples"), ({"num_samples": 17}, "num_samples"),
    ({"keyframes": 1}, "keyframes"), ({"keyframes": 61}, "keyframes"), ({"keyframes": "many"}, "keyframes"),
    ({"seed": -1}, "seed"), ({"seed": 2**40}, "seed"), ({"seed": 1.5}, "seed"), ({"seed": True}, "seed"),
    ({"seed": "3"}, "seed"), ({"keyframes": 4.5}, "keyframes"), ({"fps": "30"}, "fps"), ({"fps": True}, "fps"),
    ({"in_place": 0}, "in_place"), ({"include_mesh": "yes"}, "include_mesh"), ({"intent": ""}, "intent"),
    ({"shape": {"height": True}}, "height"), ({"object_position": [0.1, True, 0.3]}, "object_position"),
    ({"shape": {"height": 1.5}}, "height"), ({"shape": {"height": -0.1}}, "height"),
    ({"shape": {"tallness": 0.5}}, "tallness"), ({"shape": [0.5, 0.5]}, "shape"),
    ({"object_position": [0.1, 0.9]}, "object_position"), ({"object_position": [0.1, 0.9, 0.3, 1.0]}, "object_position"),
    ({"object_position": [0.1, 0.9, 30.0]}, "object_position"), ({"object_position": "near"}, "object_position"),
    ({"hands": "three"}, "hands"), ({"format": "obj"}, "format"), ({"samples": 2}, "samples"),
    ({"num_samples": 16, "keyframes": 60}, "body"), ({"intent": 5}, "intent"),
])
def test_bad_numbers_and_shapes_give_422(client, body, where):
    b = _err(post(client, **{"seed": 1, **body}), 422)
    locs = [str(x) for i in b["details"] for x in i["loc"]]
    assert where in locs, b
    assert all("accepted" in i for i in b["details"] if i["type"] != "value_error"), b


@pytest.mark.parametrize("raw", ['{"intent": "drink", "object": "mug", "fps": NaN}',
                                 '{"intent": "drink", "object": "mug", "fps": Infinity}',
                                 '{"intent": "drink", "object": "mug", "shape": {"age": -Infinity}}',
                                 '{"intent": "drink", "object": "mug", "object_position": [0.1, NaN, 0.3]}',
                                 '[1, 2, 3]', '"drink"', ''])
def test_nan_infinity_and_wrong_json_give_422(client, raw):
    r = client.post("/v1/motions", content=raw.encode(), headers={"Content-Type": "application/json"})
    b = _err(r, 422)
    assert b["details"], b


@pytest.mark.parametrize("raw", [b'{"intent": "drink", "object": "mug"', b'{"intent": drink}', b"\xff\xfe{}",
                                 b"[" * 2000 + b"]" * 2000])
def test_malformed_json_gives_a_documented_400(client, raw):
    r = client.post("/v1/motions", content=raw, headers={"Content-Type": "application/json"})
    b = _err(r, 400)
    assert b["error"] == "malformed_json" and b["details"][0]["type"] == "json_invalid"


def test_body_not_sent_as_json_gives_415(client):
    raw = json.dumps({**BASE, "seed": 1}).encode()
    for ctype in ("text/plain", "application/x-www-form-urlencoded"):
        b = _err(client.post("/v1/motions", content=raw, headers={"Content-Type": ctype}), 415)
        assert b["accepted"]["content_type"] == "application/json"
    long_type = "text/" + "x" * 5000
    b = _err(client.post("/v1/motions", content=raw, headers={"Content-Type": long_type}), 415)
    assert len(b["message"]) < 300  # the bad value is quoted only in part


def test_out_of_reach_object_position_gives_422(client):
    b = _err(post(client, seed=1, keyframes=4, object_position=[0.0, 0.3, 2.0]), 422)
    assert "reach" in b["message"] and b["details"][0]["type"] == "position_reach"
    ok = post(client, seed=1, keyframes=4, object_position=[0.1, 0.85, 0.35])
    assert ok.status_code == 200, ok.text


def test_query_errors(client):
    for q in ("fps=nan", "fps=0", "num_samples=99", "object_position=1,2", "object_position=a,b,c", "height=2",
              "seed=-3", "object_position=3,0,0", "object_position=0.1,0.9,0.3%0a"):
        _err(client.get(f"/v1/motions.json?intent=drink&object=mug&{q}"), 422)
    _err(client.get("/v1/motions.json?object=mug"), 422)


def test_the_response_is_bounded(client, app):
    limit = app.state.engine.settings.max_output_frames
    for r in (post(client, seed=1, keyframes=60, fps=120, num_samples=2),
              client.get("/v1/motions.json?intent=drink&object=mug&keyframes=60&fps=120&num_samples=2")):
        b = _err(r, 422)
        assert b["error"] == "output_too_large" and b["accepted"]["max_output_frames"] == limit
        assert b["details"][0]["type"] == "output_limit" and str(limit) in b["message"]
    ok = post(client, seed=1, keyframes=60, fps=120)  # one sample of the longest motion fits
    assert ok.status_code == 200 and ok.json()["num_frames"] <= limit


def test_an_fbx_file_has_its_own_lower_bound(client):
    """Blender is slow per frame: an FBX over FBX_MAX_OUTPUT_FRAMES is a 422 before any work, by
    POST, by query and by id, while the same motion as JSON is served."""
    from service.limits import FBX_MAX_OUTPUT_FRAMES

    big = dict(seed=1, keyframes=60, fps=120)  # 886 frames: under IMOS_MAX_OUTPUT_FRAMES, over the FBX limit
    ok = post(client, **big)
    assert ok.status_code == 200 and FBX_MAX_OUTPUT_FRAMES < ok.json()["num_frames"], ok.text
    for r in (post(client, **big, format="fbx"),
              client.get("/v1/motions.fbx?intent=drink&object=mug&seed=1&keyframes=60&fps=120"),
              client.get(f"/v1/motions/{ok.json()['id']}.fbx")):
        b = _err(r, 422)
        assert b["details"][0]["type"] == "output_limit" and f"limit of {FBX_MAX_OUTPUT_FRAMES}" in b["message"]


def test_output_frames_counts_what_the_runtime_makes(client):
    from service.api.schemas import output_frames

    for kf, fps in ((15, 30.0), (4, 8.0), (6, 25.0), (2, 1.0)):
        d = post(client, seed=2, keyframes=kf, fps=fps).json()
        assert d["num_frames"] == output_frames(kf, fps, d["model"]["keyframe_fps"]), (kf, fps)


def test_oversize_body_gives_413(client, settings):
    big = {**BASE, "intent": "drink", "pad": "x" * (settings.max_body_bytes + 10)}
    b = _err(client.post("/v1/motions", json=big), 413)
    assert b["accepted"]["max_body_bytes"] == settings.max_body_bytes

    def chunks():  # no Content-Length: counted while reading
        yield b'{"intent": "drink", "object": "mug", "pad": "'
        for _ in range(10):
            yield b"x" * 1000
        yield b'"}'
    b = _err(client.post("/v1/motions", content=chunks(), headers={"Content-Type": "application/json"}), 413)
    assert b["error"] == "payload_too_large"


def test_wrong_method_and_path_are_json(client):
    _err(client.get("/v1/nothing"), 404)
    r = client.delete("/v1/motions")
    _err(r, 405)
    assert "POST" in r.headers["allow"]


# ---- HEAD, ids and ETags ------------------------------------------------------------------------
def test_head_on_every_get_route(client, app):
    mid = post(client, seed=31, keyframes=4).json()["id"]
    gets = [r.path for r in app.routes if "GET" in getattr(r, "methods", ()) and "{" not in r.path]
    urls = {p: p for p in gets if not p.startswith("/v1/motions.")}
    urls.update({"/v1/motions.glb": "/v1/motions.glb?intent=drink&object=mug&keyframes=4",
                 "/v1/motions.gltf": "/v1/motions.gltf?intent=drink&object=mug&keyframes=4",
                 "/v1/motions.json": "/v1/motions.json?intent=drink&object=mug&keyframes=4",
                 "/v1/motions/{motion_id}": f"/v1/motions/{mid}", "/v1/motions/{motion_id}.glb": f"/v1/motions/{mid}.glb",
                 "/v1/motions/{motion_id}.gltf": f"/v1/motions/{mid}.gltf",
                 "/v1/motions/{motion_id}.json": f"/v1/motions/{mid}.json", "/v1/objects/{name}.glb": "/v1/objects/mug.glb"})
    templated = {r.path for r in app.routes if "GET" in getattr(r, "methods", ()) and "{" in r.path}
    assert templated <= set(urls), templated - set(urls)
    for path, url in urls.items():
        g, h = client.get(url), client.head(url)
        assert h.status_code == g.status_code == 200, (path, h.status_code, g.status_code)
        assert h.content == b"" and h.headers["content-type"] == g.headers["content-type"], path
        n = int(h.headers["content-length"])
        if path == "/metrics" or g.headers["content-type"].startswith("application/json") and "motions" in path:
            assert abs(n - len(g.content)) < 0.05 * len(g.content), path  # timings differ in their digits
        else:
            assert n == len(g.content), path
    assert client.head("/v1/motions/" + "0" * 32).status_code == 404


def test_ids_are_matched_whole_and_echoed_short(client):
    mid = post(client, seed=32, keyframes=4).json()["id"]
    for bad in (f"{mid}%0a", f"{mid}%0A.glb", f"{mid}0", mid.upper(), "%0a" + mid):
        r = client.get(f"/v1/motions/{bad}", headers={"If-None-Match": "*"})
        assert _err(r, 404)["error"] == "unknown_motion", bad
        assert "\n" not in r.headers.get("etag", "")
    b = _err(client.get("/v1/motions/" + "a" * 7000), 404)
    assert len(json.dumps(b)) < 400
    b = _err(client.post("/v1/motions", json={**BASE, "k" * 3000: 1}), 422)  # an unknown field's name
    assert len(json.dumps(b)) < 1000


def test_if_none_match_on_an_unknown_id_is_404(client):
    unknown = "0123456789abcdef" * 2
    for inm in ("*", f'W/"{unknown}-json-r-0"', f'"{unknown}"'):
        assert _err(client.get(f"/v1/motions/{unknown}", headers={"If-None-Match": inm}), 404)
    d = post(client, seed=33, keyframes=4)
    r = client.get(f"/v1/motions/{d.json()['id']}", headers={"If-None-Match": "*"})
    assert r.status_code == 304 and r.headers["ETag"]


# ---- operations -----------------------------------------------------------------------------------
def test_health_ready_and_metrics(client):
    assert client.get("/healthz").json() == {"status": "ok"}
    r = client.get("/readyz")
    assert r.status_code == 200 and r.json()["ready"] is True and r.json()["state"] == "ready"
    assert r.json()["model"]["fingerprint"]
    post(client, object="mugg")  # an error to count
    m = client.get("/metrics")
    assert m.status_code == 200 and m.headers["content-type"].startswith("text/plain")
    text = m.text
    assert 'imos_http_requests_total{method="POST",route="/v1/motions",status="200"}' in text
    assert 'imos_http_errors_total{code="invalid_request",route="/v1/motions",status="422"}' in text
    assert 'imos_http_request_duration_seconds_bucket{le="0.1",method="POST",route="/v1/motions"}' in text
    for stage in ("generate", "export_json", "export_glb", "store_get", "total"):
        assert f'imos_stage_duration_seconds_count{{stage="{stage}"}}' in text, stage
    assert "imos_ready 1.0" in text and "imos_store_lookups_total" in text


def test_readyz_not_ready_with_a_broken_bundle(tmp_path):
    pytest.importorskip("service.runtime", reason="the runtime (service/runtime) is not in this tree")
    broken = tmp_path / "bundle"
    broken.mkdir()
    (broken / "manifest.json").write_text("{not json")
    s = get_settings().replace(model_dir=broken, store_backend="memory", workers=1)
    with TestClient(create_app(s, load="sync"), raise_server_exceptions=False) as c:
        assert c.get("/healthz").status_code == 200
        r = c.get("/readyz")
        assert r.status_code == 503
        body = r.json()
        assert body["ready"] is False and body["state"] == "failed" and "manifest.json" in body["error"]
        p = c.post("/v1/motions", json=BASE)
        assert p.status_code == 503 and p.json()["error"] == "not_ready" and "Retry-After" in p.headers
        assert c.get("/v1/vocabulary").status_code == 200  # the vocabulary needs no model
        assert "imos_ready 0.0" in c.get("/metrics").text
    missing = s.replace(model_dir=tmp_path / "nowhere", worker_mode="thread")
    with TestClient(create_app(missing, load="sync")) as c:
        assert c.get("/readyz").status_code == 503 and "not found" in c.get("/readyz").json()["error"]


def test_vocabulary_and_object_meshes(client, tmp_path):
    v = client.get("/v1/vocabulary").json()
    names = {o["name"]: o for o in v["objects"]}
    assert len(names) == 51 and names["mug"]["grasp_type"] and len(names["mug"]["extents"]) == 3
    assert isinstance(names["binoculars"]["two_handed"], bool) and "drink" in names["mug"]["intents"]
    intents = {i["name"]: i for i in v["intents"]}
    assert "mug" in intents["drink"]["objects"] and "binoculars" in intents["see"]["two_handed_objects"]
    assert v["body"]["model"] == "anny"
    assert v["body"]["shape"]["height"] == {"min": 0.0, "max": 1.0, "default": 0.5,
                                            "description": v["body"]["shape"]["height"]["description"]}
    assert v["limits"]["fps"]["max"] == 120 and v["limits"]["num_samples"]["max"] == 16
    assert v["hands"] == ["auto", "left", "right", "both"]
    r = client.get(names["mug"]["mesh"])
    assert r.status_code == 200 and r.content[:4] == b"glTF"
    (tmp_path / "mug.glb").write_bytes(r.content)
    (rep,) = validate(tmp_path / "mug.glb")
    assert rep["errors"] == 0, rep["messages"]


def test_docs_work_offline(client):
    page = client.get("/docs")
    assert page.status_code == 200 and "swagger-ui-bundle.js" in page.text
    assert "://" not in page.text  # nothing from another host (no CDN)
    for asset in ("swagger-ui-bundle.js", "swagger-ui.css"):
        r = client.get(f"/static/vendor/swagger-ui/{asset}")
        assert r.status_code == 200 and len(r.content) > 10_000, asset
    assert client.get("/openapi.json").json()["openapi"].startswith("3.1")  # Swagger UI 5 renders 3.1


def test_cors_exposes_the_motion_headers(client):
    r = client.get("/v1/motions.json?intent=drink&object=mug&seed=3&keyframes=6",
                   headers={"Origin": "http://example.test"})
    assert r.headers["access-control-allow-origin"] == "*"
    assert "X-Motion-Id" in r.headers["access-control-expose-headers"]


# ---- the CLI's code path ------------------------------------------------------------------------
def test_generate_command_writes_the_api_output(client, tmp_path, monkeypatch):
    from service.api.commands import add_generate_arguments, run_generate

    monkeypatch.setenv("IMOS_MODEL_DIR", str(model_dir()))
    p = argparse.ArgumentParser()
    add_generate_arguments(p)
    out = tmp_path / "out.json"
    assert run_generate(p.parse_args(["--intent", "drink", "--object", "mug", "--seed", "3", "--keyframes", "6",
                                      "--shape", "height=0.5", "-o", str(out)])) == 0
    d = json.loads(out.read_text())
    api = client.get("/v1/motions.json?intent=drink&object=mug&seed=3&keyframes=6").json()
    assert d["id"] == api["id"] and d["samples"] == api["samples"]
    glb = tmp_path / "out.glb"
    assert run_generate(p.parse_args(["--intent", "drink", "--object", "mug", "--seed", "3", "--keyframes", "6",
                                      "-o", str(glb)])) == 0
    assert glb.read_bytes()[:4] == b"glTF"
    assert run_generate(p.parse_args(["--intent", "drink", "--object", "mugg", "-o", str(glb)])) == 2
    assert run_generate(p.parse_args(["--intent", "drink", "--object", "mug", "--fps", "0", "-o", str(glb)])) == 2


def test_no_500_in_the_metrics(client):
    """Every response this app gave (in this module, and at least the three below when the test
    runs alone) is counted, and not one was a 500."""
    assert post(client).status_code == 200
    assert post(client, intent="nope").status_code == 422
    assert client.get("/v1/motions/" + "0" * 32).status_code == 404
    lines = [line for line in client.get("/metrics").text.splitlines() if line.startswith("imos_http_requests_total")]
    counted = {line.split('status="')[1][:3] for line in lines}
    assert {"200", "422", "404"} <= counted
    assert "500" not in counted
    assert not any(math.isnan(float(line.split()[-1])) for line in lines)


# ---- game-engine formats: fbx, bvh, skeleton=mixamo, sample (service/export, service/body/mixamo.py) ----
from service.export import fbx  # noqa: E402  (this section's own imports)

FBX, BVH = "application/vnd.autodesk.fbx", "application/x-bvh"


def test_fbx_and_bvh_by_format_and_by_accept(client):
    if not fbx.available():
        pytest.skip(fbx.INSTALL_HINT)
    r = post(client, seed=5, keyframes=6, num_samples=2, format="fbx")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == FBX and r.content[:18] == b"Kaydara FBX Binary"
    assert r.headers["Content-Disposition"] == 'inline; filename="drink-mug-5.fbx"'
    again = client.get(f"/v1/motions/{r.headers['X-Motion-Id']}.fbx")
    assert again.status_code == 200 and again.content == r.content  # deterministic, served from the cache
    b = client.post("/v1/motions", json={**BASE, "seed": 5, "keyframes": 6, "num_samples": 2, "sample": 1},
                    headers={"Accept": BVH})
    assert b.status_code == 200 and b.headers["content-type"] == BVH and b.content.startswith(b"HIERARCHY\nROOT Root")
    assert b.headers["X-Motion-Id"] == r.headers["X-Motion-Id"]
    assert b"JOINT prop" in b.content
    b0 = client.get(f"/v1/motions/{r.headers['X-Motion-Id']}.bvh")  # sample 0 differs from sample 1
    assert b0.status_code == 200 and b0.content != b.content


def test_bvh_sample_range(client):
    r = post(client, seed=5, keyframes=6, num_samples=2, format="bvh", sample=2)
    assert r.status_code == 422 and "sample" in r.text
    ok = post(client, seed=5, keyframes=6, num_samples=2, format="bvh")
    bad = client.get(f"/v1/motions/{ok.headers['X-Motion-Id']}.bvh?sample=3")
    assert bad.status_code == 422 and bad.json()["error"] == "invalid_request", bad.text


def test_mixamo_by_query_url(client):
    r = client.get("/v1/motions.bvh", params={"intent": "drink", "object": "mug", "keyframes": 6,
                                               "skeleton": "mixamo"})
    assert r.status_code == 200, r.text
    assert r.content.startswith(b"HIERARCHY\nROOT mixamorig:Hips") and "mixamo" in r.headers["ETag"]
    bad = client.get("/v1/motions.glb", params={"intent": "drink", "object": "mug", "skeleton": "unreal"})
    assert bad.status_code == 422 and "skeleton" in bad.text


def test_every_gltf_option_combination_validates(client, tmp_path):
    """format x include_mesh x skeleton x in_place, real responses: 0 errors, 0 warnings."""
    files = []
    for in_place in (False, True):
        for skeleton in ("game_engine", "mixamo"):
            for fmt in ("glb", "gltf"):
                for mesh in (True, False):
                    r = post(client, seed=3, keyframes=6, num_samples=2, format=fmt, include_mesh=mesh,
                             skeleton=skeleton, in_place=in_place)
                    assert r.status_code == 200, r.text
                    files.append(tmp_path / f"{in_place}-{skeleton}-{mesh}.{fmt}")
                    files[-1].write_bytes(r.content)
    reports = validate(*files)
    assert len(reports) == len(files) == 16
    for path, rep in zip(files, reports):
        assert rep["errors"] == 0 and rep["warnings"] == 0, (path.name, rep["messages"])


def test_clip_names_say_what_they_are(client):
    g = post(client, seed=9, keyframes=6, num_samples=2, format="gltf").json()
    assert [a["name"] for a in g["animations"]] == ["drink_mug_seed9_s0", "drink_mug_seed9_s1"]
    assert all(":" not in n.get("name", "") for n in g["nodes"])


def test_fbx_without_blender_is_a_501_saying_how_to_install(monkeypatch, body):
    """The engine's answer (the workers of the app above may be other processes, so it is asked
    directly): 501 fbx_unavailable with the install command."""
    from types import SimpleNamespace

    import torch

    from service.api.engine import Engine
    from service.api.errors import ApiError
    from test_export_gltf import make_motion

    monkeypatch.setattr(fbx, "blender_python", lambda: None)
    shape = torch.full((6,), 0.5)
    m = make_motion(0, shape)
    m.object_name = "mug"
    item = SimpleNamespace(id="0" * 32, seed=1, motions=[m],
                           spec={"intent": "drink", "object": "mug"})
    engine = SimpleNamespace(body=body, settings=SimpleNamespace(anny_cache_dir=None))
    with pytest.raises(ApiError) as e:
        Engine._export_file(engine, item, "fbx", body.rest(shape), 30.0, True, "game_engine", 0)
    assert e.value.status == 501 and e.value.code == "fbx_unavailable" and "make blender" in e.value.message
