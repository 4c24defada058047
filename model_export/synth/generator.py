"""`imos data synth`: the open synthetic intent-object dataset.

Every intent-object pair of the vocabulary, performed TAKES_PER_PAIR times by each of 10
subjects with that subject's style; the takes of a pair differ in tempo, amplitude, table
placement, holding hand (where the object is held by one: the first take with the dominant hand,
the second with the other) and the idle arm. Split by subject as the paper: s1 validation, s10
test, s2-s9 train; a few pairs appear only in s10. Sequences are generated in a fixed order
(every pair's first take, then the second takes), each from its own seed, so `--limit N` gives
the first N sequences of the full run and the same seed gives identical arrays.

Chained takes (`--chained-fraction F`, 0 by default): each sequence is, with probability F (drawn
from its own index), a take of its intent that starts where a lead intent of the same object left
the body (`choreography.chain_takes`): the lead is performed over one take duration from the
grasp, and the sequence's keyframes are the main intent's, from the end of the lead on, so frame 0
is mid-hold rather than the grasp. `lead` [N] names the lead intent (-1: none, a take from the grasp).
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from model_export.dataset import SPLITS, save_meta, save_split
from model_export.synth.choreography import chain_takes, lead_intents, make_take
from model_export.synth.sequence import DURATION, FULL_FPS, KEY_FPS, KEYFRAMES, Style, TakeBuilder
from service.body.rotations import matrix_to_rot6d
from service.body.shape import PHENOTYPES
from service.vocabulary import INTENTS, OBJECTS, PAIRS

GENERATOR_VERSION = "1.5"
TAKES_PER_PAIR = 2  # (3 would not fit the 30 min a full run may take on two workers)
# Per take, around the subject's style: tempo and amplitude factors, table offsets (m; the table
# height and distance are drawn per take as before), idle-arm hang offset (m) and sway.
VARIATION = {"tempo": (0.88, 1.12), "amplitude": (0.9, 1.1), "table_height": (0.72, 0.88),
             "table_distance": (0.3, 0.4), "table_lateral": (0.05, 0.16), "table_shift": (-0.03, 0.03),
             "idle_offset": ((-0.02, 0.02), (-0.02, 0.03), (0.0, 0.06)), "sway": (0.6, 1.6),
             "sway_rate": (0.7, 1.4),
             "hand": "one-handed objects: take 0 the subject's dominant hand, take 1 the other"}
# (gender, age, muscle, weight, height, proportions): a spread of adults, 1.53 m to 1.94 m tall
# (statures in the comments; Anny's height parameter interacts with the others).
SUBJECT_SHAPES = {
    1: (0.15, 0.45, 0.45, 0.40, 0.46, 0.50),  # 1.56 m
    2: (0.85, 0.50, 0.60, 0.55, 0.69, 0.50),  # 1.78 m
    3: (0.30, 0.70, 0.40, 0.65, 0.26, 0.40),  # 1.60 m
    4: (0.95, 0.40, 0.75, 0.45, 0.95, 0.60),  # 1.88 m
    5: (0.05, 0.35, 0.50, 0.30, 0.69, 0.70),  # 1.66 m
    6: (0.70, 0.85, 0.35, 0.70, 0.43, 0.40),  # 1.72 m
    7: (0.50, 0.55, 0.50, 0.50, 0.50, 0.50),  # 1.69 m
    8: (0.20, 0.60, 0.55, 0.80, 0.35, 0.45),  # 1.63 m
    9: (0.90, 0.65, 0.45, 0.35, 0.67, 0.55),  # 1.94 m
    10: (0.40, 0.45, 0.60, 0.60, 0.46, 0.60),  # 1.53 m
}
LEFT_HANDED = {4, 8}
SPLIT_OF = {1: "val", 10: "test", **{s: "train" for s in range(2, 10)}}
# Intent-object pairs only the test subject performs (the paper's unseen test pairs).
HELDOUT_PAIRS = (("offhand", "waterbottle"), ("pass", "mug"), ("lift", "teapot"), ("inspect", "duck"),
                 ("drink", "wineglass"), ("pour", "bowl"), ("offhand", "cubemedium"), ("lift", "hammer"))


def subject_style(subject: int, seed: int) -> Style:
    rng = np.random.default_rng([seed, 7919, subject])
    return Style(speed=float(rng.uniform(0.9, 1.1)), amplitude=float(rng.uniform(0.85, 1.15)),
                 sway=float(rng.uniform(0.005, 0.015)), elbow_out=float(rng.uniform(0.4, 0.8)))


CHAIN_KEY = 0xC4A1  # the random stream that picks the chained takes and their leads


def plan(seed: int, chained_fraction: float = 0.0) -> list[dict]:
    """The deterministic list of sequences: (take, pair, subject) in a fixed order; with
    `chained_fraction` > 0 some are chained (`lead`: the intent they start after)."""
    items = []
    for take in range(TAKES_PER_PAIR):
        for subject in range(1, 11):
            for intent, obj in PAIRS:
                if (intent, obj) in HELDOUT_PAIRS and subject != 10:
                    continue
                items.append({"index": len(items), "intent": intent, "object": obj, "subject": subject,
                              "split": SPLIT_OF[subject], "take": take})
    # Interleave so that any prefix (--limit) covers many pairs and subjects: round r holds
    # every pair once, performed by subject (pair + r) mod 10.
    by_intent: dict[str, list[str]] = {}
    for intent, obj in PAIRS:
        by_intent.setdefault(intent, []).append(obj)
    # Within a round, pairs alternate between intents: the k-th object of every intent, then the next.
    pair_rank = {(i, o): (k, INTENTS.index(i)) for i, objs in by_intent.items() for k, o in enumerate(objs)}
    pair_order = {p: n for n, p in enumerate(sorted(PAIRS, key=pair_rank.__getitem__))}

    def rank(it: dict) -> tuple[int, int, int]:
        p = pair_order[(it["intent"], it["object"])]
        return (it["take"], (it["subject"] - 1 - p) % 10, p)

    order = sorted(items, key=rank)
    for i, it in enumerate(order):
        it["index"] = i
        it["seed"] = int(np.random.default_rng([seed, i]).integers(2**31))
        it["lead"] = choose_lead(it, seed, chained_fraction)
    return order


def choose_lead(item: dict, seed: int, chained_fraction: float) -> str | None:
    """The lead intent of a chained take, or None (drawn from the sequence's index: any prefix of
    the plan is chained as in the full run). The lead pair obeys the held-out pairs too."""
    if not chained_fraction > 0:
        return None
    from service.objects import get_object

    rng = np.random.default_rng([seed, item["index"], CHAIN_KEY])
    if rng.random() >= chained_fraction:
        return None
    excluded = frozenset(HELDOUT_PAIRS) if item["subject"] != 10 else frozenset()
    leads = lead_intents(item["intent"], item["object"], get_object(item["object"]).two_handed, PAIRS, excluded)
    return leads[int(rng.integers(len(leads)))] if leads else None


_WORKER: dict = {}


def _init_worker() -> None:
    torch.set_num_threads(1)
    from service.body import load_body_model
    from service.body.landmarks import compute_landmarks
    from service.grasp import GraspInitialiser

    body = load_body_model(progress=False)
    landmarks = compute_landmarks(body)
    _WORKER.update(body=body, landmarks=landmarks, builder=TakeBuilder(body, landmarks, GraspInitialiser(body, landmarks)))


def generate_one(item: dict, base_seed: int) -> dict:
    """One sequence: keyframes (15 at KEY_FPS) and the full-rate motion (FULL_FPS)."""
    if not _WORKER:
        _init_worker()
    from service.objects import get_object

    body, builder = _WORKER["body"], _WORKER["builder"]
    # The grasp caches key on shape, object and sites, not on the placement: a worker's earlier
    # takes would change this one's fingers. Each take starts from empty caches (same arrays
    # whatever the worker count or order).
    builder.grasp.clear_caches()
    rng = np.random.default_rng(item["seed"])
    subject = item["subject"]
    obj = get_object(item["object"])
    style, var = take_style(subject_style(subject, base_seed), rng)
    dominant = "left" if subject in LEFT_HANDED else "right"
    other = "right" if dominant == "left" else "left"
    hand = dominant if obj.two_handed or item.get("take", 0) % 2 == 0 else other
    take = make_take(item["intent"], item["object"], rng, style.amplitude, hand, obj.two_handed, style.speed)
    if item.get("lead"):
        lead = make_take(item["lead"], item["object"], rng, style.amplitude, hand, obj.two_handed, style.speed)
        take = chain_takes(lead, take)
    shape = torch.tensor(SUBJECT_SHAPES[subject], dtype=torch.float32)
    rest = body.rest(shape)
    placement = table_placement(rest, take, rng)
    start = (take.parts - 1) * DURATION  # a chained take's sequence: its main part, after the lead
    t_full = start + torch.arange(0, DURATION + 1e-6, 1 / FULL_FPS)
    t_key = start + torch.arange(KEYFRAMES) / KEY_FPS
    times = torch.cat([t_key, t_full])
    out = builder.build(rest, obj, take, placement, style, rng, times)
    k = KEYFRAMES

    def arrays(sl: slice) -> dict[str, np.ndarray]:
        pose = out["object_pose"][sl]
        return {
            "rot6d": matrix_to_rot6d(out["rotations"][sl]).numpy().astype(np.float32),
            "root_transl": out["root"][sl].numpy().astype(np.float32),
            "obj_transl": pose[:, :3, 3].numpy().astype(np.float32),
            "obj_rot6d": matrix_to_rot6d(pose[:, :3, :3]).numpy().astype(np.float32),
            "contact": out["contact"][sl].numpy().astype(np.float32),
        }

    var["table"] = placement.position.numpy().astype(np.float32)
    return {"item": item, "key": arrays(slice(0, k)), "full": arrays(slice(k, None)),
            "shape": shape.numpy(), "hands": np.array([s in take.hands for s in ("left", "right")], np.float32),
            "hand": 2 if len(take.hands) == 2 and take.switch is None else SIDES_LR.index(hand), "variation": var, "grasp_metrics": out["grasp"].metrics}


SIDES_LR = ("left", "right")


def take_style(style: Style, rng: np.random.Generator) -> tuple[Style, dict]:
    """The subject's style varied for one take: tempo, amplitude and the idle arm."""
    v = VARIATION
    tempo, amp = float(rng.uniform(*v["tempo"])), float(rng.uniform(*v["amplitude"]))
    offset = tuple(float(rng.uniform(*r)) for r in v["idle_offset"])
    out = replace(style, speed=style.speed * tempo, amplitude=style.amplitude * amp,
                  sway=style.sway * float(rng.uniform(*v["sway"])), idle_offset=offset,
                  sway_rate=float(rng.uniform(*v["sway_rate"])), sway_phase=float(rng.uniform(0, 2 * np.pi)))
    return out, {"tempo": np.float32(out.speed), "amplitude": np.float32(out.amplitude)}


def table_placement(rest, take, rng: np.random.Generator):
    """Where the object stands for this take: the table's height and distance scaled with the
    subject, beside the holding hand, shifted a little along the table."""
    from service.grasp import LATERAL, Placement

    v = VARIATION
    pelvis = rest.bone_poses[0, 1, :3, 3]
    one_side = not (len(take.hands) == 2 and take.switch is None)
    lateral = LATERAL[take.hands[0]] * rng.uniform(*v["table_lateral"]) if one_side else 0.0
    lateral += rng.uniform(*v["table_shift"])
    height = float(rest.bone_poses[0, 1, 1, 3])  # the table scales a little with the subject
    return Placement(torch.tensor([float(pelvis[0]) + lateral, rng.uniform(*v["table_height"]) * height / 0.93,
                                   float(pelvis[2]) + rng.uniform(*v["table_distance"])], dtype=torch.float32))


def synth(out_dir: Path, seed: int = 0, limit: int | None = None, workers: int | None = None,
          chained_fraction: float = 0.0) -> dict:
    if not 0.0 <= chained_fraction <= 1.0:
        raise ValueError(f"chained_fraction = {chained_fraction!r}; accepted: a number in [0, 1]")
    t0 = time.perf_counter()
    items = plan(seed, chained_fraction)
    if limit is not None:
        items = items[:limit]
    workers = workers or min(2, os.cpu_count() or 1)
    from tqdm import tqdm

    results = []
    if workers > 1:
        with ProcessPoolExecutor(workers, initializer=_init_worker) as pool:
            futures = [pool.submit(generate_one, it, seed) for it in items]
            for fut in tqdm(futures, desc="synth", unit="seq"):
                results.append(fut.result())
    else:
        for it in tqdm(items, desc="synth", unit="seq"):
            results.append(generate_one(it, seed))
    counts = {}
    for split in SPLITS:
        rs = [r for r in results if r["item"]["split"] == split]
        counts[split] = len(rs)
        if not rs:
            continue
        key = {name: np.stack([r["key"][name] for r in rs]) for name in rs[0]["key"]}
        key.update(
            shape=np.stack([r["shape"] for r in rs]),
            intent=np.array([INTENTS.index(r["item"]["intent"]) for r in rs], np.int64),
            object=np.array([OBJECTS.index(r["item"]["object"]) for r in rs], np.int64),
            subject=np.array([r["item"]["subject"] for r in rs], np.int64),
            fps=np.full(len(rs), KEY_FPS, np.float32),
            hands=np.stack([r["hands"] for r in rs]),
            index=np.array([r["item"]["index"] for r in rs], np.int64),
            # added in 1.5 (training reads the arrays above): which take of its (subject, pair),
            # the hand holding it first (0 left, 1 right, 2 both) and how the take was varied
            take=np.array([r["item"]["take"] for r in rs], np.int64),
            hand=np.array([r["hand"] for r in rs], np.int64),
            tempo=np.array([r["variation"]["tempo"] for r in rs], np.float32),
            amplitude=np.array([r["variation"]["amplitude"] for r in rs], np.float32),
            table=np.stack([r["variation"]["table"] for r in rs]),
            # chained takes: the intent the take starts after (-1: from the grasp)
            lead=np.array([INTENTS.index(r["item"]["lead"]) if r["item"].get("lead") else -1 for r in rs], np.int64),
        )
        save_split(out_dir, split, key)
        full = {name: np.stack([r["full"][name] for r in rs]) for name in rs[0]["full"]}
        full.update(length=np.full(len(rs), full["rot6d"].shape[1], np.int64),
                    fps=np.full(len(rs), FULL_FPS, np.float32), index=key["index"])
        save_split(out_dir, split, full, full=True)
    from service.body.skeleton import JOINT_NAMES

    meta = {
        "source": "synthetic", "generator_version": GENERATOR_VERSION, "seed": seed, "limit": limit,
        "body_model": "anny", "rig": "game_engine", "joint_names": list(JOINT_NAMES),
        "shape_params": list(PHENOTYPES), "intents": list(INTENTS), "objects": list(OBJECTS),
        "keyframes": KEYFRAMES, "keyframe_fps": KEY_FPS, "full_fps": FULL_FPS,
        "splits": {"train": [2, 3, 4, 5, 6, 7, 8, 9], "val": [1], "test": [10]},
        "counts": counts, "heldout_pairs": [list(p) for p in HELDOUT_PAIRS],
        "takes_per_pair": TAKES_PER_PAIR, "chained_fraction": chained_fraction,
        "chained": sum(1 for r in results if r["item"].get("lead")),
        "variation": {k: list(v) if isinstance(v, tuple) else v for k, v in VARIATION.items()},
        "subjects": {str(k): dict(zip(PHENOTYPES, v)) for k, v in SUBJECT_SHAPES.items()},
        "styles": {str(k): asdict(subject_style(k, seed)) for k in SUBJECT_SHAPES},
        "generation_seconds": round(time.perf_counter() - t0, 1),
    }
    save_meta(out_dir, meta)
    return meta
