"""A Blender process that writes FBX and reads files back; service/export/fbx.py starts it.

Runs under a Python that has Blender's `bpy` module (.venv-blender, made by `make blender`),
never under the service's own (bpy 5.0.1 needs numpy < 2): it imports only bpy and the
standard library. One JSON request per line on stdin; each reply is one line on stdout that
starts with MARK (Blender prints its own progress lines to stdout too, which the caller skips).

Requests:
    {"cmd": "glb_to_fbx", "glb": path, "fbx": path, "fps": float}
        import the GLB (service/export/gltf.py layout) with the scene at `fps` (the importer turns
        seconds into frames at the scene rate), keep the armature and its skinned meshes, and
        write a binary FBX with one take per animation (the importer's NLA strips, named by
        the glTF animation names), every frame baked, the scene rate in the file.
    {"cmd": "inspect", "path": path, "frames": [k, ...], "bones": [name, ...], "fps": 24.0}
        import a .glb, .fbx or .bvh (the scene at `fps` first) and report what a user gets: the scene rate, the
        armatures, their bones (name, parent), the takes (actions and their frame ranges), the
        meshes (vertices, how many have no weight, whether an Armature modifier deforms them),
        and for every take the world positions of `bones` at the take's frames start + k, in
        the public frame (+Y up, metres).
"""

from __future__ import annotations

import json
import sys
import traceback

bpy = None  # Blender's module, imported by main(): service/export/fbx.py reads MARK without Blender
MARK = "@@imos-blender@@ "


def _fresh(fps: float) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    # The nearest whole rate and a base that makes it exact (Blender's own presets: 29.97 is 30
    # over 1.001). A rate such as 16.5076 as the fraction 15187/920 made Blender's FBX export hang
    # (over 120 s for a 4-keyframe file).
    whole = max(1, round(fps))
    bpy.context.scene.render.fps, bpy.context.scene.render.fps_base = whole, whole / fps


def _scene_fps() -> float:
    r = bpy.context.scene.render
    return r.fps / r.fps_base


def _armature():
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    return arms[0] if arms else None


def glb_to_fbx(glb: str, fbx: str, fps: float) -> dict:
    _fresh(fps)
    bpy.ops.import_scene.gltf(filepath=glb)
    arm = _armature()
    if arm is None:
        raise ValueError("the glb has no skin, so Blender made no armature")
    # Keep the rig and what it deforms (the importer also makes bone display shapes).
    for o in list(bpy.data.objects):
        if o is not arm and not (o.type == "MESH" and o.parent is arm):
            bpy.data.objects.remove(o)
    tracks = arm.animation_data.nla_tracks if arm.animation_data else []
    # One take per NLA strip (the exporter names a strip's take by the strip alone); the
    # active action would override the strips, so it is cleared.
    arm.animation_data.action = None
    takes = []
    end = 1
    for track in tracks:
        track.mute = False  # the importer mutes them; the exporter skips muted tracks
        for strip in track.strips:
            strip.name = strip.action.name
            takes.append(strip.name)
            end = max(end, int(round(strip.frame_end)))
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 0, end
    bpy.ops.export_scene.fbx(
        filepath=fbx, object_types={"ARMATURE", "MESH"}, use_mesh_modifiers=False,
        add_leaf_bones=False, armature_nodetype="NULL", use_armature_deform_only=False,
        bake_anim=True, bake_anim_use_nla_strips=True, bake_anim_use_all_actions=False,
        bake_anim_force_startend_keying=True, bake_anim_step=1.0, bake_anim_simplify_factor=0.0,
        mesh_smooth_type="FACE", axis_forward="-Z", axis_up="Y", apply_scale_options="FBX_SCALE_ALL",
    )
    return {"takes": sorted(takes), "fps": _scene_fps()}


def _import(path: str) -> None:
    low = path.lower()
    if low.endswith((".glb", ".gltf")):
        bpy.ops.import_scene.gltf(filepath=path)
    elif low.endswith(".fbx"):
        bpy.ops.import_scene.fbx(filepath=path, use_anim=True)  # sets the scene rate from the file
    elif low.endswith(".bvh"):
        bpy.ops.import_anim.bvh(filepath=path, global_scale=1.0, use_fps_scale=False,
                                update_scene_fps=True, update_scene_duration=True,
                                axis_forward="-Z", axis_up="Y", rotate_mode="NATIVE")
    else:
        raise ValueError(f"cannot read {path}")


def _public(v) -> list[float]:
    """Blender's Z-up world -> the public frame (+Y up): (x, y, z) -> (x, z, -y)."""
    return [float(v[0]), float(v[2]), float(-v[1])]


def _takes() -> list:
    """Every action of the file, by name: the importers make one per take / animation."""
    return sorted(bpy.data.actions, key=lambda a: a.name)


def _play(arm, action) -> None:
    ad = arm.animation_data or arm.animation_data_create()
    for track in ad.nla_tracks:
        track.mute = True
    ad.action = action
    if getattr(action, "slots", None):
        ad.action_slot = action.slots[0]


def inspect(path: str, frames: list[int], bones: list[str], fps: float = 24.0) -> dict:
    # The scene's rate before the import: glTF has none (the importer turns seconds into frames at
    # the scene's rate); FBX and BVH set it. 24 by default, a rate no request uses by default.
    _fresh(fps)
    _import(path)
    arm = _armature()
    out = {"fps": _scene_fps(), "armatures": sum(o.type == "ARMATURE" for o in bpy.data.objects),
           "bones": [], "takes": [], "meshes": []}
    shapes = {pb.custom_shape for pb in arm.pose.bones} if arm is not None else set()
    for o in bpy.data.objects:
        if o.type != "MESH" or o in shapes:  # the glTF importer's bone display shape is no mesh of the file
            continue
        unweighted = sum(1 for v in o.data.vertices if not any(g.weight > 0 for g in v.groups))
        out["meshes"].append({"name": o.name, "vertices": len(o.data.vertices), "unweighted": unweighted,
                              "armature_modifier": any(m.type == "ARMATURE" and m.object is arm
                                                       for m in o.modifiers)})
    if arm is None:
        return out
    out["bones"] = [[b.name, b.parent.name if b.parent else None] for b in arm.data.bones]
    scene = bpy.context.scene
    for action in _takes():
        start, end = (int(round(f)) for f in action.frame_range)
        _play(arm, action)
        world = {}
        for k in frames:
            scene.frame_set(start + k)
            for name in bones:
                pb = arm.pose.bones[name]
                world.setdefault(name, []).append(_public((arm.matrix_world @ pb.matrix).translation))
        out["takes"].append({"name": action.name, "frame_start": start, "frame_end": end, "world": world})
    return out


COMMANDS = {"glb_to_fbx": glb_to_fbx, "inspect": inspect}


def die_with_parent() -> None:
    """Ask Linux to kill this process when the thread that started it ends (PR_SET_PDEATHSIG).

    Its stdin closing would stop it too, but only between requests: a generation worker killed
    mid-export (a hung job, a stopped server) otherwise left Blender converting for minutes as
    an orphan, and a fuzzing run piled up seven such orphans on two cores. IMOS_BLENDER_PARENT
    is the starter's pid: a parent gone before the prctl is caught by comparing it."""
    import ctypes
    import os
    import signal

    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1: PR_SET_PDEATHSIG
    parent = os.environ.get("IMOS_BLENDER_PARENT")
    if parent and os.getppid() != int(parent):
        os._exit(1)


def main() -> None:
    global bpy
    die_with_parent()
    import bpy as blender

    bpy = blender
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            req = json.loads(line)
            reply = {"ok": COMMANDS[req.pop("cmd")](**req)}
        except Exception:  # reported to the caller, who raises it; the worker stays up
            reply = {"error": traceback.format_exc()}
        sys.stdout.write(MARK + json.dumps(reply) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
