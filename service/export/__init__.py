"""Exporters of synthesised motions: glTF 2.0 (.glb / .gltf), FBX, BVH and the JSON payload of the API.

    motion_to_gltf(motions, body, rest, *, include_mesh=True, object_mesh=None, binary=True,
                   fps=None, clip_names=None) -> bytes
    motion_to_fbx(motions, body, rest, *, fps, include_mesh=True, object_mesh=None, clip_names=None) -> bytes
    motion_to_bvh(motions, body, rest, *, sample=0, fps=None) -> bytes
    motion_to_json(motions, body, rest, *, include_positions=False, fps=None, decimals=6) -> dict
    export_file(fmt, motions, body, rest, *, fps, skeleton, ...) -> bytes   (what the API serves)

Both use the same node-local rotations (bind local rotation composed with the motion's
relative rotation), so the JSON and the glTF animate identically.
"""

from service.export.bvh import motion_to_bvh
from service.export.fbx import FbxUnavailable, motion_to_fbx
from service.export.gltf import BODY_COLOUR, OBJECT_COLOUR, motion_to_gltf
from service.export.motion_json import motion_to_json, node_local_rotations

FILE_FORMATS = ("glb", "gltf", "fbx", "bvh")


def export_file(fmt: str, motions, body, rest, *, fps: float, skeleton: str = "game_engine",
                include_mesh: bool = True, sample: int = 0, clip_names=None, object_mesh=None,
                cache_dir=None) -> bytes:
    """The motions (on `body`, the networks' game_engine rig) as a glb, gltf, fbx or bvh file on
    `skeleton` ("game_engine" or "mixamo": retargeted by service/body/mixamo.py, whose rig is
    built in `cache_dir` on first use)."""
    if fmt not in FILE_FORMATS:
        raise ValueError(f"format {fmt!r}; accepted: {FILE_FORMATS}")
    if skeleton == "mixamo":
        from service.body.mixamo import to_mixamo

        motions, body, rest = to_mixamo(motions, body, rest, cache_dir=cache_dir)
    elif skeleton != "game_engine":
        raise ValueError(f"skeleton {skeleton!r}; accepted: game_engine, mixamo")
    if fmt == "bvh":
        return motion_to_bvh(motions, body, rest, sample=sample, fps=fps)
    if fmt == "fbx":
        return motion_to_fbx(motions, body, rest, fps=fps, include_mesh=include_mesh, object_mesh=object_mesh,
                             clip_names=clip_names)
    return motion_to_gltf(motions, body, rest, include_mesh=include_mesh, object_mesh=object_mesh,
                          binary=fmt == "glb", fps=fps, clip_names=clip_names)


GLB_MEDIA_TYPE = "model/gltf-binary"
GLTF_MEDIA_TYPE = "model/gltf+json"

__all__ = [
    "BODY_COLOUR",
    "FILE_FORMATS",
    "FbxUnavailable",
    "export_file",
    "motion_to_bvh",
    "motion_to_fbx",
    "GLB_MEDIA_TYPE",
    "GLTF_MEDIA_TYPE",
    "OBJECT_COLOUR",
    "motion_to_gltf",
    "motion_to_json",
    "node_local_rotations",
]
