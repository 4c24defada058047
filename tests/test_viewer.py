"""The viewer page, end to end: a real uvicorn server on a free loopback port (the real runtime
and model bundle), headless Chromium opens /viewer, which fetches /v1/motions.glb and plays it
with the vendored three.js; the page's status and a screenshot show a skinned body drawn."""

from __future__ import annotations

import html
import json
import os
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from service.api.app import create_app
from service.config import get_settings
from tests.helpers_browser import chromium

W, H = 800, 600
BACKGROUND = np.array([32, 32, 32])  # the viewer's #202020


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """uvicorn serving the app (model loaded first) on 127.0.0.1:<free port>, in a thread."""
    import uvicorn

    settings = get_settings()
    if not (settings.model_dir / "manifest.json").is_file():
        pytest.xfail(f"no model bundle at {settings.model_dir}: the bundled default model has not landed")
    settings = settings.replace(store_backend="memory", object_dir=tmp_path_factory.mktemp("objects"))
    app = create_app(settings, load="sync")
    assert app.state.engine.ready, app.state.engine.error
    port = free_port()
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", access_log=False))
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while not srv.started:
        assert time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    yield url
    srv.should_exit = True
    thread.join(10)


def test_viewer_page_serves_its_assets(server):
    page = httpx.get(f"{server}/viewer")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert "importmap" in page.text and "://" not in page.text  # everything from this server, no CDN
    for path in ("/static/viewer.js", "/static/viewer.css", "/static/vendor/three/build/three.module.js",
                 "/static/vendor/three/examples/jsm/loaders/GLTFLoader.js",
                 "/static/vendor/three/examples/jsm/controls/OrbitControls.js"):
        r = httpx.get(server + path)
        assert r.status_code == 200, path
    assert "javascript" in httpx.get(f"{server}/static/viewer.js").headers["content-type"]


def open_page(server: str, query: str, budget_ms: int = 8000) -> tuple[dict, np.ndarray]:
    """Headless Chromium on /viewer?query: the page's status (JSON) and a screenshot."""
    exe = chromium()
    with tempfile.TemporaryDirectory(prefix="imos_viewer_") as profile:
        shot = Path(profile) / "shot.png"
        cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
               "--use-angle=swiftshader", "--enable-unsafe-swiftshader", f"--user-data-dir={profile}/user",
               f"--window-size={W},{H}", "--hide-scrollbars", f"--virtual-time-budget={budget_ms}",
               f"--screenshot={shot}", "--dump-dom", f"{server}/viewer?{query}"]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        dom = proc.stdout
        assert '<pre id="status">' in dom, f"no DOM from chromium (rc {proc.returncode}): {proc.stderr[-2000:]}"
        text = html.unescape(dom.split('<pre id="status">', 1)[1].split("</pre>", 1)[0])
        status = json.loads(text) if text.startswith("{") else {"ok": False, "error": text}
        assert shot.is_file(), proc.stderr[-2000:]
        from PIL import Image

        image = np.asarray(Image.open(shot).convert("RGB")).astype(np.int32)
        if os.environ.get("IMOS_KEEP_SCREENSHOT"):
            shutil.copy(shot, os.environ["IMOS_KEEP_SCREENSHOT"])
    return status, image


@pytest.fixture(scope="module")
def rendered(server):
    query = "intent=drink&object=mug&seed=3&num_samples=2&t=0.6&paused=1"
    # generate once before the browser asks (then the page's fetch is a store hit)
    r = httpx.get(f"{server}/v1/motions.glb?intent=drink&object=mug&seed=3&num_samples=2", timeout=120)
    assert r.status_code == 200, r.text[:300]
    return open_page(server, query)


def test_viewer_plays_a_motion_while_it_streams(server):
    """?stream=1: the page reads POST /v1/motions/stream line by line, draws the grasp frame as
    soon as it arrives (before the closing line), then loads the finished glb by the closing
    line's link."""
    status, _ = open_page(server, "intent=pass&object=camera&seed=12&stream=1")
    assert status.get("ok"), status.get("error")
    stream = status["stream"]
    assert stream["done"] and stream["frames"] == stream["numFrames"] > 1
    assert stream["readsAfterFirstFrame"] >= 1 and stream["firstFrameMs"] is not None  # frames kept coming
    assert stream["endId"] == stream["id"] == status["motionId"]  # the glb is the streamed motion's
    # the body and the object (on the prop bone) skinned; clips named intent_object_seed_sample
    assert status["skinnedMeshes"] == 2 and status["clips"][0]["name"] == "pass_camera_seed12_s0"


def test_viewer_loads_and_plays_the_motion(rendered):
    status, _ = rendered
    assert status.get("ok"), status.get("error")
    assert status["revision"] == "187"
    assert [c["name"] for c in status["clips"]] == ["drink_mug_seed3_s0", "drink_mug_seed3_s1"]
    assert status["skinnedMeshes"] == 2 and status["bones"] == 53 + 1 and status["meshes"] == 2  # + the prop
    assert status["state"] == "paused" and status["time"] == pytest.approx(0.6, abs=1e-3)
    assert len(status["motionId"]) == 32 and status["seed"] == 3
    height = status["box"]["max"][1] - status["box"]["min"][1]
    assert 1.2 < height < 2.5


def test_screenshot_shows_a_body(rendered):
    _, image = rendered
    assert image.shape[:2] == (H, W)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    view = image[60:]  # below the control bar
    assert (np.abs(view - BACKGROUND).max(-1) <= 12).mean() > 0.3  # mostly background
    skin = (r > 80) & (r > g + 10) & (g > b) & (r - b > 30)  # the body's lit skin colour
    assert skin.mean() > 0.02, f"skin-coloured pixels: {skin.mean():.4f}"
    ys, _ = np.nonzero(skin)
    assert ys.max() - ys.min() > 0.3 * H  # a figure, not a speck
    blue = (b > 100) & (b > r + 40) & (b > g + 20)  # the object
    assert blue.sum() > 50, f"object pixels: {blue.sum()}"


def test_viewer_plays_an_uploaded_object(server):
    """An object uploaded (POST /v1/objects, as the page's upload button does) and opened by its id:
    the page takes its name and intents from GET /v1/objects/{id}, lists it, and plays its motion."""
    from service.objects.upload_samples import as_file, sample

    page = httpx.get(f"{server}/viewer").text
    assert 'id="upload"' in page and "accept=\".glb,.gltf,.obj,.stl,.ply\"" in page
    up = httpx.post(f"{server}/v1/objects?filename=tumbler.obj&name=tumbler",
                    content=as_file(sample("tumbler").build(), "obj"), timeout=60)
    assert up.status_code == 201, up.text[:300]
    oid = up.json()["id"]
    status, _ = open_page(server, f"object={oid}&intent=drink&seed=2&paused=1&t=0.5", budget_ms=20000)
    assert status.get("ok"), status.get("error")
    assert status["upload"] == {"id": oid, "name": "tumbler", "kind": "vessel", "intents": up.json()["intents"]}
    assert status["request"]["object"] == oid and status["skinnedMeshes"] == 2 and status["meshes"] == 2
