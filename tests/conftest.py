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
