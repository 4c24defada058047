"""The Anny backend (PyPI `anny`, Apache-2.0 code, CC0 MakeHuman data): rig `game_engine`.

The first build of the rig takes one to two minutes and writes a cache; the build's large
intermediate files (several hundred MB) are removed afterwards, keeping only the compact model
data (~50 MB) that later starts load in well under a second.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import sys
import threading
import time
from pathlib import Path

import torch

from service.body.frame import anny_points_to_public, anny_to_public
from service.body.model import BodyModel
from service.body.shape import PHENOTYPES, shape_params_info
from service.body.skeleton import JOINT_NAMES, PARENTS

log = logging.getLogger(__name__)
RIG = "game_engine"
_KEEP_PREFIX = "build_compact_model_data_"


def is_cache_built(cache_dir: Path) -> bool:
    return any(cache_dir.glob(f"v*/{_KEEP_PREFIX}*.safetensors"))


def build_anny(cache_dir: Path, progress: bool = True, rig: str = RIG):
    """The anny.Anny module for `rig` (game_engine; mixamo for service/body/mixamo.py), building
    the cache on first use (each rig has its own compact file)."""
    import anny
    import anny.paths

    cache_dir.mkdir(parents=True, exist_ok=True)
    anny.paths.set_anny_cache_path(cache_dir)
    with build_lock(cache_dir):  # one builder per cache: the others wait, then load what it wrote
        first = not is_cache_built(cache_dir)  # only the first build shows progress
        stop = threading.Event()
        if first and progress:
            threading.Thread(target=_show_progress, args=(stop,), daemon=True).start()
        try:
            # Dense pure-torch skinning: no warp kernels needed at run time.
            model = anny.Anny(rig=rig, skinning_method="lbs")
        finally:
            stop.set()
        _remove_intermediates(cache_dir)  # a later rig's build leaves them too
    if rig == RIG and (tuple(model.bone_labels) != JOINT_NAMES or tuple(model.bone_parents) != PARENTS):
        raise RuntimeError("anny's game_engine rig differs from service.body.skeleton")
    if tuple(model.phenotype_labels) != PHENOTYPES:
        raise RuntimeError(f"anny's phenotypes {model.phenotype_labels} differ from {PHENOTYPES}")
    return model


@contextlib.contextmanager
def build_lock(cache_dir: Path):
    """An exclusive flock on the cache folder, held while anny builds or reads it. Two generation
    workers starting on a cold cache both built it, and one removed the build's intermediates
    while the other still read them (FileNotFoundError: no model loaded, found by a fresh CI run)."""
    with open(cache_dir / ".build.lock", "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _show_progress(stop: threading.Event) -> None:
    from tqdm import tqdm

    with tqdm(
        total=None, desc="Building the Anny body cache (first start only, ~1-2 min)",
        bar_format="{desc}: {elapsed}", file=sys.stderr,
    ) as bar:
        while not stop.wait(1.0):
            bar.update(1)


def _remove_intermediates(cache_dir: Path) -> None:
    for f in cache_dir.glob("v*/*.safetensors"):
        if not f.name.startswith(_KEEP_PREFIX):
            log.info("removing Anny build intermediate %s (%.0f MB)", f, f.stat().st_size / 1e6)
            f.unlink()


def load_anny_body(cache_dir: Path, progress: bool = True, rig: str = RIG) -> BodyModel:
    t0 = time.perf_counter()
    anny_model = build_anny(cache_dir, progress=progress, rig=rig)

    def rest_fn(shape: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        coeffs = anny_model._get_phenotype_blendshape_coefficients(
            shape.to(anny_model.dtype),
            torch.zeros(shape.shape[0], len(anny_model.local_change_labels), dtype=anny_model.dtype),
            torch.zeros(shape.shape[0], len(anny_model.facial_action_labels), dtype=anny_model.dtype),
        )
        rest = anny_model.get_rest_model(coeffs)
        poses, verts = rest["rest_bone_poses"], rest["rest_vertices"]
        # Re-root: the Root joint (between the feet, on the floor) at the origin, as Anny poses it.
        root = poses[:, :1, :3, 3].clone()
        poses = poses.clone()
        poses[..., :3, 3] -= root
        verts = verts - root
        return anny_to_public(poses), anny_points_to_public(verts)

    weights = anny_model.dense_vertex_bone_weights.float()
    body = BodyModel(
        name="anny",
        rig=rig,
        joint_names=tuple(anny_model.bone_labels),
        parents=tuple(anny_model.bone_parents),
        faces=anny_model.faces.numpy().astype("int64"),
        skin_weights=weights,
        rest_fn=rest_fn,
        shape_params=shape_params_info(),
    )
    body.backend_module = anny_model
    log.info("Anny body (%s rig) ready in %.2f s", rig, time.perf_counter() - t0)
    return body
