"""Shared fixtures. The Anny cache is built once per machine (IMOS_CACHE_DIR, ~1-2 min first time)."""

from __future__ import annotations

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def body():
    from service.body import load_body_model

    return load_body_model("anny", progress=False)


@pytest.fixture(scope="session")
def landmarks(body):
    from service.body.landmarks import compute_landmarks

    return compute_landmarks(body)


# ---- the exporters' tests (glTF, FBX, BVH, Mixamo): one body shape and two synthetic motions ------


@pytest.fixture(scope="module")
def shape():
    return torch.tensor([0.3, 0.5, 0.6, 0.4, 0.7, 0.5])


@pytest.fixture(scope="module")
def rest(body, shape):
    return body.rest(shape)


@pytest.fixture(scope="module")
def motions(shape):
    from test_export_gltf import make_motion

    return [make_motion(0, shape), make_motion(1, shape)]
