"""Which library objects a new object resembles, and the condition blended from them.

The networks saw GRAB's 51 objects as one-hots. A new object is given a blend of the one-hots of
the library objects nearest to it by a shape descriptor of its object-frame mesh (so the frame's
conventions, handle +X and the rest, count):

- size: the log of the three extents (a mug and a teapot differ here);
- shape: a basis point set (Prokudin et al., ICCV 2019): the distance from BPS_GRID^3 fixed points
  in a cube around the object, scaled to its largest side, to the nearest of its surface samples,
  over the largest side (so shape alone, scale-free).

distance = SIZE_WEIGHT * ||d log extents|| / sqrt(3) + ||d bps|| / sqrt(BPS_GRID^3).

The blend for an intent takes the BLEND_K nearest library objects that the intent was seen with
(`service.vocabulary.PAIRS`; every object for the basic intents), weighted by
softmax(-distance / TEMPERATURE). The mapping is returned with the upload and in GET /v1/objects/{id}.
"""

from __future__ import annotations

import functools

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from service.vocabulary import OBJECTS, PAIRS

BPS_GRID = 5  # 125 basis points
SAMPLES = 2000
SIZE_WEIGHT = 1.0
BLEND_K = 3
TEMPERATURE = 0.05


def _basis() -> np.ndarray:
    g = np.linspace(-0.5, 0.5, BPS_GRID)
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def descriptor(mesh: trimesh.Trimesh) -> np.ndarray:
    """(3 + BPS_GRID^3,) log extents, then the basis point distances over the largest side."""
    pts, _ = trimesh.sample.sample_surface(mesh, SAMPLES, seed=0)
    pts = np.concatenate([np.asarray(mesh.vertices), pts])
    lo, hi = pts.min(0), pts.max(0)
    size = float((hi - lo).max())
    centred = (pts - (lo + hi) / 2) / size
    dist, _ = cKDTree(centred).query(_basis())
    return np.concatenate([np.log(np.maximum(hi - lo, 1e-4)), dist])


def distance(a: np.ndarray, b: np.ndarray) -> float:
    size = np.linalg.norm(a[:3] - b[:3]) / np.sqrt(3)
    shape = np.linalg.norm(a[3:] - b[3:]) / np.sqrt(len(a) - 3)
    return float(SIZE_WEIGHT * size + shape)


@functools.cache
def library_descriptors() -> dict[str, np.ndarray]:
    from service.objects import get_object

    return {name: descriptor(get_object(name).mesh) for name in OBJECTS}


def library_distances(mesh: trimesh.Trimesh) -> dict[str, float]:
    """Descriptor distance from the mesh to every library object, in vocabulary order."""
    d = descriptor(mesh)
    return {name: round(distance(d, ref), 6) for name, ref in library_descriptors().items()}


def intent_objects(intent: str) -> tuple[str, ...]:
    """The library objects the intent was seen with in the data."""
    return tuple(o for o in OBJECTS if (intent, o) in PAIRS)


def blend(distances: dict[str, float], intent: str | None = None, k: int = BLEND_K) -> list[tuple[str, float]]:
    """[(library object, weight)] of the k nearest objects (those seen with `intent` when any is),
    weights softmax(-distance / TEMPERATURE), summing to 1."""
    pool = [o for o in (intent_objects(intent) if intent else ()) if o in distances] or list(distances)
    near = sorted(pool, key=lambda o: (distances[o], o))[:k]
    d = np.array([distances[o] for o in near])
    w = np.exp(-(d - d.min()) / TEMPERATURE)
    w /= w.sum()
    return [(o, round(float(x), 4)) for o, x in zip(near, w)]


def onehot(distances: dict[str, float], intent: str, objects: tuple[str, ...]) -> np.ndarray:
    """The blended condition over the model's `objects` (51,), float32."""
    out = np.zeros(len(objects), np.float32)
    for name, weight in blend({o: d for o, d in distances.items() if o in objects}, intent):
        out[objects.index(name)] += weight
    return out / out.sum()


def mapping(distances: dict[str, float], intents: tuple[str, ...], nearest: int = 5) -> dict:
    """What the response records: the nearest library objects and the blend for each intent."""
    order = sorted(distances, key=lambda o: (distances[o], o))[:nearest]
    return {"descriptor": f"log extents + basis point set ({BPS_GRID ** 3} points)",
            "nearest": [{"object": o, "distance": distances[o]} for o in order],
            "by_intent": {i: [{"object": o, "weight": w} for o, w in blend(distances, i)] for i in intents}}
