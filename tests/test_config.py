"""service.config.Settings: the IMOS_* environment read once (pydantic-settings), keyword arguments
over it, validated copies, and the bounds refused with the variable named."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from service.config import Settings

ENV_NAMES = {name: f"IMOS_{name.upper()}" for name in Settings.model_fields} | {"smplx_model_path": "IMOS_SMPLX_MODEL"}


@pytest.fixture
def clean_env(monkeypatch):
    for var in ENV_NAMES.values():
        monkeypatch.delenv(var, raising=False)
    return monkeypatch


def test_every_setting_is_read_from_its_variable(clean_env, tmp_path):
    values = {"cache_dir": tmp_path / "c", "model_dir": tmp_path / "m", "torch_threads": 3, "ort_threads": 2,
              "smplx_model_path": tmp_path / "s.npz", "body_backend": "smplx", "store_dir": tmp_path / "st",
              "store_max_items": 7, "store_max_age_s": 1.5, "store_max_bytes": 123, "store_backend": "memory",
              "object_dir": tmp_path / "o", "object_max_items": 9, "object_max_bytes": 99,
              "object_max_upload_bytes": 5, "max_body_bytes": 100, "cache_max_age_s": 60, "cors_origins": "https://a",
              "warmup": False, "workers": 5, "worker_mode": "thread", "queue_size": 0, "deadline_s": 2.5,
              "max_output_frames": 10, "header_timeout_s": 1.5, "body_timeout_s": 2.5, "keep_alive_s": 3.5,
              "max_connections": 8, "text_encoder_dir": tmp_path / "t", "intent_min_similarity": 0.5}
    assert set(values) == set(Settings.model_fields)  # a new setting needs its line here
    default = Settings()
    assert all(getattr(default, k) != v for k, v in values.items())  # so each value below is read, not defaulted
    for name, value in values.items():
        clean_env.setenv(ENV_NAMES[name], "0" if value is False else str(value))
    s = Settings()
    assert {k: getattr(s, k) for k in values} == values
    assert s.anny_cache_dir == tmp_path / "c" / "anny"


def test_keyword_arguments_win_over_the_environment(clean_env, tmp_path):
    clean_env.setenv("IMOS_BODY_BACKEND", "smplx")
    clean_env.setenv("IMOS_SMPLX_MODEL", str(tmp_path / "env.npz"))
    clean_env.setenv("IMOS_WORKERS", "3")
    s = Settings(body_backend="anny", smplx_model_path=None)
    assert (s.body_backend, s.smplx_model_path, s.workers) == ("anny", None, 3)


def test_an_empty_variable_is_unset(clean_env):
    clean_env.setenv("IMOS_SMPLX_MODEL", "")
    clean_env.setenv("IMOS_QUEUE_SIZE", "")
    s = Settings()
    assert s.smplx_model_path is None and s.queue_size == Settings.model_fields["queue_size"].default


@pytest.mark.parametrize("text, on", [("0", False), ("false", False), ("No", False), ("1", True), ("yes", True),
                                      ("off", True)])  # off only for 0, false, no (README)
def test_warmup_variable(clean_env, text, on):
    clean_env.setenv("IMOS_WARMUP", text)
    assert Settings().warmup is on


@pytest.mark.parametrize("var, value, message", [
    ("IMOS_WORKERS", "0", "IMOS_WORKERS = 0 must be >= 1"), ("IMOS_QUEUE_SIZE", "-1", "IMOS_QUEUE_SIZE = -1 must be >= 0"),
    ("IMOS_DEADLINE_S", "0", "IMOS_DEADLINE_S = 0.0 must be > 0"),
    ("IMOS_WORKER_MODE", "fork", "IMOS_WORKER_MODE = 'fork' must be process or thread"),
    ("IMOS_WORKERS", "two", "workers"),
])
def test_bad_values_are_refused_with_the_setting_named(clean_env, var, value, message):
    clean_env.setenv(var, value)
    with pytest.raises(ValueError, match=message):
        Settings()


def test_replace_is_validated_and_does_not_read_the_environment_again(clean_env, tmp_path):
    s = Settings(store_dir=tmp_path)
    clean_env.setenv("IMOS_QUEUE_SIZE", "5")  # set after s was made: not s's
    t = s.replace(store_backend="memory", workers=2)
    assert (t.store_backend, t.workers, t.store_dir, t.queue_size) == ("memory", 2, tmp_path, s.queue_size)
    assert s.store_backend != "memory"  # the original is unchanged (frozen)
    with pytest.raises(ValueError, match="IMOS_WORKERS"):
        s.replace(workers=0)
    with pytest.raises(ValueError):
        s.replace(no_such_setting=1)
    with pytest.raises(ValueError):
        s.workers = 4


def test_settings_travel_to_worker_processes_unchanged(clean_env, tmp_path):
    """Process workers and Ray replicas get the Settings pickled; unpickling reads no environment."""
    s = Settings(store_dir=tmp_path, smplx_model_path=Path("/x.npz"), workers=2)
    clean_env.setenv("IMOS_WORKERS", "4")
    t = pickle.loads(pickle.dumps(s))
    assert t == s and t.workers == 2 and hash(t) == hash(s)
