"""What an upload may be (README, "Your own objects"): the formats, units, up axes and grasps
accepted, the size and mesh-quality limits, the intents each inferred kind supports, and the
error an upload that breaks them gets (UploadError: its status, code and what is accepted).
service/objects/upload.py reads them; the API's 413/415/422 answers carry LIMITS.
"""

from __future__ import annotations

from service.objects.solids import TARGET_VERTICES as LIBRARY_VERTICES

FORMATS = ("glb", "gltf", "obj", "stl", "ply")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
UP_AXES = ("+y", "-y", "+z", "-z", "+x", "-x", "auto")
DEFAULT_UP = {"glb": "+y", "gltf": "+y", "obj": "+y", "stl": "+z", "ply": "+z"}  # the formats' conventions
GRASPS = ("one_hand", "two_hands")
BASIC_INTENTS = ("lift", "pass", "inspect", "offhand")

MAX_FACES = 2_000_000  # more: 413
HAND_HELD_M = (0.02, 0.70)  # largest side of a hand-held object, metres
MIN_THICKNESS_M = 0.002  # a thinner smallest side is a sheet, not a solid (422 degenerate)
MAX_OPEN_EDGE_FRACTION = 0.02  # open or over-shared edges left after repair (more: 422)
MAX_REPAIRABLE_FRACTION = 0.10  # ... and before it: beyond this the surface is not one to repair
TARGET_VERTICES = LIBRARY_VERTICES  # the optimizer's budget, as the library's meshes
CLUSTER_ABOVE_FACES = 20_000  # denser meshes are vertex-clustered before the quadric decimation
CLUSTER_CELLS = (64, 40, 24)  # cells along the longest side for that clustering, finest first
FLAT_TILT_DEG = 20.0
FLAT_SHARE = 0.02  # a flat side is at least this share of the hull's area (a ball's facets are not)
TWO_HAND_WIDTH_M = 0.11  # a narrowest horizontal side above this is held with both hands (cubelarge 0.12)
TWO_HAND_LENGTH_M = 0.45  # a long object longer than this too (the flute, 0.6 m)
GRIP_WIDTH_M = (0.012, 0.10)  # a section a hand can close around

LIMITS = {"max_faces": MAX_FACES, "hand_held_largest_side_m": list(HAND_HELD_M),
          "min_thickness_m": MIN_THICKNESS_M, "max_open_edge_fraction": MAX_OPEN_EDGE_FRACTION,
          "decimated_vertices": TARGET_VERTICES, "formats": list(FORMATS), "units": list(UNITS),
          "up": list(UP_AXES), "grasp": list(GRASPS)}

# Intents each kind supports besides the basic four (GRAB's words, service.vocabulary).
KIND_INTENTS = {"mug": ("drink", "toast", "pour"), "vessel": ("drink", "pour"),
                "bottle": ("drink", "shake", "open", "pour"), "tool": ("use",), "stick": (),
                "ball": (), "box": ()}


class UploadError(ValueError):
    """An upload that cannot be taken: `status` (413, 415 or 422), a short `code`, what is wrong."""

    def __init__(self, status: int, code: str, message: str, accepted: dict | None = None) -> None:
        super().__init__(message)
        self.status, self.code, self.message = status, code, message
        self.accepted = accepted if accepted is not None else LIMITS
