"""`imos evaluate-chains`: chained intents (service/runtime/chain.py) on the test subject's conditions.

Chain c starts from a test take spread evenly over the split: its body shape, object, grasping
hand(s) and grasp placement (as `imos evaluate` requests a take, with the same placement
fallback), its intent as the first segment, then 1 to 3 more intents of the same object (2, 3 and
4 segments in turn), drawn with the chain's own seed, each segment the data's keyframes (15).
The motion comes from the service's own `generate_chain` at the data's full rate.

Measured per segment: the semantic check of `imos data check` on the segment's own frames (from
its first to its last keyframe's time; `model_export.validate.take_semantic_ok`). Per join: the
largest joint step (degrees, any of the 53 joints' local rotations, between consecutive output
frames) over the two steps around the join, against the ground truth's p99 step: the 99th
percentile over every frame of the split's full-rate takes of the largest joint step in that
frame. The joint-position step (cm, the 53 joints in the world) is reported the same way.

    imos evaluate-chains --model service/models/default --data DIR --split test --limit 60 [--docs docs/eval/README.md]

`--place` closes every chain with the `place` segment (the object put back on the table; not a
trained intent, so no semantic check): its joins are reported apart, with the steps inside it.

`--docs` writes the "Chains" section (the end of that file, under its own heading; the rest of
the file is kept as it is). The model was not trained on chained takes unless its manifest's
training data says so (`imos data synth --chained-fraction`).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

SECTION = "## Chains"
SEGMENTS_PER_CHAIN = (2, 3, 4)


def joint_steps(rot: torch.Tensor) -> np.ndarray:
    """rot (F, J, 3, 3) local rotations -> (F-1, J) each joint's turn at each frame step, degrees."""
    step = rot[:-1].transpose(-1, -2) @ rot[1:]
    cos = ((step.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    return np.degrees(torch.arccos(cos).numpy())


def step_degrees(rot: torch.Tensor) -> np.ndarray:
    """rot (F, J, 3, 3) local rotations -> (F-1,) the largest joint turn of each frame step, degrees."""
    return joint_steps(rot).max(-1)


def step_cm(world: torch.Tensor) -> np.ndarray:
    """world (F, J, 4, 4) -> (F-1,) the largest joint displacement of each frame step, cm."""
    p = world[..., :3, 3]
    return 100 * (p[1:] - p[:-1]).norm(dim=-1).amax(-1).numpy()


def ground_truth_steps(body, data: Path, split: str) -> dict[str, float]:
    """The p99 (and p50, max) over every frame step of the split's full-rate takes."""
    from model_export.dataset import load_split
    from service.body.rotations import rot6d_to_matrix

    key, full = load_split(data, split), load_split(data, split, full=True)
    lengths = full["length"] if "length" in full else np.full(len(full["rot6d"]), full["rot6d"].shape[1])
    degs, cms = [], []
    with torch.no_grad():
        for i in range(len(lengths)):
            n = int(lengths[i])
            rot = rot6d_to_matrix(torch.as_tensor(full["rot6d"][i, :n]))
            degs.append(step_degrees(rot))
            rest = body.rest(torch.as_tensor(key["shape"][i]))
            world = body.forward_kinematics(rest, rot[None], torch.as_tensor(full["root_transl"][i, :n])[None])[0]
            cms.append(step_cm(world))
    d, c = np.concatenate(degs), np.concatenate(cms)
    return {"p99_deg": float(np.percentile(d, 99)), "p50_deg": float(np.percentile(d, 50)), "max_deg": float(d.max()),
            "p99_cm": float(np.percentile(c, 99)), "p50_cm": float(np.percentile(c, 50)), "max_cm": float(c.max()),
            "frame_steps": int(len(d)), "takes": int(len(lengths))}


def chain_plan(key: dict, meta: dict, limit: int, seed: int, place: bool = False) -> list[dict]:
    """Chains over the split: base take, segment intents (the take's first), hands."""
    from service.vocabulary import PAIRS

    n = len(key["intent"])
    base = np.unique(np.linspace(0, n - 1, min(limit, n)).round().astype(int)) if limit < n else np.arange(n)
    base = np.resize(base, limit)  # more chains than takes: the takes again, with other intents
    out = []
    for c, i in enumerate(base.tolist()):
        rng = np.random.default_rng([seed, c, 0xC4A1])
        obj = meta["objects"][int(key["object"][i])]
        first = meta["intents"][int(key["intent"][i])]
        both = bool((np.asarray(key["contact"][i, 0]) > 0.5).all())
        choices = [p for p, o in PAIRS if o == obj and not (both and p == "offhand")]
        intents = [first]
        for _ in range(SEGMENTS_PER_CHAIN[c % len(SEGMENTS_PER_CHAIN)] - 1):
            options = [p for p in choices if p != intents[-1]] or choices
            intents.append(options[int(rng.integers(len(options)))])
        out.append({"chain": c, "take": i, "object": obj, "intents": intents + (["place"] if place else [])})
    return out


def run_chain(synth, ctx, plan: dict, keyframes: int, fps: float, seed: int, body, landmarks) -> dict:
    """One chain: generated (placement fallback as `imos evaluate`), each segment checked, each join measured."""
    from model_export.evaluate import (
        motion_take,
        placements,
        request_fields,
        request_seed,
    )
    from model_export.validate import take_semantic_ok
    from service.body.rotations import rot6d_to_matrix
    from service.objects import get_object
    from service.runtime import MotionRequest, RequestError, UnreachableError
    from service.runtime.chain import Segment, generate_chain

    fields = request_fields(ctx, plan["take"])
    fields["fps"] = fps
    segments = [Segment(i, keyframes) for i in plan["intents"]]
    t0 = time.perf_counter()
    for position in placements(fields["object_position"]):
        try:
            req = MotionRequest(**{**fields, "object_position": position}, seed=request_seed(seed, plan["chain"], 0))
            res = generate_chain(synth, req, segments)
            break
        except UnreachableError:
            continue
        except RequestError as e:  # a chain the service refuses (reported, not measured)
            return {**plan, "served": False, "error": str(e)}
    else:
        return {**plan, "served": False, "error": "no placement within reach"}
    seconds = time.perf_counter() - t0
    take = motion_take(res.motions[0])
    obj = get_object(plan["object"])
    shape = ctx.key["shape"][plan["take"]]
    with torch.no_grad():
        rot = rot6d_to_matrix(torch.as_tensor(take["rot6d"]))
        rest = body.rest(torch.as_tensor(shape))
        world = body.forward_kinematics(rest, rot[None], torch.as_tensor(take["root_transl"])[None])[0]
    from service.body.skeleton import JOINT_NAMES

    per_joint = joint_steps(rot)  # (F-1, J)
    deg, cm = per_joint.max(-1), step_cm(world)
    seg_out, joins, place = [], [], None
    for r in res.segments:
        last = min(int(np.ceil(r["end_s"] * fps - 1e-6)), len(deg))  # the frame at (or just after) its end
        j = r["frame_start"]  # the first frame at or after the join: the steps into and out of it
        around = slice(max(j - 1, 0), min(j + 1, len(deg)))
        join = {"deg": float(deg[around].max()), "cm": float(cm[around].max()),
                "joint": JOINT_NAMES[int(per_joint[around].max(0).argmax())]}  # the joint that turned most
        if r["intent"] == "place":  # not a trained intent: its join and its own steps, apart
            place = {"join": join, "max_step_deg": float(deg[j:].max()), "max_step_cm": float(cm[j:].max()),
                     "end_held": bool(take["contact"][-1].any()), "end_height_m": float(take["obj_transl"][-1, 1])}
            continue
        part = {k: v[r["frame_start"]:last + 1] for k, v in take.items()}
        ok = take_semantic_ok(body, landmarks, part, shape, obj, r["intent"])
        seg_out.append({"intent": r["intent"], "semantic_ok": bool(ok), "frames": [r["frame_start"], last]})
        if r["index"]:
            joins.append(join)
    inner = np.ones(len(deg), bool)
    for r in res.segments[1:]:
        inner[max(r["frame_start"] - 1, 0):r["frame_start"] + 1] = False
        if r["intent"] == "place":
            inner[r["frame_start"]:] = False
    return {**plan, "served": True, "segments": seg_out, "joins": joins, "seconds": round(seconds, 2),
            "inner_p99_deg": float(np.percentile(deg[inner], 99)), "flags": res.motions[0].flags,
            **({"place": place} if place else {}), "table_height_m": float(take["obj_transl"][0, 1])}


class _Ctx:
    """What `model_export.evaluate.request_fields` reads."""

    def __init__(self, key: dict, meta: dict, fps: float) -> None:
        self.key, self.meta, self.fps = key, meta, fps


def summarise(results: list[dict], gt: dict) -> dict:
    served = [r for r in results if r["served"]]
    segs = [s for r in served for s in r["segments"]]
    later = [s for r in served for s in r["segments"][1:]]
    joins = [j for r in served for j in r["joins"]]
    by_len = {}
    for n in SEGMENTS_PER_CHAIN:
        rs = [r for r in served if len(r["segments"]) == n]
        if rs:
            by_len[str(n)] = {"chains": len(rs), "segment_ok_frac": _mean(s["semantic_ok"] for r in rs for s in r["segments"]),
                              "chain_all_ok_frac": _mean(all(s["semantic_ok"] for s in r["segments"]) for r in rs)}
    per_intent: dict[str, list[bool]] = {}
    for s in segs:
        per_intent.setdefault(s["intent"], []).append(s["semantic_ok"])
    deg = np.array([j["deg"] for j in joins]) if joins else np.zeros(0)
    cm = np.array([j["cm"] for j in joins]) if joins else np.zeros(0)
    return {
        "chains": len(results), "served": len(served), "segments": len(segs),
        "segment_semantic_ok_frac": _mean(s["semantic_ok"] for s in segs),
        "first_segment_ok_frac": _mean(r["segments"][0]["semantic_ok"] for r in served),
        "continued_segment_ok_frac": _mean(s["semantic_ok"] for s in later),
        "chain_all_ok_frac": _mean(all(s["semantic_ok"] for s in r["segments"]) for r in served),
        "by_length": by_len,
        "per_intent": {k: {"segments": len(v), "ok_frac": _mean(v)} for k, v in sorted(per_intent.items())},
        "joins": len(joins),
        "join_step_deg": _quantiles(deg), "join_step_cm": _quantiles(cm),
        "joins_over_gt_p99_deg": int((deg > gt["p99_deg"]).sum()), "joins_over_gt_p99_cm": int((cm > gt["p99_cm"]).sum()),
        "joins_over": [{"chain": r["chain"], "intents": r["intents"][n:n + 2], **j} for r in served
                       for n, j in enumerate(r["joins"]) if j["deg"] > gt["p99_deg"]],  # which, to look at
        "failed_segments": [{"chain": r["chain"], "intents": r["intents"], "segment": n} for r in served
                            for n, seg in enumerate(r["segments"]) if not seg["semantic_ok"]],
        "generated_inner_step_p99_deg": _mean(r["inner_p99_deg"] for r in served),
        "gt": gt, "seconds_per_chain": _mean(r["seconds"] for r in served),
        **_place_summary(served, gt),
    }


def _place_summary(served: list[dict], gt: dict) -> dict:
    places = [r for r in served if r.get("place")]
    if not places:
        return {}
    deg = np.array([r["place"]["join"]["deg"] for r in places])
    inner = np.array([r["place"]["max_step_deg"] for r in places])
    return {"place": {"chains": len(places), "join_step_deg": _quantiles(deg),
                      "joins_over_gt_p99_deg": int((deg > gt["p99_deg"]).sum()),
                      "max_step_deg": _quantiles(inner), "steps_over_gt_p99": int((inner > gt["p99_deg"]).sum()),
                      "released_on_the_table": _mean((not r["place"]["end_held"]) and
                                                     abs(r["place"]["end_height_m"] - r["table_height_m"]) < 0.01
                                                     for r in places)}}


def _mean(values) -> float:
    v = [float(x) for x in values]
    return float(np.mean(v)) if v else float("nan")


def _quantiles(a: np.ndarray) -> dict:
    if not len(a):
        return {}
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def markdown(summary: dict, args: dict) -> str:
    """The "Chains" section of docs/eval/README.md."""
    s, gt = summary, summary["gt"]
    lines = [SECTION, "",
             f"`{args['command']}` (model_export/evaluate_chains.py), {s['served']} of {s['chains']} chains served, "
             f"{s['segments']} segments, {s['joins']} joins; the test subject's conditions (shape, object, hands, "
             f"placement of a test take, its intent first), then 1-3 more intents of the object; "
             f"{args['keyframes']} keyframes per segment, {args['fps']:g} fps, one sample per chain. "
             + (f"The model was trained on data with {args['chained_fraction']:.0%} chained takes (`imos data synth "
                f"--chained-fraction`): later segments start mid-hold, as those takes do."
                if args.get("chained_fraction") else
                "The model was not trained on chained takes: later segments start mid-hold, out of its training "
                "distribution (frames before a take's frame 0 were always its grasp)."), "",
             "| measure | value |", "|---|---|",
             f"| segments passing their semantic check | {s['segment_semantic_ok_frac']:.2f} |",
             f"| first segments (from the grasp) | {s['first_segment_ok_frac']:.2f} |",
             f"| continued segments (from the previous one) | {s['continued_segment_ok_frac']:.2f} |",
             f"| chains with every segment passing | {s['chain_all_ok_frac']:.2f} |"]
    for n, v in s["by_length"].items():
        lines.append(f"| {n}-segment chains ({v['chains']}): segments / whole chains passing | "
                     f"{v['segment_ok_frac']:.2f} / {v['chain_all_ok_frac']:.2f} |")
    jd, jc = s["join_step_deg"], s["join_step_cm"]
    if jd:
        lines += [f"| largest joint step at a join, p50 / p99 / max | {jd['p50']:.1f} / {jd['p99']:.1f} / "
                  f"{jd['max']:.1f} deg |",
                  f"| ground truth's p99 step at {args['fps']:g} fps (test split, {gt['frame_steps']} frame steps) | "
                  f"{gt['p99_deg']:.1f} deg |",
                  f"| joins over the ground truth's p99 step | {s['joins_over_gt_p99_deg']} of {s['joins']}"
                  + "".join(f"; {' -> '.join(j['intents'])} ({j['joint']}, {j['deg']:.1f} deg)"
                            for j in s.get("joins_over", [])) + " |",
                  f"| largest joint displacement at a join, p50 / p99 / max | {jc['p50']:.2f} / {jc['p99']:.2f} / "
                  f"{jc['max']:.2f} cm (ground truth p99 {gt['p99_cm']:.2f} cm; over it: "
                  f"{s['joins_over_gt_p99_cm']}) |",
                  f"| generated steps inside segments, p99 (mean over chains) | "
                  f"{s['generated_inner_step_p99_deg']:.1f} deg |"]
    if s.get("place"):
        pl = s["place"]
        lines += ["", f"With `--place` ({pl['chains']} chains closed by `place`, the object put back on the table by "
                  "the runtime's grasp and a blend, not a trained intent; not in the figures above): largest joint step "
                  f"at its join p99 {pl['join_step_deg']['p99']:.1f} deg, max {pl['join_step_deg']['max']:.1f} "
                  f"({pl['joins_over_gt_p99_deg']} over the ground truth's p99); largest step inside it p99 "
                  f"{pl['max_step_deg']['p99']:.1f} deg ({pl['steps_over_gt_p99']} chains over); released standing on "
                  f"the table it started on (within 1 cm of its height): {pl['released_on_the_table']:.2f}."]
    lines += ["", "Per intent (all segments):", "", "| intent | segments | semantic ok |", "|---|---|---|"]
    lines += [f"| {k} | {v['segments']} | {v['ok_frac']:.2f} |" for k, v in s["per_intent"].items()]
    lines += ["", f"{s['seconds_per_chain']:.1f} s per chain (wall, on a shared machine). Figures: "
              f"`results_chains.json` beside this file when written with `--docs`.", ""]
    return "\n".join(lines)


def write_section(path: Path, text: str) -> None:
    """Replace the file's "Chains" section (from its heading to the end) or append it."""
    old = path.read_text(encoding="utf-8") if path.is_file() else ""
    head = old.split(f"\n{SECTION}\n", 1)[0].rstrip("\n") if f"\n{SECTION}\n" in old else old.rstrip("\n")
    path.write_text((head + "\n\n" if head else "") + text, encoding="utf-8")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, type=Path, help="the model bundle")
    p.add_argument("--data", required=True, type=Path, help="dataset folder (meta.json, splits, *_full.npz)")
    p.add_argument("--split", default="test")
    p.add_argument("--limit", type=int, default=60, help="chains (2, 3 and 4 segments in turn)")
    p.add_argument("--keyframes", type=int, default=None, help="keyframes per segment (default: the data's)")
    p.add_argument("--fps", type=float, default=None, help="output rate (default: the dataset's full rate)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="the JSON results (default: standard output only)")
    p.add_argument("--docs", type=Path, default=None, help="write the Chains section of this markdown file "
                   "(docs/eval/README.md) and results_chains.json beside it")
    p.add_argument("--place", action="store_true", help="close every chain with the place segment")
    p.add_argument("--progress", action="store_true", help="a JSON line per chain on standard error")


def run(args: argparse.Namespace) -> int:
    import sys

    from model_export.dataset import load_meta, load_split
    from service.body import load_body_model
    from service.body.landmarks import compute_landmarks
    from service.runtime import Synthesizer

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    meta = load_meta(args.data)
    key = load_split(args.data, args.split)
    fps = float(args.fps or meta.get("full_fps", 30.0))
    keyframes = int(args.keyframes or key["rot6d"].shape[1])
    body = load_body_model(meta.get("body_model"), progress=False)
    landmarks = compute_landmarks(body)
    synth = Synthesizer(args.model, body, landmarks)
    gt = ground_truth_steps(body, args.data, args.split)
    ctx = _Ctx(key, meta, fps)
    results = []
    for plan in chain_plan(key, meta, args.limit, args.seed, args.place):
        r = run_chain(synth, ctx, plan, keyframes, fps, args.seed, body, landmarks)
        results.append(r)
        if args.progress:
            print(json.dumps({k: r.get(k) for k in ("chain", "intents", "segments", "joins")}), file=sys.stderr,
                  flush=True)
    summary = summarise(results, gt)
    command = (f"imos evaluate-chains --model {args.model} --data {args.data} --split {args.split} "
               f"--limit {args.limit} --seed {args.seed}" + (" --place" if args.place else ""))
    chained = synth.manifest.get("training", {}).get("data_source", {}).get("chained_fraction", 0.0)
    doc = {"command": command, "model": synth.name, "version": synth.version, "keyframes": keyframes, "fps": fps,
           "chained_fraction": chained,
           "summary": summary, "chains": results, "wall_s": round(time.perf_counter() - t0, 1),
           "load_average": list(os.getloadavg())}
    text = json.dumps(doc, indent=1)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text, encoding="utf-8")
    if args.docs:
        write_section(args.docs, markdown(summary, doc))
        (args.docs.parent / "results_chains.json").write_text(text, encoding="utf-8")
    print(json.dumps({"summary": {k: v for k, v in summary.items() if k not in ("per_intent", "chains")},
                      "wall_s": doc["wall_s"]}))
    return 0
