"""The evaluation metrics (model_export/metrics.py) on arrays with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from model_export import metrics as M


def _motion(rng, n=6, t=15, j=23):
    return np.cumsum(rng.normal(0, 0.01, (n, t, j, 3)), axis=1)


def test_mpjpe_and_ave():
    rng = np.random.default_rng(0)
    gt = _motion(rng)
    assert np.allclose(M.mpjpe(gt, gt), 0) and np.allclose(M.ave(gt, gt), 0)
    shifted = gt + np.array([0.03, 0.0, 0.04])  # 5 cm everywhere
    assert np.allclose(M.mpjpe(shifted, gt), 0.05)
    assert np.allclose(M.ave(shifted, gt), 0)  # a constant offset leaves the variance
    still = np.repeat(gt[:, :1], gt.shape[1], 1)  # no motion at all
    expected = np.linalg.norm(gt.var(axis=1), axis=-1).mean(-1)
    assert np.allclose(M.ave(still, gt), expected) and (expected > 0).all()


def test_fid_matches_the_sqrtm_formula_and_is_zero_on_the_same_set():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(400, 6))
    b = rng.normal(size=(400, 6)) @ rng.normal(size=(6, 6)) * 0.5 + 0.2
    m1, s1 = M.gaussian_stats(a)
    m2, s2 = M.gaussian_stats(b)
    ref = ((m1 - m2) ** 2).sum() + np.trace(s1 + s2 - 2 * linalg.sqrtm(s1 @ s2).real)
    assert M.fid(a, b) == pytest.approx(ref, rel=1e-6)
    assert M.fid(a, a) == pytest.approx(0, abs=1e-8)
    assert M.fid(a, a + 1.0) == pytest.approx(6.0, rel=1e-6)  # ||mean shift||^2
    few = rng.normal(size=(5, 64))  # fewer motions than dimensions: singular, still finite
    assert np.isfinite(M.fid(few, few + 0.1))
    with pytest.raises(ValueError):
        M.fid(a[:1], b)  # a single sample has no covariance


def test_diversity_and_multimodality():
    rng = np.random.default_rng(2)
    centres = np.array([[0.0, 0.0], [10.0, 0.0]])
    labels = np.repeat([0, 1], 50)
    f = centres[labels] + rng.normal(0, 0.1, (100, 2))
    div = M.diversity(f, 500, rng=0)
    mm = M.multimodality(f, labels, 50, rng=0)
    assert 4.0 < div < 6.0  # half the pairs cross the clusters
    assert 0.05 < mm < 0.25  # within a cluster: ~0.1 * sqrt(pi)
    assert M.diversity(f, 500, rng=0) == div  # seeded
    assert np.isnan(M.multimodality(f[:2], np.array([0, 1]), 10))  # no intent with two motions
    assert np.isnan(M.diversity(f[:1]))


def test_accuracy():
    pred, lab = np.array([0, 1, 1, 2]), np.array([0, 1, 2, 2])
    assert M.accuracy(pred, lab) == 0.75
    acc = M.per_class_accuracy(pred, lab, 4)
    assert acc[:3].tolist() == [1.0, 1.0, 0.5] and np.isnan(acc[3])


def _feet(n, fps, speed, height=0.0):
    t = np.arange(n) / fps
    feet = np.zeros((n, 2, 2, 3))
    feet[..., 1] = height
    feet[:, 0, :, 0] = speed * t[:, None]  # the left foot slides along x
    return feet


def test_skating_ratio():
    fps = 30.0
    assert M.skating_ratio(_feet(30, fps, 0.0), fps) == 0.0
    assert M.skating_ratio(_feet(30, fps, 1.0), fps) == pytest.approx(0.5)  # one of two feet slides
    assert M.skating_ratio(_feet(30, fps, 0.4), fps) == 0.0  # slower than 0.5 m/s
    assert M.skating_ratio(_feet(30, fps, 1.0, height=0.2), fps) == 0.0  # a foot in the air may move
    assert M.skating(_feet(30, fps, 1.0), fps) == (29, 58)


def test_jitter():
    fps = 30.0
    t = np.arange(20)[:, None, None] / fps
    steady = np.concatenate([t, 0 * t, 0 * t], -1) * 1.0  # 1 m/s
    assert M.jitter(np.repeat(steady, 3, 1), fps) == pytest.approx(0.0, abs=1e-9)
    falling = np.concatenate([0 * t, -0.5 * 9.81 * t ** 2, 0 * t], -1)
    assert M.jitter(falling, fps) == pytest.approx(9.81, rel=1e-6)


def test_hand_object_drift():
    f = 10
    obj = np.tile(np.eye(4), (f, 1, 1))
    obj[:, 0, 3] = np.linspace(0, 0.5, f)  # the object moves along x ...
    angle = np.linspace(0, 1.0, f)  # ... and turns about y
    obj[:, 0, 0], obj[:, 0, 2], obj[:, 2, 0], obj[:, 2, 2] = np.cos(angle), np.sin(angle), -np.sin(angle), np.cos(angle)
    local = np.array([[0.05, 0.1, 0.0], [-0.05, 0.1, 0.0]])  # each palm's point on the object
    palms = np.einsum("fij,sj->fsi", obj[:, :3, :3], local) + obj[:, None, :3, 3]  # held rigidly
    held = np.zeros((f, 2), bool)
    held[:, 1] = True
    assert M.hand_object_drift(palms, obj, held) == pytest.approx(0.0, abs=1e-12)
    slip = palms.copy()
    slip[5:, 1] += obj[5:, :3, 1] * 0.02  # the right palm slips 2 cm along the object's y
    assert M.hand_object_drift(slip, obj, held) == pytest.approx(0.02)
    slip[:, 0] += 1.0  # the free left hand may go anywhere
    assert M.hand_object_drift(slip, obj, held) == pytest.approx(0.02)
    held[5, 1] = False  # a new hold starts after the slip: no drift within a hold
    assert M.hand_object_drift(slip, obj, held) == pytest.approx(0.0, abs=1e-12)


def test_intervals():
    v = [1.0, 2.0, 3.0, 4.0]
    ci = M.mean_ci(v)
    assert ci["mean"] == 2.5 and ci["n"] == 4
    assert ci["ci95"] == pytest.approx(3.182446 * np.std(v, ddof=1) / 2, rel=1e-5)
    assert M.mean_ci([5.0])["ci95"] == 0.0
    assert M.mean_ci([float("nan"), 1.0, 1.0]) == {"mean": 1.0, "ci95": 0.0, "n": 2}
    assert np.isnan(M.mean_ci([])["mean"])
    idx = M.bootstrap_indices(7, 5, seed=3)
    assert idx.shape == (5, 7) and (idx >= 0).all() and (idx < 7).all()
    assert (M.bootstrap_indices(7, 5, seed=3) == idx).all()
    b = M.bootstrap_ci(np.arange(100.0), repeats=200)
    assert b["mean"] == 49.5 and 3 < b["ci95"] < 8  # ~1.96 * 29 / 10
