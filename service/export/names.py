"""Names in exported files that survive every format and engine we target (FBX, BVH, glTF, Unity,
Unreal, Blender): ASCII letters, digits and underscores only. FBX reads ':' as a namespace
separator and '|' as a take separator; BVH names cannot hold spaces.

One definition of the prop bone and of the clip names, imported by every exporter.
"""

from __future__ import annotations

import re

PROP_BONE = "prop"  # the bone carrying the held object's 6-DoF pose, a child of the skeleton's root
_UNSAFE = re.compile(r"[^A-Za-z0-9_]+")


def safe_name(name: str) -> str:
    """'object:mug' -> 'object_mug'; never empty, never starts with a digit."""
    out = _UNSAFE.sub("_", str(name)).strip("_") or "unnamed"
    return f"_{out}" if out[0].isdigit() else out


def clip_name(intent: str, object_name: str, seed: int, sample: int) -> str:
    """The name of one sample's animation (take / action / clip), unique across requests that
    differ in intent, object, seed or sample: 'drink_mug_seed7_s0'."""
    return safe_name(f"{intent}_{object_name}_seed{int(seed)}_s{int(sample)}")
