"""FBX through Blender, the real tool: our GLB imported in Blender, written as FBX, and the FBX read
back in a fresh Blender scene. One Blender worker process serves the whole module (~2 s to
start). The checks are the issue's: the prop's world positions at 5 frames match the motion
within 1 mm, the bone count is as sent, one take per sample at the request's fps, every vertex
weighted and deformed by the armature."""

from __future__ import annotations

import numpy as np
import pytest
from test_export_gltf import NUM_JOINTS, object_mesh, require_tool

from service.export import fbx
from service.export.names import clip_name
from service.export.rig import PROP_BONE

FRAMES = [0, 6, 12, 18, 24]  # 5 frames within every test motion (30 frames at 30 fps, 25 at 25)
MM = 1e-3


@pytest.fixture(scope="module")
def blender():
    require_tool(fbx.available(), f"Blender's Python (bpy): {fbx.INSTALL_HINT}")
    w = fbx.worker()
    yield w
    w.close()


def names(n: int) -> list[str]:
    return [clip_name("drink", "box", 7, i) for i in range(n)]


def read_back(blender, data: bytes, tmp_path, suffix: str, bones=(PROP_BONE,), fps: float = 24.0) -> dict:
    """Blender's view of a file, read in a fresh scene at `fps` (FBX and BVH set their own)."""
    path = tmp_path / f"file{suffix}"
    path.write_bytes(data)
    return blender.call("inspect", path=str(path), frames=FRAMES, bones=list(bones), fps=fps)


def check_takes(report: dict, motions, clips: list[str], prefix: str = "") -> None:
    """One take per sample, named by its clip, the motion's length, the prop on the object."""
    takes = {t["name"]: t for t in report["takes"]}
    assert sorted(takes) == sorted(prefix + c for c in clips)
    for m, clip in zip(motions, clips):
        t = takes[prefix + clip]
        assert t["frame_end"] - t["frame_start"] + 1 == m.num_frames
        prop = np.asarray(t["world"][PROP_BONE])
        assert np.abs(prop - m.object_translation[FRAMES]).max() < MM


def check_skinned(report: dict, meshes: int) -> None:
    assert report["armatures"] == 1 and len(report["meshes"]) == meshes
    for mesh in report["meshes"]:
        assert mesh["unweighted"] == 0 and mesh["armature_modifier"], mesh


def test_glb_imports_in_blender_as_one_rig(blender, body, rest, motions, tmp_path):
    """What the FBX path starts from: Blender reads our GLB as a rig with the prop bone (into a
    scene at the request's rate: glTF has no rate field, README "Use it in ... Blender")."""
    from service.export import motion_to_gltf

    glb = motion_to_gltf(motions, body, rest, object_mesh=object_mesh(), clip_names=names(2))
    r = read_back(blender, glb, tmp_path, ".glb", fps=30.0)
    assert [b for b, _ in r["bones"]] == [*body.joint_names, PROP_BONE]
    assert dict(r["bones"])[PROP_BONE] == body.joint_names[0]
    check_takes(r, motions, names(2))
    check_skinned(r, meshes=2)


def test_fbx_round_trip(blender, body, rest, motions, tmp_path):
    """Our FBX in a fresh Blender scene (its rate 24 fps until the file sets it)."""
    clips = names(2)
    data = fbx.motion_to_fbx(motions, body, rest, fps=30.0, object_mesh=object_mesh(), clip_names=clips)
    assert data[:18] == b"Kaydara FBX Binary"
    r = read_back(blender, data, tmp_path, ".fbx")
    assert r["fps"] == 30.0
    assert len(r["bones"]) == NUM_JOINTS + 1 and [b for b, _ in r["bones"]] == [*body.joint_names, PROP_BONE]
    check_takes(r, motions, clips, prefix="Armature|")  # Blender names an imported take "<object>|<take>"
    check_skinned(r, meshes=2)


def test_fbx_at_another_rate_and_without_the_mesh(blender, body, rest, motions, tmp_path):
    """include_mesh=False still gives a rig (the object bound to the prop); 25 fps is written as 25."""
    from service.runtime.interpolate import interpolate_motion

    clips = names(1)
    data = fbx.motion_to_fbx(motions[:1], body, rest, fps=25.0, include_mesh=False, object_mesh=object_mesh(),
                             clip_names=clips)
    r = read_back(blender, data, tmp_path, ".fbx")
    assert r["fps"] == 25.0 and len(r["bones"]) == NUM_JOINTS + 1
    check_takes(r, [interpolate_motion(motions[0], 25.0)], clips, prefix="Armature|")
    check_skinned(r, meshes=1)


def test_fbx_at_a_rate_with_no_small_fraction(blender, body, rest, motions, tmp_path):
    """Any fps in 1-120 is a valid request: 16.5076... as the fraction 15187/920 made Blender's
    export hang past the worker's timeout (a fuzzer's request); it is written at that rate."""
    from service.runtime.interpolate import interpolate_motion

    fps, clips = 16.507608774962605, names(1)
    data = fbx.motion_to_fbx(motions[:1], body, rest, fps=fps, include_mesh=False, object_mesh=object_mesh(),
                             clip_names=clips)
    r = read_back(blender, data, tmp_path, ".fbx")
    assert abs(r["fps"] - fps) < 1e-6 * fps
    m = interpolate_motion(motions[0], fps)
    takes = {t["name"]: t for t in r["takes"]}
    t = takes["Armature|" + clips[0]]
    assert t["frame_end"] - t["frame_start"] + 1 == m.num_frames


def test_mixamo_fbx_round_trip(blender, body, rest, motions, tmp_path):
    from service.body.mixamo import MIXAMO_SOURCE
    from service.export import export_file

    clips = names(1)
    data = export_file("fbx", motions[:1], body, rest, fps=30.0, skeleton="mixamo", object_mesh=object_mesh(),
                       clip_names=clips)
    r = read_back(blender, data, tmp_path, ".fbx")
    assert sorted(b for b, _ in r["bones"]) == sorted([*MIXAMO_SOURCE, PROP_BONE])
    assert dict(r["bones"])[PROP_BONE] == "mixamorig:Hips"
    check_takes(r, motions[:1], clips, prefix="Armature|")
    check_skinned(r, meshes=2)


def test_without_blender_fbx_is_refused_with_the_way_to_install_it(monkeypatch, body, rest, motions):
    monkeypatch.setattr(fbx, "blender_python", lambda: None)
    with pytest.raises(fbx.FbxUnavailable, match="make blender"):
        fbx.motion_to_fbx(motions[:1], body, rest, fps=30.0, object_mesh=object_mesh())


def test_blender_dies_with_the_process_that_started_it(body, rest, motions, tmp_path):
    """A generation worker killed mid-export (hung job, stopped server) must not leave Blender
    converting on as an orphan (a fuzzing run once piled up seven): the worker's Blender gets
    SIGKILL when its starter dies (PR_SET_PDEATHSIG), even while busy. Without it, the busy
    Blender below reads its closed stdin only after the long request."""
    import os
    import subprocess
    import sys
    import time

    from service.export import motion_to_gltf

    require_tool(fbx.available(), f"Blender's Python (bpy): {fbx.INSTALL_HINT}")
    glb = tmp_path / "long.glb"
    glb.write_bytes(motion_to_gltf(motions[:1], body, rest, include_mesh=False, object_mesh=object_mesh(),
                                  clip_names=names(1)))
    busy = f"w.call('inspect', path={str(glb)!r}, frames=list(range(10**6)), bones=[{PROP_BONE!r}], fps=30.0)"
    starter = subprocess.Popen(
        [sys.executable, "-c", f"from service.export import fbx\nw = fbx.worker()\nw._start()\n"
         f"print(w._proc.pid, flush=True)\n{busy}\n"],
        stdout=subprocess.PIPE, text=True, cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    blender_pid = int(starter.stdout.readline())
    time.sleep(6.0)  # Blender has started, imported the file and is stepping through the frames
    assert _alive(blender_pid), "Blender should run while its starter lives"
    starter.kill()
    starter.wait(10)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and _alive(blender_pid):
        time.sleep(0.1)
    alive = _alive(blender_pid)
    if alive:
        os.kill(blender_pid, 9)
    assert not alive, f"Blender (pid {blender_pid}) outlived the process that started it"


def _alive(pid: int) -> bool:
    """Running, not a zombie waiting for init to reap it."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
