"""Training: `imos train --data DIR --out RUN [--epochs E] [--ablation A] [--seed S]`.

Generation starts from the grasp frame alone (the past of the first frames is the grasp frame
repeated) and the whole sequence after it is generated. Scheduled sampling: teacher forcing for the
first `ss_start` of the epochs, then the fed-back past turns into the model's own predictions,
entirely by `ss_end`. Closed loop (model_export/closed_loop.py): wherever the past is the model's
own, so is the object, carried by its predicted hands as the runtime carries it.

Each epoch logs a torch rollout from the grasp frame alone (z at the prior's mean, the object
carried by the predicted hands), which drives the learning-rate schedule. Every `val_every` epochs
the model is exported and the validation takes are served by the runtime itself
(model_export/validate.py); the epoch with the best runtime score (MPJPE plus the semantic check)
is kept as best.pt.

RUN/ holds log.csv (losses per epoch), run.json (config, parameter counts, FLOPs per frame, timings),
last.pt (resumable: model, optimiser, scheduler, RNG, log) and best.pt (model + bundle metadata,
which the export reads through `load_trained`).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import json
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from model_export.closed_loop import ObjectCarry, hand_attachments, object_matrix
from model_export.dataset import load_meta, load_split
from model_export.losses import JointPositions, LossWeights, imos_loss, mpjpe
from model_export.model import ABLATIONS, PRESETS, IMoS, ModelConfig, build_model, unroll
from service.body.skeleton import ARM_IDX, BODY_IDX, JOINT_NAMES
from service.vocabulary import INTENTS, OBJECTS

DEFAULT_EPOCHS = 100
TEXT_DIMS = {"minilm": 384, "clip": 512}
CANONICAL_FRAME = ("translations relative to the grasp frame's root on the floor plane: "
                   "root x, z at frame 0 subtracted from root and object translations; y absolute")


@dataclass
class TrainConfig:
    epochs: int = DEFAULT_EPOCHS
    batch_size: int = 64
    lr: float = 5e-4
    seed: int = 0
    size: str = "default"
    ablation: str = "none"
    text_encoder: str = "minilm"
    ss_start: float = 0.1  # fraction of the epochs with pure teacher forcing
    ss_end: float = 0.4  # fraction of the epochs by which the past is all the model's own
    grad_clip: float = 1.0
    plateau_patience: int = 10  # epochs without a better rollout loss, once the ramp is over
    plateau_factor: float = 0.5
    weights: LossWeights = field(default_factory=LossWeights)
    model_overrides: dict = field(default_factory=dict)
    max_minutes: float | None = None  # stop (keeping the best) once the wall time passes this
    threads: int = 1
    val_every: int = 2  # epochs between runtime validations (0: none; best.pt on the torch rollout)
    val_limit: int = 240  # validation takes served per runtime validation
    balance: float = 0.0  # draw takes with weight count(intent)^-balance (0: each take once an epoch)
    # The fraction of training takes whose intent embedding is the zero vector, the "no intent"
    # condition that classifier-free guidance contrasts with the intent at serving (0: none).
    text_dropout: float = 0.0

    def resume_key(self) -> dict:  # what must match to resume (epochs and time budget may change)
        d = asdict(self)
        for name in ("epochs", "max_minutes", "threads"):
            d.pop(name)
        return d


def own_fraction(epoch: int, cfg: TrainConfig) -> float:
    """Scheduled sampling: the probability that a fed-back past frame is the model's own."""
    start, end = cfg.ss_start * cfg.epochs, cfg.ss_end * cfg.epochs
    if epoch < start:
        return 0.0
    return 1.0 if end <= start else float(min(1.0, (epoch - start + 1) / (end - start)))


# ---- data --------------------------------------------------------------------------------------


# Bodies whose data is in the rig's joint layout (service/body/skeleton.py; SMPL-X:
# service/body/smplx_backend.py).
BODY_MODELS = ("anny", "smplx")


def load_data(folder: Path) -> tuple[dict, dict]:
    """Splits (train, val) as model-ready tensors, plus the shared list of distinct shapes."""
    meta = load_meta(folder)
    if meta.get("body_model", "anny") not in BODY_MODELS:
        raise ValueError(f"training needs a dataset on one of the body models {BODY_MODELS} (in the rig's "
                         f"joint layout); got {meta.get('body_model')!r}")
    if "joint_names" in meta and tuple(meta["joint_names"]) != JOINT_NAMES:
        raise ValueError("dataset joint names differ from service.body.skeleton.JOINT_NAMES")
    raw = {"train": load_split(folder, "train")}
    try:
        raw["val"] = load_split(folder, "val")
    except FileNotFoundError:  # hold out every 10th training sequence
        tr = raw["train"]
        n = len(tr["intent"])
        val = np.arange(n) % 10 == 0
        raw = {"train": {k: v[~val] for k, v in tr.items()}, "val": {k: v[val] for k, v in tr.items()}}
    shapes = np.unique(np.concatenate([r["shape"] for r in raw.values()]).round(6), axis=0)
    return {name: to_tensors(r, meta, shapes) for name, r in raw.items()}, {"meta": meta, "shapes": shapes}


def to_tensors(r: dict, meta: dict, shapes: np.ndarray) -> dict[str, torch.Tensor]:
    unknown = sorted(set(meta["intents"]) - set(INTENTS)) + sorted(set(meta["objects"]) - set(OBJECTS))
    if unknown:
        raise ValueError(f"dataset words outside service.vocabulary: {unknown}")
    intent_map = np.array([INTENTS.index(w) for w in meta["intents"]])
    object_map = np.array([OBJECTS.index(w) for w in meta["objects"]])
    rot = torch.as_tensor(r["rot6d"], dtype=torch.float32)
    offset = torch.as_tensor(r["root_transl"][:, :1], dtype=torch.float32) * torch.tensor([1.0, 0.0, 1.0])
    root = torch.as_tensor(r["root_transl"], dtype=torch.float32) - offset
    obj = torch.cat([torch.as_tensor(r["obj_transl"], dtype=torch.float32) - offset,
                     torch.as_tensor(r["obj_rot6d"], dtype=torch.float32)], -1)
    rest_idx = [int(np.flatnonzero((shapes == s.round(6)).all(1))[0]) for s in r["shape"]]
    return {
        "pose": rot[:, :, ARM_IDX + BODY_IDX],  # (N, T, 22, 6)
        "root": root, "obj": obj,  # (N, T, 3), (N, T, 9)
        "contact": torch.as_tensor(r["contact"], dtype=torch.float32),
        "shape": torch.as_tensor(r["shape"], dtype=torch.float32),
        "object": torch.as_tensor(object_map[r["object"]]), "intent": torch.as_tensor(intent_map[r["intent"]]),
        "rest_idx": torch.tensor(rest_idx),
    }


def add_joints(data: dict, joints: JointPositions) -> None:
    with torch.no_grad():
        data["joints"] = joints(data["rest_idx"], data["pose"], data["root"])  # (N, T, 23, 3)
    data["attach"] = hand_attachments(joints, data)  # (N, T, 2, 4, 4)
    data["obj_matrix"] = object_matrix(data["obj"])  # (N, T, 4, 4)


def intent_weights(data: dict, balance: float) -> torch.Tensor | None:
    """Per-take sampling weights count(intent)^-balance: the synthetic data has ~800 takes of each
    common intent (pass, lift, inspect, offhand) and 16 of most others; balance 0.5 shrinks that
    50:1 ratio to 7:1 so the rare intents are learned, not averaged away."""
    if balance <= 0:
        return None
    counts = torch.bincount(data["intent"]).to(torch.float64)
    return counts[data["intent"]] ** -balance


def subset(data: dict, idx: torch.Tensor) -> dict:
    return {k: v[idx] for k, v in data.items()}


def data_id(folder: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(Path(folder).glob("*.json")) + sorted(Path(folder).glob("*.npz")):
        if path.name.endswith("_full.npz"):
            continue
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return "sha256:" + h.hexdigest()[:16]


def root_scale(train: dict) -> torch.Tensor:
    step = train["root"][:, 1:] - train["root"][:, :-1]
    return step.reshape(-1, 3).std(0).clamp(min=1e-3)


# ---- one epoch ---------------------------------------------------------------------------------


def validation_due(epoch: int, cfg: TrainConfig) -> bool:
    """Runtime validation every `val_every` epochs once the past is partly the model's own (teacher-
    forced epochs say nothing about serving); the run's last epoch is validated too."""
    return own_fraction(epoch, cfg) > 0 and (epoch + 1) % cfg.val_every == 0


def condition(model: IMoS, batch: dict, text_table: torch.Tensor, drop=None) -> torch.Tensor:  # -> phi (B, P)
    """drop (B,) bool: those takes get the zero intent embedding (no intent)."""
    onehot = F.one_hot(batch["object"], model.cfg.n_objects).float()
    hands = batch["contact"][:, 0]  # the hands holding at the grasp frame
    text = text_table[batch["intent"]]
    if drop is not None:
        text = text * (~drop)[:, None]
    return model.encoder(onehot, text, batch["shape"], hands)


def train_loss(model, batch, text_table, weights, joints, p_own, gen, text_dropout: float = 0.0):
    drop = torch.rand(len(batch["intent"]), generator=gen) < text_dropout if text_dropout > 0 else None
    phi = condition(model, batch, text_table, drop)
    out = unroll(model, phi, batch["pose"], batch["root"], batch["obj"], batch["contact"],
                 p_own=p_own, posterior=True, generator=gen, carry=ObjectCarry(joints, batch))
    return imos_loss(out, batch, weights, joints)


ROLLOUT_TERMS = ("pose", "velocity", "root", "contact", "joints", "object")  # the rollout loss: no KL (z from the prior)


@torch.no_grad()
def evaluate(model, data, text_table, weights, joints, chunk: int = 512) -> dict[str, float]:
    """Roll out from the grasp frame with z at the prior mean, the object carried by the predicted
    hands; loss terms without KL, and MPJPE."""
    model.eval()
    sums, n = {}, len(data["pose"])
    for start in range(0, n, chunk):
        batch = subset(data, torch.arange(start, min(start + chunk, n)))
        out = unroll(model, condition(model, batch, text_table), batch["pose"], batch["root"], batch["obj"],
                     carry=ObjectCarry(joints, batch))
        _, terms = imos_loss(out, batch, weights, joints)
        terms = {name: terms[name] for name in ROLLOUT_TERMS if name in terms}
        terms["mpjpe"] = mpjpe(out, batch, joints)
        for name, v in terms.items():
            sums[name] = sums.get(name, 0.0) + v * len(batch["pose"])
    model.train()
    terms = {name: v / n for name, v in sums.items()}
    terms["loss"] = sum(getattr(weights, name) * v for name, v in terms.items() if name != "mpjpe")
    return terms


def batches(n: int, size: int, gen: torch.Generator, weights: torch.Tensor | None = None) -> list[torch.Tensor]:
    """One epoch's batches: a permutation, or with `weights` (n,) n draws with replacement."""
    perm = torch.randperm(n, generator=gen) if weights is None else torch.multinomial(weights, n, True, generator=gen)
    if n <= size:
        return [perm]
    return [perm[i:i + size] for i in range(0, n - size + 1, size)]  # drop the ragged last batch


# ---- measurements ------------------------------------------------------------------------------


def flops_per_frame(model: IMoS) -> dict[str, int]:
    """Multiply-adds x 2 (torch's flop counter) of each per-frame step at batch 1, eval mode."""
    from torch.utils.flop_counter import FlopCounterMode

    cfg, k = model.cfg, model.cfg.k
    was_training = model.training
    model.eval()
    phi = torch.zeros(1, cfg.phi_dim)
    inputs = {
        "condition_encoder": (torch.zeros(1, cfg.n_objects), torch.zeros(1, cfg.text_dim),
                              torch.zeros(1, cfg.shape_dim)) + ((torch.zeros(1, 2),) if cfg.hands_input else ()),
        "arm_step": (phi, torch.zeros(1, k, 6, 6), torch.zeros(1, k, 9), torch.zeros(1, cfg.arm_latent)),
        "body_step": (phi, torch.zeros(1, k, 16, 6), torch.zeros(1, 6, 6), torch.zeros(1, k, 9),
                      torch.zeros(1, k, 3), torch.zeros(1, cfg.body_latent)),
        "whole_step": (phi, torch.zeros(1, k, 22, 6), torch.zeros(1, k, 9), torch.zeros(1, k, 3),
                       torch.zeros(1, cfg.body_latent)),
    }
    if cfg.phase_input:
        for name in ("arm_step", "body_step", "whole_step"):
            inputs[name] += (torch.zeros(1, 1),)
    out = {}
    with torch.no_grad():
        for name, module in model.steps().items():
            counter = FlopCounterMode(display=False)
            with counter:
                module(*inputs[name])
            out[name] = int(counter.get_total_flops())
    model.train(was_training)
    out["per_frame"] = sum(v for n, v in out.items() if n != "condition_encoder")
    return out


# ---- checkpoints -------------------------------------------------------------------------------


def bundle_meta(cfg: TrainConfig, model: IMoS, encoder_id: str, table: torch.Tensor, extra: dict) -> dict:
    return {
        "format": 1,
        "model_config": model.cfg.to_dict(),
        "ablation": cfg.ablation,
        "seed": cfg.seed,
        "T": extra["T"], "k": model.cfg.k,
        "joint_groups": {"arms": [JOINT_NAMES[j] for j in ARM_IDX], "body": [JOINT_NAMES[j] for j in BODY_IDX]},
        "pose_order": "arm joints then body joints (22), 6D, local, relative to rest",
        "canonical_frame": CANONICAL_FRAME,
        "intents": list(INTENTS), "objects": list(OBJECTS),
        "text_encoder": encoder_id,
        "intent_embeddings": table.tolist(),
        "train_data": extra["data_id"],
        "parameters": model.parameter_counts(),
        "flops_per_frame": flops_per_frame(model),
    }


def load_trained(path: Path) -> tuple[IMoS, dict]:
    """best.pt (or last.pt) -> the model in eval mode and its bundle metadata."""
    ckpt = torch.load(Path(path), map_location="cpu", weights_only=False)
    model = IMoS(ModelConfig.from_dict(ckpt["meta"]["model_config"]))
    model.load_state_dict(ckpt["model"])
    return model.eval(), ckpt["meta"]


def save_atomic(obj, path: Path) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save(obj, tmp)
    tmp.replace(path)


def write_log(out: Path, log: list[dict]) -> None:
    names = list(dict.fromkeys(k for row in log for k in row))
    with open(out / "log.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=names)
        writer.writeheader()
        writer.writerows(log)


# ---- the loop ----------------------------------------------------------------------------------


def train(data_dir: Path, out: Path, cfg: TrainConfig, restart: bool = False, progress: bool = True,
          body=None, stop_after: int | None = None) -> dict:
    """Trains (or resumes) a run; returns run.json's content. `stop_after` ends this call after that
    many epochs, as an interruption would (resuming continues the same schedule)."""
    torch.set_num_threads(cfg.threads)
    data_dir, out = Path(data_dir), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    last_path = out / "last.pt"
    ckpt = None
    if last_path.exists() and not restart:
        ckpt = torch.load(last_path, map_location="cpu", weights_only=False)
    if ckpt is not None and ckpt["resume_key"] != json.loads(json.dumps(cfg.resume_key())):
        raise ValueError(f"{last_path} was trained with another configuration; use --restart to start over")

    if ckpt is not None and ckpt["meta"]["train_data"] != (this_data := data_id(data_dir)):
        raise ValueError(f"{last_path} was trained on data {ckpt['meta']['train_data']}, not on {data_dir} "
                         f"({this_data}); use --restart to start over")
    splits, info = load_data(data_dir)
    train_d, val_d = splits["train"], splits["val"]
    if body is None:
        from service.body import load_body_model

        body = load_body_model(info["meta"].get("body_model", "anny"), progress=progress)
    if body.name != info["meta"].get("body_model", "anny"):
        raise ValueError(f"{data_dir} is data of the {info['meta'].get('body_model', 'anny')!r} body; "
                         f"training was given the {body.name!r} body")
    joints = JointPositions(body, torch.as_tensor(info["shapes"], dtype=torch.float32))
    add_joints(train_d, joints)
    add_joints(val_d, joints)
    validator = None
    if cfg.val_every > 0:
        from model_export.validate import RuntimeValidator
        from service.body.landmarks import compute_landmarks

        validator = RuntimeValidator(data_dir, body, compute_landmarks(body), limit=cfg.val_limit, seed=cfg.seed)

    if ckpt is not None:
        meta = ckpt["meta"]
        encoder_id, table = meta["text_encoder"], torch.tensor(meta["intent_embeddings"])
    else:
        encoder_id, table = text_table(cfg)
    torch.manual_seed(cfg.seed)
    model = build_model(cfg.size, cfg.ablation, text_dim=table.shape[1], **cfg.model_overrides)
    model.body.root_scale.copy_(root_scale(train_d))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=cfg.plateau_factor, patience=cfg.plateau_patience)
    gen = torch.Generator().manual_seed(cfg.seed)
    state = {"epoch": 0, "best_val": float("inf"), "best_epoch": -1, "log": [], "train_seconds": 0.0,
             "best_seconds": 0.0, "cpu_seconds": 0.0}
    if ckpt is not None:
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        gen.set_state(ckpt["generator"])
        state = ckpt["state"]
        meta = ckpt["meta"]
    else:
        extra = {"T": int(train_d["pose"].shape[1]), "data_id": data_id(data_dir)}
        meta = bundle_meta(cfg, model, encoder_id, table, extra)
        meta["body_model"] = {"name": body.name, "rig": body.rig}  # the exporter writes it into the manifest
    run = {"config": asdict(cfg), "data": str(data_dir), "train_data": meta["train_data"],
           "text_encoder": encoder_id, "parameters": meta["parameters"], "flops_per_frame": meta["flops_per_frame"],
           "n_train": len(train_d["pose"]), "n_val": len(val_d["pose"]), "torch": torch.__version__,
           "machine": platform.processor() or platform.machine(), "threads": cfg.threads}

    draw_weights = intent_weights(train_d, cfg.balance)  # (N,) or None: the same every epoch
    t_start = time.perf_counter() - state["train_seconds"]
    bar = _progress(cfg.epochs, state["epoch"], progress)
    first_epoch = state["epoch"]
    for epoch in range(first_epoch, cfg.epochs):
        if cfg.max_minutes is not None and state["train_seconds"] > 60 * cfg.max_minutes:
            break
        if stop_after is not None and epoch - first_epoch >= stop_after:
            break
        t0, c0 = time.perf_counter(), time.process_time()
        p_own = own_fraction(epoch, cfg)
        sums, n_batches = {}, 0
        for idx in batches(len(train_d["pose"]), cfg.batch_size, gen, draw_weights):
            loss, terms = train_loss(model, subset(train_d, idx), table, cfg.weights, joints, p_own, gen,
                                     cfg.text_dropout)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            terms["loss"] = float(loss.detach())
            for name, v in terms.items():
                sums[name] = sums.get(name, 0.0) + v
            n_batches += 1
        val = evaluate(model, val_d, table, cfg.weights, joints)
        if p_own >= 1.0:  # the rollout loss rises while the past turns into the model's own: wait for it
            sched.step(val["loss"])
        served = None
        # The run's last epoch: the schedule's, or the last that fits the time budget.
        now = time.perf_counter()
        last = epoch == cfg.epochs - 1 or (cfg.max_minutes is not None
                                           and now - t_start + (now - t0) > 60 * cfg.max_minutes)
        if validator is not None and (last or validation_due(epoch, cfg)):
            served = validator(model, meta, workdir=out)
            model.train()
        state["train_seconds"] = time.perf_counter() - t_start
        state["cpu_seconds"] = state.get("cpu_seconds", 0.0) + time.process_time() - c0
        row = {"epoch": epoch, "p_own": round(p_own, 4), "lr": opt.param_groups[0]["lr"],
               **{f"train_{n}": v / n_batches for n, v in sums.items()}, **{f"val_{n}": v for n, v in val.items()},
               "epoch_seconds": round(time.perf_counter() - t0, 3),
               "epoch_cpu_seconds": round(time.process_time() - c0, 3), "seconds": round(state["train_seconds"], 2)}
        if served is not None:
            row.update({f"served_{n}": v for n, v in served.items() if not isinstance(v, dict)})
        state["log"].append(row)
        state["epoch"] = epoch + 1
        score = val["loss"] if validator is None else (served["score"] if served is not None else None)
        if score is not None and score < state["best_val"]:
            state.update(best_val=score, best_epoch=epoch, best_seconds=state["train_seconds"])
            meta["metrics"] = {"val": val, "best_epoch": epoch, "served": served,
                               "selected_on": "rollout loss" if validator is None else "served score"}
            save_atomic({"model": model.state_dict(), "meta": meta}, out / "best.pt")
        save_atomic({"model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                     "generator": gen.get_state(), "state": state, "meta": meta,
                     "resume_key": json.loads(json.dumps(cfg.resume_key()))}, last_path)
        write_log(out, state["log"])
        bar.update(1)
        bar.set_postfix(loss=f"{row['train_loss']:.4f}", val=f"{val['loss']:.4f}",
                        mpjpe_mm=f"{1000 * val['mpjpe']:.1f}", p_own=f"{p_own:.2f}",
                        **({} if served is None else {"served_mm": f"{served['mpjpe_mm']:.1f}",
                                                      "sem": f"{served['semantic_ok']:.2f}"}))
    bar.close()

    timing = {"train_seconds": round(state["train_seconds"], 2), "best_seconds": round(state["best_seconds"], 2),
              "train_cpu_seconds": round(state.get("cpu_seconds", 0.0), 2),
              "epochs_done": state["epoch"], "best_epoch": state["best_epoch"], "best_val": state["best_val"],
              "seconds_per_epoch": round(state["train_seconds"] / max(state["epoch"], 1), 3)}
    run.update(timing)
    if (out / "best.pt").exists():
        best = torch.load(out / "best.pt", map_location="cpu", weights_only=False)
        best["meta"].update(timing)
        save_atomic(best, out / "best.pt")
        run["metrics"] = best["meta"].get("metrics")
    (out / "run.json").write_text(json.dumps(run, indent=1))
    return run


def text_table(cfg: TrainConfig) -> tuple[str, torch.Tensor]:
    """The intent vocabulary's embeddings (len(INTENTS), E) and the encoder id."""
    from model_export.text_encoder import embed_vocabulary, get_text_encoder

    name = cfg.text_encoder
    if cfg.ablation == "random-text":
        name = f"random:{TEXT_DIMS.get(cfg.text_encoder.partition(':')[0], 384)}"
    encoder = get_text_encoder(name)
    return encoder.id, torch.as_tensor(embed_vocabulary(encoder, list(INTENTS)))


def _progress(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="train", unit="epoch", disable=not enabled, file=sys.stderr)


# ---- command line ------------------------------------------------------------------------------


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, type=Path, help="keyframe dataset folder (meta.json, train/val.npz)")
    parser.add_argument("--out", required=True, type=Path, help="run folder (resumed when it holds last.pt)")
    parser.add_argument("--epochs", type=int, default=DEFAULT_EPOCHS)
    parser.add_argument("--ablation", choices=ABLATIONS, default="none")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--size", choices=tuple(PRESETS), default="default", help="network size preset")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--lr", type=float, default=5e-4)
    parser.add_argument("--text-encoder", default="minilm", help="minilm | clip[:PATH] | random")
    parser.add_argument("--max-minutes", type=float, default=None, help="stop after this much training time")
    parser.add_argument("--threads", type=int, default=1, help="intra-op threads (1 is fastest on small VMs)")
    parser.add_argument("--val-every", type=int, default=2,
                        help="epochs between validations served by the runtime (0: select on the torch rollout)")
    parser.add_argument("--val-limit", type=int, default=240, help="validation takes served per validation")
    parser.add_argument("--free-bits", type=float, default=LossWeights().free_bits,
                        help="KL free bits, nats per frame over the latent (0: plain KL)")
    parser.add_argument("--balance", type=float, default=TrainConfig.balance,
                        help="draw takes with weight count(intent)^-BALANCE (0: each take once an epoch)")
    parser.add_argument("--object-weight", type=float, default=LossWeights.object,
                        help="weight of the carried-object loss (metres, 0: off)")
    parser.add_argument("--wrist-weight", type=float, default=LossWeights.wrist,
                        help="extra weight of the forearm and hand rotations' pose loss (0: off)")
    parser.add_argument("--text-dropout", type=float, default=TrainConfig.text_dropout,
                        help="fraction of takes trained without their intent (for classifier-free guidance)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a ModelConfig field, e.g. --set residual_body=true --set body_hidden=256")
    parser.add_argument("--restart", action="store_true", help="start over even if --out holds a checkpoint")
    parser.add_argument("--no-progress", action="store_true")


def parse_overrides(items: list[str]) -> dict:
    """['residual_body=true', 'body_hidden=256'] -> typed ModelConfig overrides."""
    fields = {f.name: f.type for f in dataclasses.fields(ModelConfig)}
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        fixed = ("text_dim", "n_objects", "shape_dim")  # set by the data and the text encoder
        if key not in fields or key in fixed:
            accepted = ", ".join(f for f in fields if f not in fixed)
            raise SystemExit(f"--set {item}: unknown model option {key!r}; accepted: {accepted}")
        kind = fields[key] if isinstance(fields[key], str) else fields[key].__name__
        if kind == "bool":
            out[key] = value.lower() in ("1", "true", "yes")
        elif kind == "str":  # a choice (norm, attention_out): the model's constructor checks it
            out[key] = value
        else:
            try:
                out[key] = int(value)
            except ValueError:
                raise SystemExit(f"--set {item}: {key} takes a whole number") from None
    return out


def run_train(args: argparse.Namespace) -> int:
    weights = LossWeights(free_bits=args.free_bits, object=args.object_weight, wrist=args.wrist_weight)
    cfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, size=args.size,
                      ablation=args.ablation, text_encoder=args.text_encoder, max_minutes=args.max_minutes,
                      threads=args.threads, model_overrides=parse_overrides(getattr(args, "set", [])),
                      val_every=args.val_every, val_limit=args.val_limit, balance=args.balance,
                      text_dropout=args.text_dropout, weights=weights)
    run = train(args.data, args.out, cfg, restart=args.restart, progress=not args.no_progress)
    print(json.dumps({k: run[k] for k in ("best_epoch", "best_val", "train_seconds", "parameters")}))
    return 0
