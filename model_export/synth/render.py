"""Contact sheets: a few frames of a motion, body and object, front and side views (PNG).

A small orthographic painter's-algorithm renderer on matplotlib (flat shading, no OpenGL),
enough to see whether a motion looks like a person drinking from a mug.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

LIGHT = np.array([0.3, 0.6, 0.75])
LIGHT = LIGHT / np.linalg.norm(LIGHT)
VIEWS = {"front": (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0])),
         "side": (np.array([0, 0, 1.0]), np.array([0, 1.0, 0]), np.array([-1.0, 0, 0]))}


def contact_sheet(frames: list[dict], title: str, out: Path, columns_label: list[str] | None = None) -> Path:
    """frames: dicts with body_verts (V,3), body_faces, obj_verts, obj_faces -> one PNG."""
    n = len(frames)
    fig, axes = plt.subplots(2, n, figsize=(2.2 * n, 5.2), squeeze=False)
    lo = np.min([f["body_verts"].min(0) for f in frames], 0) - 0.05
    hi = np.max([f["body_verts"].max(0) for f in frames], 0) + 0.05
    for c, fr in enumerate(frames):
        for r, view in enumerate(("front", "side")):
            ax = axes[r, c]
            right, up, _ = VIEWS[view]
            # Draw body and object together, sorted as one list, so the object can be in front.
            verts = np.concatenate([fr["body_verts"], fr["obj_verts"]])
            faces = np.concatenate([fr["body_faces"], fr["obj_faces"] + len(fr["body_verts"])])
            colour_body, colour_obj = np.array([0.75, 0.72, 0.68]), np.array([0.85, 0.35, 0.2])
            _draw_two(ax, verts, faces, len(fr["body_faces"]), colour_body, colour_obj, view)
            xs, ys = [lo @ right, hi @ right], [lo @ up, hi @ up]
            ax.set_xlim(min(xs), max(xs))
            ax.set_ylim(min(ys), max(ys))
            ax.set_aspect("equal")
            ax.axis("off")
            if r == 0 and columns_label:
                ax.set_title(columns_label[c], fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def _draw_two(ax, verts, faces, n_body, colour_body, colour_obj, view):
    right, up, toward = VIEWS[view]
    tri = verts[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    colour = np.where((np.arange(len(faces)) < n_body)[:, None], colour_body, colour_obj)
    facing = n @ toward > 0
    tri, n, colour = tri[facing], n[facing], colour[facing]
    order = np.argsort(tri.mean(1) @ toward)
    shade = 0.35 + 0.65 * np.clip(n[order] @ (0.5 * LIGHT + 0.5 * toward), 0, 1)
    xy = np.stack([tri[order] @ right, tri[order] @ up], -1)
    ax.add_collection(PolyCollection(xy, facecolors=np.clip(colour[order] * shade[:, None], 0, 1),
                                     edgecolors="none", antialiased=False))
