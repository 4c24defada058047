"""Exporters of synthesised motions: glTF 2.0 (.glb / .gltf) and the JSON payload of the API.

    motion_to_gltf(motions, body, rest, *, include_mesh=True, object_mesh=None, binary=True,
                   fps=None) -> bytes
    motion_to_json(motions, body, rest, *, include_positions=False, fps=None, decimals=6) -> dict

Both use the same node-local rotations (bind local rotation composed with the motion's
relative rotation), so the JSON and the glTF animate identically.
"""

from service.export.gltf import BODY_COLOUR, OBJECT_COLOUR, motion_to_gltf
from service.export.motion_json import motion_to_json, node_local_rotations, resample_motion

GLB_MEDIA_TYPE = "model/gltf-binary"
GLTF_MEDIA_TYPE = "model/gltf+json"

__all__ = [
    "BODY_COLOUR",
    "GLB_MEDIA_TYPE",
    "GLTF_MEDIA_TYPE",
    "OBJECT_COLOUR",
    "motion_to_gltf",
    "motion_to_json",
    "node_local_rotations",
    "resample_motion",
]
