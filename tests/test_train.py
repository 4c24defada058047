"""Training: the run's files and records, resume to the same result, determinism, the CLI hooks."""

from __future__ import annotations

import argparse
import csv
import json

import pytest
import torch

from model_export.train import TrainConfig, add_train_arguments, load_trained, own_fraction, run_train, train
from service.vocabulary import INTENTS
try:  # tests/ as a package or as a plain folder on sys.path
    from tests.helpers_dataset import write_random_dataset
except ImportError:  # pragma: no cover
    from helpers_dataset import write_random_dataset

T = 8  # shorter sequences than the real T = 15 keep these tests fast; nothing depends on T


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return write_random_dataset(tmp_path_factory.mktemp("data"), n=40, seed=0, n_frames=T)


def tiny_cfg(**kw) -> TrainConfig:
    return TrainConfig(**{"epochs": 4, "size": "tiny", "text_encoder": "random", "batch_size": 16, "val_every": 0, **kw})


def _untimed(log: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if "seconds" not in k} for row in log]


def test_a_run_writes_log_checkpoints_and_measurements(dataset, tmp_path, body):
    run = train(dataset, tmp_path / "run", tiny_cfg(epochs=3), progress=False, body=body)
    out = tmp_path / "run"
    assert {p.name for p in out.iterdir()} >= {"log.csv", "run.json", "last.pt", "best.pt"}
    rows = list(csv.DictReader(open(out / "log.csv")))
    assert len(rows) == 3 and {"train_loss", "val_loss", "val_mpjpe", "p_own"} <= set(rows[0])
    recorded = json.loads((out / "run.json").read_text())
    assert recorded["parameters"]["total"] == run["parameters"]["total"] > 0
    assert recorded["flops_per_frame"]["per_frame"] > 0 and recorded["train_seconds"] > 0
    assert 0 <= recorded["best_epoch"] < 3
    model, meta = load_trained(out / "best.pt")
    assert not model.training and meta["train_seconds"] == recorded["train_seconds"]
    assert len(meta["intent_embeddings"]) == len(INTENTS) and meta["text_encoder"].startswith("random:")
    assert meta["parameters"] == model.parameter_counts() and meta["k"] == 4 and meta["T"] == T
    best_val = min(float(r["val_loss"]) for r in rows)
    assert meta["metrics"]["val"]["loss"] == pytest.approx(best_val)


def test_resume_reaches_the_same_result(dataset, tmp_path, body):
    straight = train(dataset, tmp_path / "a", tiny_cfg(epochs=3), progress=False, body=body)
    train(dataset, tmp_path / "b", tiny_cfg(epochs=3), progress=False, body=body, stop_after=1)
    assert len(list(csv.DictReader(open(tmp_path / "b" / "log.csv")))) == 1
    resumed = train(dataset, tmp_path / "b", tiny_cfg(epochs=3), progress=False, body=body)
    a = torch.load(tmp_path / "a" / "last.pt", weights_only=False)
    b = torch.load(tmp_path / "b" / "last.pt", weights_only=False)
    for name, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][name]), name
    assert _untimed(a["state"]["log"]) == _untimed(b["state"]["log"])
    assert straight["best_val"] == resumed["best_val"]
    with pytest.raises(ValueError, match="another configuration"):
        train(dataset, tmp_path / "b", tiny_cfg(epochs=3, lr=1e-2), progress=False, body=body)
    other = write_random_dataset(tmp_path / "other", n=40, seed=1, n_frames=T)
    with pytest.raises(ValueError, match="trained on data"):
        train(other, tmp_path / "b", tiny_cfg(epochs=3), progress=False, body=body)


def test_the_seed_decides_the_run(dataset, tmp_path, body):
    runs = [train(dataset, tmp_path / name, tiny_cfg(epochs=1, seed=seed), progress=False, body=body)
            for name, seed in (("s0", 0), ("s0again", 0), ("s1", 1))]
    assert runs[0]["best_val"] == runs[1]["best_val"] != runs[2]["best_val"]


def test_ablations_train(dataset, tmp_path, body):
    for ablation in ("no-attention", "no-decoupling", "random-text"):
        run = train(dataset, tmp_path / ablation, tiny_cfg(epochs=1, ablation=ablation, text_encoder="minilm"
                                                          if ablation == "random-text" else "random"),
                    progress=False, body=body)
        assert run["config"]["ablation"] == ablation
    assert run["text_encoder"].startswith("random:")  # random-text never loads the text model


def test_scheduled_sampling_goes_from_teacher_forcing_to_own_predictions():
    cfg = TrainConfig(epochs=100, ss_start=0.2, ss_end=0.6)
    p = [own_fraction(e, cfg) for e in range(100)]
    assert p[0] == p[19] == 0.0 and p[-1] == 1.0 and p[60] == 1.0
    assert all(a <= b for a, b in zip(p, p[1:])) and 0 < p[40] < 1


def test_cli_hooks(dataset, tmp_path, capsys):
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    args = parser.parse_args(["--data", str(dataset), "--out", str(tmp_path / "cli"), "--epochs", "1",
                              "--size", "tiny", "--text-encoder", "random", "--batch-size", "16", "--no-progress"])
    assert args.ablation == "none" and args.seed == 0 and args.threads == 1
    assert run_train(args) == 0
    assert "best_val" in json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_text_dropout_trains_those_takes_without_their_intent():
    """The dropped takes' condition is the zero intent embedding (the guidance's "no intent")."""
    from model_export.model import build_model
    from model_export.train import condition

    model = build_model("tiny", text_dim=12).eval()
    g = torch.Generator().manual_seed(0)
    batch = {"object": torch.tensor([1, 2, 3]), "intent": torch.tensor([0, 1, 2]), "shape": torch.rand(3, 6, generator=g),
             "contact": torch.ones(3, 2, 2)}
    table = torch.randn(len(INTENTS), 12, generator=g)
    drop = torch.tensor([True, False, True])
    got = condition(model, batch, table, drop)
    none, full = condition(model, batch, table * 0), condition(model, batch, table)
    assert torch.allclose(got, torch.stack([none[0], full[1], none[2]]))
    assert not torch.allclose(none, full)
    assert TrainConfig().text_dropout == 0.0  # off unless asked (--text-dropout)


def test_set_overrides_take_each_field_type():
    from model_export.train import parse_overrides

    assert parse_overrides(["attention_out=tokens", "residual_body=false", "body_hidden=128"]) == {
        "attention_out": "tokens", "residual_body": False, "body_hidden": 128}
    with pytest.raises(SystemExit, match="whole number"):
        parse_overrides(["body_hidden=big"])
    with pytest.raises(SystemExit, match="unknown model option"):
        parse_overrides(["text_dim=5"])
