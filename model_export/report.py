"""The evaluation report: `README.md` (tables, goals, protocol), `results.json` (every number) and
PNG plots, from the dict that `model_export.evaluate.evaluate` builds."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

ROW_LABELS = {"gt": "ground truth", "ours": "IMoS (this model)", "random-text": "ablation: random text",
              "no-attention": "ablation: no attention", "no-decoupling": "ablation: no decoupling",
              "nn-retrieval": "baseline: NN retrieval", "intent-mean": "baseline: per-intent mean"}
METRIC_LABELS = {"mpjpe": "MPJPE (mm) ↓", "mpjpe_frame1": "keyframe-1 MPJPE (mm) ↓",
                 "sample_spread_mm": "sample spread (mm)", "ave": "AVE (m²) ↓", "fid": "FID ↓", "accuracy": "accuracy ↑",
                 "diversity": "diversity →", "multimodality": "multimodality →", "contact": "contact ↑",
                 "penetration_p95_mm": "penetration p95 (mm) ↓", "skating_ratio": "skating ratio ↓",
                 "jitter": "jitter (m/s²) ↓", "drift_cm": "object-hand drift (cm) ↓",
                 "semantic_ok_frac": "semantic ok ↑"}
TABLE_METRICS = (("mpjpe", 1), ("mpjpe_frame1", 1), ("ave", 4), ("fid", 2), ("accuracy", 3), ("diversity", 2),
                 ("multimodality", 2), ("sample_spread_mm", 1))
PHYS_METRICS = (("contact", 3), ("penetration_p95_mm", 2), ("skating_ratio", 3), ("jitter", 2), ("drift_cm", 2),
                ("semantic_ok_frac", 3))
SET_TITLES = {"test_subject": "Held-out test subject (pairs seen in training)",
              "heldout_pairs": "Held-out intent-object pairs (never in training)"}
LOWER = ("mpjpe", "ave", "fid")


def _clean(x):
    """JSON-safe: numpy to Python, nan/inf to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    return x


def _fmt(v: dict | None, digits: int) -> str:
    if not v or v.get("mean") is None or not math.isfinite(v["mean"]):
        return "–"
    ci = v.get("ci95", v.get("sd"))  # seed means carry an sd across seeds
    ci_s = f" ± {ci:.{digits}f}" if ci is not None and math.isfinite(ci) else ""
    return f"{v['mean']:.{digits}f}{ci_s}"


def _table(rows: dict, metrics) -> list[str]:
    head = "| row | " + " | ".join(METRIC_LABELS[m] for m, _ in metrics) + " |"
    out = [head, "|" + "---|" * (len(metrics) + 1)]
    for row, vals in rows.items():
        out.append(f"| {ROW_LABELS.get(row, row)} | " + " | ".join(_fmt(vals.get(m), d) for m, d in metrics) + " |")
    return out


ABLATIONS = ("random-text", "no-attention", "no-decoupling")


def goals(rows: dict, heldout: bool = False) -> list[dict]:
    """The model's targets (issue 13's "done when"), each with the numbers it was judged on and
    whether it holds. On the held-out pairs only the semantic rate is a target."""
    out = []
    if not rows.get("ours"):
        return out
    m = lambda row, k: (rows.get(row, {}).get(k) or {}).get("mean")  # noqa: E731

    def goal(name: str, ok: bool, detail: str) -> None:
        out.append({"goal": name, "ok": bool(ok), "detail": detail})

    def compare(name: str, a, b, op: str, factor: float = 1.0) -> None:
        if a is not None and b is not None:
            ok = a >= factor * b if op == ">=" else a <= factor * b
            goal(name, ok, f"{a:.3f} vs {factor * b:.3f}")

    sem = m("ours", "semantic_ok_frac")
    if heldout:
        compare("semantic ok >= 0.90", sem, 1.0, ">=", 0.90)
        return out
    compare("semantic ok >= 0.95", sem, 1.0, ">=", 0.95)
    by_intent = rows["ours"].get("semantic_by_intent") or {}
    low = {w: v for w, v in by_intent.items() if v < 0.80}
    if by_intent:
        goal("semantic ok >= 0.80 for every intent", not low,
             ", ".join(f"{w} {v:.2f}" for w, v in sorted(low.items())) or f"lowest {min(by_intent.values()):.2f}")
    compare("accuracy >= 0.90 x ground truth's", m("ours", "accuracy"), m("gt", "accuracy"), ">=", 0.90)
    compare("accuracy >= 0.95 x NN retrieval's", m("ours", "accuracy"), m("nn-retrieval", "accuracy"), ">=", 0.95)
    compare("FID <= 2 x NN retrieval's", m("ours", "fid"), m("nn-retrieval", "fid"), "<=", 2.0)
    for who in ("ours", "ours-seeds"):
        for k in ("mpjpe", "fid", "accuracy"):
            for ab in ABLATIONS:
                a, b = m(who, k), m(ab, k)
                if a is not None and b is not None:
                    compare(f"{who} beats {ab} (seed mean) on {k}", a, b, "<=" if k in LOWER else ">=")
    compare("offhand changes hands in >= 90 %", m("ours", "offhand_switch"), 1.0, ">=", 0.90)
    for k, op, th in (("contact", ">=", 0.95), ("penetration_p95_mm", "<=", 5.0), ("drift_cm", "<=", 2.0),
                      ("skating_ratio", "<=", 0.05), ("mpjpe_frame1", "<=", 8.0)):
        compare(f"{k} {op} {th:g}", m("ours", k), th, op)
    compare("jitter <= 1.5 x ground truth's", m("ours", "jitter"), m("gt", "jitter"), "<=", 1.5)
    for k, tol in (("diversity", 0.10), ("multimodality", 0.25)):
        a, g = m("ours", k), m("gt", k)
        if a is not None and g:
            goal(f"{k} within {100 * tol:.0f} % of the ground truth's", abs(a - g) <= tol * abs(g),
                 f"{a:.3f} vs {g:.3f} ({100 * (a - g) / g:+.1f} %)")
    return out


# ---- plots ---------------------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


COLORS = {"gt": "#444444", "ours": "#1f77b4", "random-text": "#9ecae1", "no-attention": "#6baed6",
          "no-decoupling": "#3182bd", "nn-retrieval": "#ff7f0e", "intent-mean": "#fdae6b"}


def plot_metrics(table: dict, path: Path, title: str) -> None:
    plt = _plt()
    rows = list(table["rows"])
    metrics = [m for m in METRIC_LABELS if any((table["rows"][r].get(m) or {}).get("mean") is not None for r in rows)]
    cols = 4
    nrows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4 * cols, 3 * nrows), squeeze=False)
    for ax, m in zip(axes.flat, metrics):
        means = [(table["rows"][r].get(m) or {}).get("mean") for r in rows]
        cis = [(table["rows"][r].get(m) or {}).get("ci95") or 0.0 for r in rows]
        x = np.arange(len(rows))
        vals = [v if v is not None and math.isfinite(v) else 0.0 for v in means]
        ax.bar(x, vals, yerr=cis, color=[COLORS.get(r, "#999999") for r in rows], capsize=3)
        ax.set_xticks(x, rows, rotation=45, ha="right", fontsize=7)
        ax.set_title(METRIC_LABELS[m], fontsize=9)
        if "gt" in rows and m in ("accuracy", "diversity", "multimodality") and means[rows.index("gt")] is not None:
            ax.axhline(means[rows.index("gt")], color="k", lw=0.8, ls="--")
    for ax in list(axes.flat)[len(metrics):]:
        ax.axis("off")
    fig.suptitle(f"{title}: mean and 95% interval", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_per_intent(table: dict, path: Path, title: str) -> None:
    plt = _plt()
    acc = table["per_intent_accuracy"]
    rows = [r for r in ("gt", "ours", "nn-retrieval", "intent-mean") if r in acc]
    intents = sorted({w for r in rows for w in acc[r]})
    if not intents:
        return
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(intents) + 2), 3.6))
    width = 0.8 / max(1, len(rows))
    x = np.arange(len(intents))
    for k, r in enumerate(rows):
        ax.bar(x + k * width - 0.4 + width / 2, [acc[r].get(w, np.nan) for w in intents], width, label=r,
               color=COLORS.get(r, "#999999"))
    ax.set_xticks(x, intents, rotation=60, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("recognition accuracy")
    ax.set_title(f"{title}: per-intent accuracy", fontsize=10)
    ax.legend(fontsize=7, ncol=len(rows))
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_hand_mouth(table: dict, path: Path, title: str, fps: float, objects: list[str]) -> bool:
    traj = table.get("hand_mouth") or []
    if not traj:
        return False
    plt = _plt()
    fig, axes = plt.subplots(1, len(traj), figsize=(max(7.0, 4 * len(traj)), 3.4), squeeze=False)
    for ax, t in zip(axes.flat, traj):
        for row, samples in t["rows"].items():
            for s, d in enumerate(samples):
                ax.plot(np.arange(len(d)) / fps, d, color=COLORS.get(row, "#999999"), lw=2.0 if row == "gt" else 1.0,
                        ls={"nn-retrieval": "--", "intent-mean": "-."}.get(row, "-"), alpha=1.0 if s == 0 else 0.5,
                        label=row if s == 0 else None)
        ax.axhline(0.12, color="k", lw=0.6, ls=":")
        obj = objects[t["object"]] if 0 <= t["object"] < len(objects) else t["object"]
        ax.set_title(f"{t['intent']} {obj} (#{t['index']})", fontsize=9)
        ax.set_xlabel("s")
        ax.set_ylabel("hand to mouth (m)")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{title}: hand-to-mouth distance (closest palm; dotted: 12 cm)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


# ---- the report ----------------------------------------------------------------------------------


def write_report(report: dict, out: Path) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    report = _clean(report)
    report["goals"] = {name: goals(t["rows"], heldout=name == "heldout_pairs") for name, t in report["sets"].items()}
    report["written"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    (out / "results.json").write_text(json.dumps(report, indent=1) + "\n")
    cfg, data, timings = report["config"], report["data"], report["timings"]
    objects = []
    try:
        from model_export.dataset import load_meta

        objects = load_meta(Path(data["path"]))["objects"]
    except Exception:  # the report can be rebuilt without the data
        pass
    lines = ["# Evaluation", "",
             "Generated by `imos evaluate` (model_export/evaluate.py); every number is in "
             "[results.json](results.json) as `rows.<row>.<metric>` = `{mean, ci95}` (held-out test subject) "
             "and `sets.<set>.rows...`.", ""]
    warn = []
    for row, b in report["bundles"].items():
        if "PLACEHOLDER" in (b.get("description") or "").upper():
            warn.append(f"the `{row}` bundle is a placeholder ({b['description']}): these numbers do not describe "
                        "the trained model")
    if cfg.get("limit"):
        warn.append(f"only the first {cfg['sequences']} of {cfg['split_sequences']} {cfg['split']} sequences were "
                    "evaluated (`--limit`)")
    evaluated = {r.partition("@")[0] for r in cfg["rows"]}  # a run's seeds (RUN@seedS) evaluate RUN
    missing = [r for r in ("ours", "random-text", "no-attention", "no-decoupling") if r not in evaluated]
    if missing:
        warn.append("rows not evaluated (no bundle given): " + ", ".join(missing))
    single = sorted(r.partition("@")[0] for r in cfg["rows"] if r.endswith("@seed0")
                    and sum(x.startswith(r.partition("@")[0] + "@") for x in cfg["rows"]) == 1)
    if single:
        warn.append("one seed only (its seed-mean row has no spread): " + ", ".join(single))
    if warn:
        lines += ["**Caveats.** " + " ".join(f"({k + 1}) {w}." for k, w in enumerate(warn)), ""]
    lines += [f"Data `{data['path']}` ({data['id']}, split `{cfg['split']}`), {cfg['repeats']} repeats, physical "
              f"measures on {cfg['physical_repeats']} of them, contact and penetration on 1 frame in "
              f"{cfg['frame_step']} at {cfg['fps']:g} fps. Classifier: "
              f"{report['classifier'].get('n_train', '?')} train takes, val accuracy "
              f"{report['classifier'].get('best_val_accuracy', float('nan')):.3f}.", ""]
    for name, t in report["sets"].items():
        title = SET_TITLES.get(name, name)
        ex = t.get("excluded_unservable") or []
        ex_s = (f" {len(ex)} more excluded from every row: the service refused every placement tried for "
                f"them (sequences {', '.join(map(str, ex))}; the reasons are in results.json)." if ex else "")
        lines += [f"## {title}", "", f"{t['n_sequences']} sequences.{ex_s}", "",
                  "### The paper's metrics (Table 2)", ""]
        lines += _table(t["rows"], TABLE_METRICS) + [""]
        lines += ["### Physical plausibility and semantic checks", ""]
        lines += _table(t["rows"], PHYS_METRICS) + [""]
        g = report["goals"].get(name) or []
        if g:
            lines += ["### Goals", "", "| goal | holds | numbers |", "|---|---|---|"]
            lines += [f"| {x['goal']} | {'yes' if x['ok'] else '**no**'} | {x['detail']} |" for x in g] + [""]
        sem = t.get("semantic_per_intent") or {}
        if sem:
            rows = list(sem)
            intents = sorted({w for r in rows for w in sem[r]})
            lines += ["### Semantic checks per intent (fraction of motions that do their intent)", "",
                      "| intent | " + " | ".join(rows) + " |", "|" + "---|" * (len(rows) + 1)]
            for w in intents:
                cells = (f"{sem[r][w]:.2f}" if w in sem[r] else "–" for r in rows)
                lines.append(f"| {w} | " + " | ".join(cells) + " |")
            lines.append("")
        flags = {r: f for r, f in (t.get("flags") or {}).items() if f}
        if flags:
            lines += ["Runtime flags (sequences): " + "; ".join(
                f"{r}: " + ", ".join(f"{k} {v}" for k, v in sorted(f.items())) for r, f in flags.items()), ""]
        plot_metrics(t, out / f"metrics_{name}.png", title)
        plot_per_intent(t, out / f"per_intent_accuracy_{name}.png", title)
        lines += [f"![metrics](metrics_{name}.png)", "",
                  f"![per-intent accuracy](per_intent_accuracy_{name}.png)", ""]
        if plot_hand_mouth(t, out / f"hand_mouth_{name}.png", title, cfg["fps"], objects):
            lines += [f"![hand to mouth](hand_mouth_{name}.png)", ""]
    lines += ["## Protocol", "",
              "- **Pipeline.** Every generated motion is a `service.runtime.Synthesizer` request (grasp initialiser, "
              "the bundle's networks through onnxruntime, the object optimizer, interpolation to the full rate) "
              "conditioned on the test sequence's body shape, intent, object, grasping hand(s) and grasp placement "
              "(the object's frame-0 position in the data, in the character frame the service takes). Where the "
              "service refuses the data's placement as out of reach (the data generator keeps grasps that miss by a "
              "few cm), "
              "the nearest served placement is used "
              "(flag `placement_moved`: moved toward the character in 2.5 cm steps, up to 20 cm; "
              "`placement_default`: the service's default placement).",
              "- **Sets.** *Held-out test subject*: the test subject's sequences of pairs that training subjects "
              "also perform. *Held-out pairs*: the pairs only the test subject performs (few sequences: FID over so "
              "few motions is dominated by the covariance estimate; read it as indicative).",
              "- **Repeats.** Generated rows: repeat r is sample r of every sequence (the same seeds for every "
              "model). The ground truth and the two baselines are deterministic: their repeats are bootstrap "
              "resamples of the sequences. Diversity and multimodality are computed on the whole set, pairs drawn "
              "with the repeat's seed. Intervals: mean ± t(0.975, R-1)·s/√R over the repeats.",
              "- **Joint metrics** on the keyframes (15 at 8 fps) of the 23 non-finger joints in the character frame. "
              "MPJPE: mean joint distance to the ground truth. AVE: mean over joints of ‖σ²_gt − σ²‖ "
              "(variance over "
              "time of each coordinate).",
              "- **Recognition classifier** (`imos train-classifier`): a 2-layer GRU on those joint positions (root "
              "at the grasp frame's floor origin), trained on the train split, best epoch on val; its 64-d "
              "penultimate features give FID (set of generated vs set of real motions of the same sequences), "
              f"diversity ({cfg['diversity_pairs']} random pairs) and multimodality ({cfg['multimodality_pairs']} "
              "random same-intent pairs per intent, averaged over intents).",
              "- **Physical measures** on the full-rate motion: contact = fraction of held frames whose closest hand "
              "vertex is within 1 cm of the object surface; penetration = 95th percentile over held frames of the "
              "deepest hand vertex inside the object (both from `imos data check`'s measurer); skating ratio = "
              "foot-frames with the foot's lowest sole point below 5 cm moving faster than 0.5 m/s horizontally, "
              "over the foot-frames below 5 cm; jitter = mean joint acceleration; drift = per motion the largest "
              "slip of a holding hand's palm centre in the object's frame since the hold began, averaged; "
              "semantic ok = the per-intent check of `imos data check`.",
              "- **Baselines.** NN retrieval: the nearest train take of the same intent and object (same intent for "
              "held-out pairs) by grasp placement and body shape, replayed on the test body. Per-intent mean: the "
              "per-frame mean of the intent's train takes grasping with the same hands. Both carry the object in "
              "the holding hand as the retrieved take does.", ""]
    per = timings.get("per_sequence") or {}
    lines += ["## Timings", "",
              f"Total {timings['total_wall_s']:.0f} s wall for {cfg['sequences']} sequences with {cfg['workers']} "
              f"worker(s) (classifier {timings['classifier_s']:.0f} s, sequences {timings['sequences_s']:.0f} s, "
              f"aggregation {timings['aggregate_s']:.0f} s); load average at the end "
              f"{', '.join(f'{v:.1f}' for v in (timings['machine'].get('load_average') or []))} on "
              f"{timings['machine']['cpus']} CPUs.", "",
              "| row | wall s / sequence | CPU s / sequence |", "|---|---|---|"]
    lines += [f"| {r} | {v['wall_s']:.2f} | {v['cpu_s']:.2f} |" for r, v in per.items()] + [""]
    est = timings.get("estimate_full_split")
    if est:
        cpu_total = sum(v["cpu_s"] for v in per.values()) * cfg["sequences"]
        ratio = timings["sequences_s"] * cfg["workers"] / max(1e-9, cpu_total)
        lines += [f"Estimate for all {est['sequences']} sequences of the split from these CPU times: "
                  f"{est['cpu_s'] / 60:.1f} CPU-minutes, {est['wall_s_idle'] / 60:.1f} minutes on idle cores with "
                  f"{cfg['workers']} worker(s) (wall time here was {ratio:.1f}x "
                  "the CPU time per worker: other work shared the cores).", ""]
    (out / "README.md").write_text("\n".join(lines) + "\n")
    return out
