"""Regenerate `service/objects/meshes.npz` from the recipes: `python -m service.objects.build_assets`.

Run it after changing a builder or a recipe; `tests/test_objects.py` checks that the committed
file equals a fresh build.
"""

from __future__ import annotations

import sys
import time

from service.objects.library import ASSET, build_meshes, save_meshes


def main() -> int:
    start = time.perf_counter()
    meshes = build_meshes()
    save_meshes(meshes)
    counts = [len(mesh.vertices) for mesh, _ in meshes.values()]
    print(f"wrote {ASSET} ({len(meshes)} objects, {min(counts)}-{max(counts)} vertices, "
          f"{time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
