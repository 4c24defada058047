"""The exported glb plays in three.js: headless Chromium (software GL) loads it with the vendored
three.js GLTFLoader, plays the clips with an AnimationMixer, reports bone positions, renders."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import threading
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from service.export import motion_to_gltf
from service.motion import Motion
from tests.helpers_browser import chromium

REPO = Path(__file__).resolve().parents[1]
VENDOR = REPO / "service" / "static" / "vendor" / "three"
PAGE = REPO / "tests" / "js" / "render_check.html"
NUM_JOINTS, F, FPS = 53, 30, 30.0
BACKGROUND = np.array([32, 32, 32])  # the page's #202020
PROBE_JOINTS = ("Root", "head", "hand_l", "hand_r", "foot_r", "index_03_l")


def make_motion(seed: int, shape: torch.Tensor) -> Motion:
    """Small joint rotations about the rest pose, a root walking along +Z, an object carried."""
    import roma

    g = torch.Generator().manual_seed(seed)
    rel = roma.rotvec_to_unitquat(0.15 * torch.randn(F, NUM_JOINTS, 3, generator=g)).numpy()
    t = np.linspace(0.0, 1.0, F)
    root = np.stack([0.1 * t, 0.0 * t, 0.5 * t], -1).astype(np.float32)
    obj_t = np.stack([0.35 + 0.0 * t, 0.9 + 0.1 * t, 0.3 + 0.5 * t], -1).astype(np.float32)
    obj_r = roma.rotvec_to_unitquat(torch.tensor(np.stack([0 * t, 1.5 * t, 0 * t], -1))).float().numpy()
    return Motion(fps=FPS, rotations=rel.astype(np.float32), root_translation=root, object_name="box",
                  object_translation=obj_t, object_rotation=obj_r, holding=np.full(F, 2),
                  shape=shape.numpy(), flags=[])


class _QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:  # keep pytest output clean
        pass


@pytest.fixture(scope="module")
def page_dir(body):
    """A temp dir served over http: the page, the vendored three.js, model.glb and expect.json."""
    shape = torch.tensor([0.5, 0.5, 0.5, 0.5, 0.5, 0.5])
    rest = body.rest(shape)
    motions = [make_motion(0, shape), make_motion(1, shape)]
    box = trimesh.creation.box((0.25, 0.2, 0.2))
    box.apply_translation((0.0, 0.1, 0.0))
    glb = motion_to_gltf(motions, body, rest, object_mesh=box)
    probes = []
    for a, m in enumerate(motions):
        with torch.no_grad():
            world = body.forward_kinematics(rest, torch.as_tensor(m.rotations)[None],
                                            torch.as_tensor(m.root_translation)[None])[0]
        for k in (0, 11, F - 1):
            probes.append({"clip": f"sample_{a}", "time": k / FPS, "joints": {
                n: world[k, body.joint(n), :3, 3].tolist() for n in PROBE_JOINTS}})
    with tempfile.TemporaryDirectory(prefix="imos_browser_") as tmp:
        d = Path(tmp)
        shutil.copy(PAGE, d / "index.html")
        (d / "vendor").mkdir()
        (d / "vendor" / "three").symlink_to(VENDOR, target_is_directory=True)
        (d / "model.glb").write_bytes(glb)
        (d / "expect.json").write_text(json.dumps({"probes": probes}))
        yield d, probes


@pytest.fixture(scope="module")
def rendered(page_dir):
    """Run headless Chromium once over the page: (status reported by the page, screenshot RGB)."""
    exe = chromium()
    d, probes = page_dir
    server = ThreadingHTTPServer(("127.0.0.1", 0), partial(_QuietHandler, directory=str(d)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        with tempfile.TemporaryDirectory(prefix="imos_chromium_") as profile:
            shot = Path(profile) / "shot.png"
            url = f"http://127.0.0.1:{server.server_address[1]}/index.html?show=sample_0&t=0.5"
            cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                   "--disable-component-update", "--disable-sync", "--no-first-run",
                   "--disable-dev-shm-usage", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                   f"--user-data-dir={profile}/user", "--window-size=640,480", "--hide-scrollbars",
                   "--virtual-time-budget=5000", f"--screenshot={shot}", "--dump-dom", url]
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
            dom = proc.stdout
            assert '<pre id="status">' in dom, f"no page DOM from chromium (rc {proc.returncode}): {proc.stderr[-2000:]}"
            status_text = dom.split('<pre id="status">', 1)[1].split("</pre>", 1)[0]
            import html

            status = json.loads(html.unescape(status_text)) if status_text.startswith("{") else {"ok": False, "error": status_text}
            assert shot.is_file(), f"chromium wrote no screenshot: {proc.stderr[-2000:]}"
            from PIL import Image

            image = np.asarray(Image.open(shot).convert("RGB")).astype(np.int32)
            if os.environ.get("IMOS_KEEP_SCREENSHOT"):
                shutil.copy(shot, os.environ["IMOS_KEEP_SCREENSHOT"])
    finally:
        server.shutdown()
        server.server_close()
    return status, image, probes


def test_three_js_loads_and_plays_the_motion(rendered):
    status, _, probes = rendered
    assert status.get("ok"), status.get("error")
    assert status["revision"] == "187" and status["orbitControls"]
    assert [c["name"] for c in status["clips"]] == ["sample_0", "sample_1"]
    for clip in status["clips"]:
        assert clip["tracks"] == NUM_JOINTS + 3  # joint rotations, root translation, object T and R
        assert clip["duration"] == pytest.approx((F - 1) / FPS, abs=1e-4)
    # the body and the object (bound to the prop bone) are both skinned, on the joints and the prop
    assert status["skinnedMeshes"] == 2 and status["bones"] == NUM_JOINTS + 1 and status["meshes"] == 2
    assert status["mixerTime"] == pytest.approx(0.5, abs=1e-6)
    # three.js's bones after mixer.setTime(k / fps) = the body model's FK at frame k
    assert len(status["probes"]) == len(probes)
    for got, want in zip(status["probes"], probes):
        assert got["clip"] == want["clip"]
        for name in PROBE_JOINTS:
            err = np.abs(np.array(got["joints"][name]) - np.array(want["joints"][name])).max()
            assert err < 1e-3, (got["clip"], got["time"], name, err)
    # the skinned body stands about a body height tall
    height = status["box"]["max"][1] - status["box"]["min"][1]
    assert 1.2 < height < 2.5


def test_screenshot_shows_the_body(rendered):
    _, image, _ = rendered
    assert image.shape[:2] == (480, 640)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    background = (np.abs(image - BACKGROUND).max(-1) <= 6)
    assert background.mean() > 0.5  # mostly background: the camera frames the scene
    # skin: reddish, lit (the body's PBR colour under the page's lights)
    skin = (r > 80) & (r > g + 10) & (g > b) & (r - b > 30)
    assert skin.mean() > 0.02, f"skin-coloured pixels: {skin.mean():.4f}"
    assert skin.mean() < 0.6
    ys, xs = np.nonzero(skin)
    assert ys.max() - ys.min() > 0.4 * image.shape[0]  # a standing figure, not a speck
    # the object: blue
    blue = (b > 100) & (b > r + 40) & (b > g + 20)
    assert blue.sum() > 200, f"object pixels: {blue.sum()}"
