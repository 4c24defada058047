"""Evaluation metrics (docs/ARCHITECTURE.md, "Evaluation"): the paper's Table 2 and the physical measures of later
HOI work. Pure numpy on arrays; the body model, the classifier and the dataset checks are the
caller's (model_export/evaluate.py).

Shapes: joint positions `(N, T, J, 3)` in metres; classifier features `(N, D)`; per-frame points
`(F, ..., 3)` at `fps` frames per second. Definitions:

- MPJPE: mean over sequences, frames and joints of the Euclidean joint-position error (m).
- AVE (average variance error, Ghosh et al. 2021): per sequence, the variance over time of each
  joint coordinate, sigma2 (J, 3); AVE = mean over joints of ||sigma2_gt - sigma2_pred||_2 (m^2).
- FID: Frechet distance between Gaussians fitted to two *sets* of features (never per sequence:
  one sample has no covariance).
- Diversity: the mean feature distance over `pairs` random pairs of distinct motions of the set.
- Multimodality: per intent with at least two motions, the mean feature distance over `pairs`
  random pairs of distinct motions of that intent; averaged over intents.
- Accuracy: the fraction of motions the recognition classifier labels with their intent.
- Skating ratio: a foot (its lowest sole point) below `height` m whose horizontal speed exceeds
  `speed` m/s skates; ratio = skating foot-frames / foot-frames below `height`.
- Jitter: mean joint acceleration magnitude ||second difference|| * fps^2 (m/s^2).
- Object-hand drift: while a hand holds the object, how far the hand (its palm centre) moves in
  the object's frame from where it was when the hold began (m): slip; per sequence the largest.
- Confidence intervals: over R repeats, mean +- t_{0.975, R-1} * s / sqrt(R) (s: sample standard
  deviation); for numbers without repeats, a percentile bootstrap over sequences.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


# ---- the paper's metrics -------------------------------------------------------------------------


def mpjpe(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per-sequence MPJPE (m): pred, gt (N, T, J, 3) -> (N,)."""
    pred, gt = np.asarray(pred, np.float64), np.asarray(gt, np.float64)
    return np.linalg.norm(pred - gt, axis=-1).mean(axis=(-1, -2))


def ave(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per-sequence average variance error (m^2): pred, gt (N, T, J, 3) -> (N,)."""
    pred, gt = np.asarray(pred, np.float64), np.asarray(gt, np.float64)
    var_p, var_g = pred.var(axis=-3), gt.var(axis=-3)  # (N, J, 3), population variance over time
    return np.linalg.norm(var_g - var_p, axis=-1).mean(-1)


def gaussian_stats(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(features, np.float64)
    if f.ndim != 2 or len(f) < 2:
        raise ValueError(f"FID needs a set of at least 2 feature vectors (N, D); got shape {f.shape}")
    return f.mean(0), np.cov(f, rowvar=False)


def _psd_sqrt(a: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh((a + a.T) / 2)
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def frechet_distance(mu1, sigma1, mu2, sigma2) -> float:
    """||mu1 - mu2||^2 + tr(S1 + S2 - 2 sqrt(S1 S2)). The trace of sqrt(S1 S2) is taken as that of
    sqrt(S1^1/2 S2 S1^1/2) (the same eigenvalues, symmetric positive semi-definite): stable when the
    covariances are singular (fewer motions than feature dimensions)."""
    mu1, mu2 = np.atleast_1d(mu1).astype(np.float64), np.atleast_1d(mu2).astype(np.float64)
    sigma1, sigma2 = np.atleast_2d(sigma1).astype(np.float64), np.atleast_2d(sigma2).astype(np.float64)
    diff = mu1 - mu2
    root1 = _psd_sqrt(sigma1)
    inner = root1 @ sigma2 @ root1
    tr_covmean = float(np.sqrt(np.clip(np.linalg.eigvalsh((inner + inner.T) / 2), 0.0, None)).sum())
    value = float(diff @ diff + np.trace(sigma1) + np.trace(sigma2) - 2 * tr_covmean)
    return max(value, 0.0)


def fid(features_a: np.ndarray, features_b: np.ndarray) -> float:
    """FID between two sets of features (N_a, D), (N_b, D)."""
    return frechet_distance(*gaussian_stats(features_a), *gaussian_stats(features_b))


def _distinct_pairs(n: int, pairs: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    i = rng.integers(0, n, pairs)
    j = (i + rng.integers(1, n, pairs)) % n  # uniform over the n - 1 others
    return i, j


def diversity(features: np.ndarray, pairs: int = 200, rng: np.random.Generator | int | None = 0) -> float:
    """Mean distance between `pairs` random pairs of distinct motions (features (N, D))."""
    f = np.asarray(features, np.float64)
    if len(f) < 2:
        return float("nan")
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    i, j = _distinct_pairs(len(f), pairs, rng)
    return float(np.linalg.norm(f[i] - f[j], axis=-1).mean())


def multimodality(features: np.ndarray, labels: np.ndarray, pairs: int = 20,
                  rng: np.random.Generator | int | None = 0) -> float:
    """Mean within-intent distance of `pairs` random pairs per intent, averaged over the intents
    that have at least two motions (nan if none has)."""
    f, labels = np.asarray(features, np.float64), np.asarray(labels)
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    per = []
    for c in np.unique(labels):
        idx = np.nonzero(labels == c)[0]
        if len(idx) < 2:
            continue
        i, j = _distinct_pairs(len(idx), pairs, rng)
        per.append(np.linalg.norm(f[idx[i]] - f[idx[j]], axis=-1).mean())
    return float(np.mean(per)) if per else float("nan")


def accuracy(predicted: np.ndarray, labels: np.ndarray) -> float:
    predicted, labels = np.asarray(predicted), np.asarray(labels)
    return float((predicted == labels).mean()) if len(labels) else float("nan")


def per_class_accuracy(predicted: np.ndarray, labels: np.ndarray, classes: int) -> np.ndarray:
    """(classes,) accuracy per label, nan where a label has no motion."""
    out = np.full(classes, np.nan)
    for c in range(classes):
        m = labels == c
        if m.any():
            out[c] = float((predicted[m] == c).mean())
    return out


# ---- physical measures ---------------------------------------------------------------------------


def skating(feet: np.ndarray, fps: float, height: float = 0.05, speed: float = 0.5) -> tuple[int, int]:
    """Foot skating counts: feet (F, 2, P, 3), the P sole points of the left and right foot per frame
    (+Y up). A foot's height is its lowest point's; its speed the horizontal speed of that point
    (central over each frame step). Returns (skating foot-frames, foot-frames below `height`)."""
    feet = np.asarray(feet, np.float64)
    if feet.shape[0] < 2:
        return 0, 0
    vel = np.diff(feet[..., [0, 2]], axis=0) * fps  # (F-1, 2, P, 2)
    speed_pt = np.linalg.norm(vel, axis=-1)  # (F-1, 2, P)
    h = np.maximum(feet[1:, ..., 1], feet[:-1, ..., 1])  # a point is low over a step if low at both ends
    low_pt = h < height
    lowest = np.argmin(h, axis=-1)  # (F-1, 2)
    take = lambda a: np.take_along_axis(a, lowest[..., None], -1)[..., 0]  # noqa: E731
    low, fast = take(low_pt), take(speed_pt) > speed
    return int((low & fast).sum()), int(low.sum())


def skating_ratio(feet: np.ndarray, fps: float, height: float = 0.05, speed: float = 0.5) -> float:
    s, n = skating(feet, fps, height, speed)
    return s / n if n else 0.0


def jitter(joints: np.ndarray, fps: float) -> float:
    """Mean joint acceleration (m/s^2): joints (F, J, 3)."""
    j = np.asarray(joints, np.float64)
    if j.shape[0] < 3:
        return 0.0
    acc = (j[2:] - 2 * j[1:-1] + j[:-2]) * fps * fps
    return float(np.linalg.norm(acc, axis=-1).mean())


def hand_object_drift(hand_points: np.ndarray, object_pose: np.ndarray, held: np.ndarray) -> float:
    """Largest slip (m) of a holding hand over the object: the hand's point (the palm centre) in
    the object's frame, from where it was when that hold began. hand_points (F, 2, 3) world
    positions for the left and right hand; object_pose (F, 4, 4); held (F, 2) bool."""
    pts, obj, held = np.asarray(hand_points, np.float64), np.asarray(object_pose, np.float64), np.asarray(held, bool)
    rel = np.einsum("fji,fsj->fsi", obj[:, :3, :3], pts - obj[:, None, :3, 3])  # R^T (p - t): (F, 2, 3)
    worst = 0.0
    for s in range(2):
        start = None
        for t in range(len(held)):
            if held[t, s]:
                if start is None:
                    start = rel[t, s]
                worst = max(worst, float(np.linalg.norm(rel[t, s] - start)))
            else:
                start = None
    return worst


# ---- intervals -----------------------------------------------------------------------------------


def mean_ci(values: Sequence[float], level: float = 0.95) -> dict[str, float]:
    """{"mean", "ci95"} over repeats: the half-width t_{(1+level)/2, R-1} * s / sqrt(R) (0 for one
    repeat, or when every repeat gives the same number). nan values are dropped."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], np.float64)
    if len(v) == 0:
        return {"mean": float("nan"), "ci95": float("nan"), "n": 0}
    if len(v) < 2:
        return {"mean": float(v.mean()), "ci95": 0.0, "n": 1}
    from scipy import stats  # imported here: scipy.stats takes seconds to import

    half = float(stats.t.ppf(0.5 + level / 2, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v)))
    return {"mean": float(v.mean()), "ci95": half, "n": int(len(v))}


def bootstrap_indices(n: int, repeats: int, seed: int = 0) -> np.ndarray:
    """(repeats, n) resampling of n sequences with replacement; repeat r from seed (seed, r)."""
    return np.stack([np.random.default_rng([seed, r]).integers(0, n, n) for r in range(repeats)])


def bootstrap_ci(values: np.ndarray, statistic=np.mean, repeats: int = 1000, seed: int = 0,
                 level: float = 0.95) -> dict[str, float]:
    """{"mean", "ci95"}: the statistic and half the width of its percentile bootstrap interval."""
    v = np.asarray(values, np.float64)
    if len(v) == 0:
        return {"mean": float("nan"), "ci95": float("nan"), "n": 0}
    rng = np.random.default_rng(seed)
    boots = np.array([statistic(v[rng.integers(0, len(v), len(v))]) for _ in range(repeats)])
    lo, hi = np.percentile(boots, [50 * (1 - level), 50 * (1 + level)])
    return {"mean": float(statistic(v)), "ci95": float((hi - lo) / 2), "n": int(len(v))}
