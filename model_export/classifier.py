"""The recognition classifier of the evaluation, as in the paper (after Guo et al. 2020): a GRU on
joint positions that names a motion's intent; its penultimate features give FID, diversity and
multimodality.

`imos train-classifier --data DIR --out PATH [--epochs E] [--seed S]` trains it on the dataset's
train split (the val split picks the best epoch; the test subject is never seen) and writes one
file: the weights, the input normalisation, the intent list and the data id.

Input: the keyframes' positions of the 23 non-finger joints (Root, arms, trunk, head, legs) in the
character frame with the grasp frame's root moved to the horizontal origin, flattened per frame,
standardised with the train split's mean and deviation: (N, T, 69).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from service.body.skeleton import FINGER_IDX, NUM_JOINTS

BODY_JOINTS = [j for j in range(NUM_JOINTS) if j not in set(FINGER_IDX)]  # 23: Root, arms, trunk, legs
FEATURE_DIM = 64


# ---- joint positions -----------------------------------------------------------------------------


def joint_positions(body, rot6d, root, shape, joints: list[int] | None = BODY_JOINTS, chunk: int = 64) -> np.ndarray:
    """Forward kinematics: rot6d (N, T, J, 6) or matrices (N, T, J, 3, 3), root (N, T, 3), shape (N, S)
    -> world joint positions (N, T, J', 3) float32 (J' = len(joints), all 53 when None)."""
    rot = torch.as_tensor(np.asarray(rot6d), dtype=torch.float32)
    root = torch.as_tensor(np.asarray(root), dtype=torch.float32)
    shape = torch.as_tensor(np.asarray(shape), dtype=torch.float32)
    out = []
    with torch.no_grad():
        for s in range(0, rot.shape[0], chunk):
            rest = body.rest(shape[s:s + chunk])
            world = body.forward_kinematics(rest, rot[s:s + chunk], root[s:s + chunk])
            p = world[..., :3, 3]
            out.append(p if joints is None else p[..., joints, :])
    return torch.cat(out).numpy().astype(np.float32) if out else np.zeros((0,), np.float32)


def canonical(joints: np.ndarray) -> np.ndarray:
    """(N, T, J, 3) with joint 0 the Root -> the grasp frame's root at the horizontal origin."""
    j = np.asarray(joints, np.float32)
    offset = j[:, :1, :1].copy()
    offset[..., 1] = 0.0
    return j - offset


# ---- the network ---------------------------------------------------------------------------------


class RecognitionRNN(nn.Module):
    def __init__(self, n_in: int, n_classes: int, hidden: int = 128, layers: int = 2, feature_dim: int = FEATURE_DIM,
                 dropout: float = 0.1) -> None:
        super().__init__()
        self.config = {"n_in": n_in, "n_classes": n_classes, "hidden": hidden, "layers": layers,
                       "feature_dim": feature_dim, "dropout": dropout}
        self.register_buffer("mean", torch.zeros(n_in))
        self.register_buffer("std", torch.ones(n_in))
        self.inp = nn.Linear(n_in, hidden)
        self.gru = nn.GRU(hidden, hidden, layers, batch_first=True, dropout=dropout if layers > 1 else 0.0)
        self.feat = nn.Linear(hidden, feature_dim)
        self.out = nn.Linear(feature_dim, n_classes)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """x (B, T, n_in) un-normalised -> the penultimate features (B, feature_dim)."""
        h, _ = self.gru(F.leaky_relu(self.inp((x - self.mean) / self.std), 0.2))
        return torch.tanh(self.feat(h[:, -1]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # logits (B, n_classes)
        return self.out(self.features(x))


class Recognizer:
    """A trained classifier: joint positions (N, T, 23, 3) -> features, labels, logits."""

    def __init__(self, model: RecognitionRNN, intents: list[str], info: dict | None = None) -> None:
        self.model, self.intents, self.info = model.eval(), list(intents), dict(info or {})

    def inputs(self, joints: np.ndarray) -> torch.Tensor:
        j = canonical(joints)
        return torch.as_tensor(j.reshape(j.shape[0], j.shape[1], -1))

    def __call__(self, joints: np.ndarray, chunk: int = 512) -> tuple[np.ndarray, np.ndarray]:
        """-> features (N, D) float64, predicted intent indices (N,) (into self.intents)."""
        feats, preds = [], []
        x = self.inputs(joints)
        with torch.no_grad():
            for s in range(0, len(x), chunk):
                f = self.model.features(x[s:s + chunk])
                feats.append(f.numpy().astype(np.float64))
                preds.append(self.model.out(f).argmax(-1).numpy())
        if not feats:
            return np.zeros((0, self.model.config["feature_dim"])), np.zeros((0,), np.int64)
        return np.concatenate(feats), np.concatenate(preds)

    def save(self, path: Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        torch.save({"config": self.model.config, "state": self.model.state_dict(), "intents": self.intents,
                    "joints": BODY_JOINTS, "info": self.info}, tmp)
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> "Recognizer":
        ck = torch.load(Path(path), map_location="cpu", weights_only=False)
        if list(ck.get("joints", [])) != BODY_JOINTS:
            raise ValueError(f"{path}: classifier made for other joints")
        model = RecognitionRNN(**ck["config"])
        model.load_state_dict(ck["state"])
        return cls(model, ck["intents"], ck.get("info"))


# ---- training ------------------------------------------------------------------------------------


def split_joints(body, folder: Path, split: str) -> tuple[np.ndarray, np.ndarray, dict]:
    """A split's keyframe joint positions (N, T, 23, 3) and intent labels (N,)."""
    from model_export.dataset import load_split

    d = load_split(folder, split)
    return joint_positions(body, d["rot6d"], d["root_transl"], d["shape"]), d["intent"].astype(np.int64), d


def train_classifier(data: Path, out: Path, *, epochs: int = 80, seed: int = 0, batch_size: int = 64,
                     lr: float = 1e-3, hidden: int = 128, noise: float = 0.01, body=None,
                     progress: bool = False) -> dict:
    """Train on `data`'s train split, keep the best epoch on its val split (the train split's every
    10th sequence without one), save to `out`. Returns the training summary."""
    from model_export.dataset import load_meta
    from model_export.train import data_id
    from service.body import load_body_model

    t0 = time.perf_counter()
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    body = body or load_body_model(progress=False)
    meta = load_meta(data)
    intents = list(meta["intents"])
    jt, yt, _ = split_joints(body, data, "train")
    try:
        jv, yv, _ = split_joints(body, data, "val")
    except FileNotFoundError:
        val = np.arange(len(yt)) % 10 == 0
        jv, yv, jt, yt = jt[val], yt[val], jt[~val], yt[~val]
    rec = Recognizer(RecognitionRNN(jt.shape[2] * 3, len(intents), hidden=hidden), intents)
    xt, xv = rec.inputs(jt), rec.inputs(jv)
    flat = xt.reshape(-1, xt.shape[-1])
    rec.model.mean.copy_(flat.mean(0))
    rec.model.std.copy_(flat.std(0).clamp_min(1e-3))
    ytt, yvt = torch.as_tensor(yt), torch.as_tensor(yv)
    opt = torch.optim.Adam(rec.model.parameters(), lr=lr, weight_decay=1e-5)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(1, epochs))
    best = (-1.0, float("inf"))
    best_state, log = None, []
    for epoch in range(epochs):
        rec.model.train()
        perm = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for s in range(0, len(xt), batch_size):
            idx = perm[s:s + batch_size]
            x = xt[idx] + torch.randn(xt[idx].shape, generator=gen) * noise  # metres
            loss = F.cross_entropy(rec.model(x), ytt[idx], label_smoothing=0.05)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        sched.step()
        rec.model.eval()
        with torch.no_grad():
            logits = rec.model(xv)
            v_loss = float(F.cross_entropy(logits, yvt))
            v_acc = float((logits.argmax(-1) == yvt).float().mean())
        log.append({"epoch": epoch, "train_loss": total / len(xt), "val_loss": v_loss, "val_accuracy": v_acc})
        if progress:
            print(json.dumps(log[-1]))
        if (v_acc, -v_loss) > (best[0], -best[1]):
            best = (v_acc, v_loss)
            best_state = {k: v.clone() for k, v in rec.model.state_dict().items()}
    if best_state is not None:
        rec.model.load_state_dict(best_state)
    rec.model.eval()
    with torch.no_grad():
        train_acc = float((rec.model(xt).argmax(-1) == ytt).float().mean())
    info = {"data": str(data), "data_id": data_id(data), "epochs": epochs, "seed": seed, "n_train": int(len(xt)),
            "n_val": int(len(xv)), "best_val_accuracy": best[0], "best_val_loss": best[1], "train_accuracy": train_acc,
            "train_seconds": round(time.perf_counter() - t0, 2), "log": log}
    rec.info = info
    rec.save(out)
    return {k: v for k, v in info.items() if k != "log"}


# ---- the command ---------------------------------------------------------------------------------


def add_classifier_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, type=Path, help="keyframe dataset folder (meta.json, train/val.npz)")
    parser.add_argument("--out", required=True, type=Path, help="classifier file to write (e.g. runs/classifier.pt)")
    parser.add_argument("--epochs", type=int, default=80)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--hidden", type=int, default=128)
    parser.add_argument("--progress", action="store_true", help="print a JSON line per epoch")


def run_train_classifier(args: argparse.Namespace) -> int:
    torch.set_num_threads(1)
    summary = train_classifier(args.data, args.out, epochs=args.epochs, seed=args.seed, batch_size=args.batch_size,
                               lr=args.lr, hidden=args.hidden, progress=args.progress)
    print(json.dumps(summary))
    return 0
