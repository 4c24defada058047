"""The benchmarks run on the bundled model (benchmarks/): a short run of each part that needs no
server, so that a change of the runtime's interfaces cannot leave `imos bench` broken unnoticed."""

from __future__ import annotations

import math

import pytest

from service.config import get_settings


@pytest.fixture(scope="module")
def bundle():
    folder = get_settings().model_dir
    if not (folder / "manifest.json").is_file():
        pytest.xfail(f"no model bundle at {folder}")
    return folder


def test_the_networks_benchmark_times_onnx_and_torch_and_checks_their_parity(bundle):
    from benchmarks.runtime import TARGETS, bench_networks

    out = bench_networks(bundle, repeats=1)
    for key in ("step_ms_p50", "rollout_ms_p50", "rollout8_ms_p50", "torch_rollout_ms_p50", "rollout_cpu_ms_p50"):
        assert math.isfinite(out[key]) and out[key] > 0, key
    # the same inputs through torch eager and the exported graphs agree as the export promised
    assert out["parity_max_abs"] <= TARGETS["parity_max_abs"]
    assert out["keyframes"] == 15 and out["repeats"] == 1
