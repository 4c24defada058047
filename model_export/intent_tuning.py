"""Tuning the free-text intents (service.intents) on a paraphrase table: per row the best intent
and its similarity, accuracy at a threshold, and a sweep of thresholds.

    python -m model_export.intent_tuning tests/data/paraphrases_tuning.json [--encoder DIR] [--rows]

A row is right when its expected intent is the best and reaches the threshold, or, for an
unrelated text (intent null), when nothing does. Only the tuning table is for tuning; the
held-back table is scored once, with the settings chosen here.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def load_table(path: Path) -> list[dict]:
    return json.loads(Path(path).read_text())["items"]


def score_rows(resolver, rows: list[dict]) -> list[dict]:
    """Each row with the best intent, its similarity and the runner-up."""
    out = []
    for row in rows:
        scores = resolver.scores(row["text"])
        order = np.argsort(-scores, kind="stable")
        out.append({**row, "best": resolver.intents[order[0]], "score": float(scores[order[0]]),
                    "second": resolver.intents[order[1]], "second_score": float(scores[order[1]])})
    return out


def correct(row: dict, threshold: float) -> bool:
    if row["intent"] is None:
        return row["score"] < threshold
    return row["best"] == row["intent"] and row["score"] >= threshold


def accuracy(scored: list[dict], threshold: float) -> float:
    return sum(correct(r, threshold) for r in scored) / len(scored)


def sweep(scored: list[dict], lo: float = 0.3, hi: float = 0.8, step: float = 0.01) -> list[tuple[float, float]]:
    return [(round(t, 2), accuracy(scored, t)) for t in np.arange(lo, hi + 1e-9, step)]


def main(argv: list[str] | None = None) -> int:
    from service.config import get_settings
    from service.intents import IntentResolver, TextEncoder

    p = argparse.ArgumentParser(prog="python -m model_export.intent_tuning")
    p.add_argument("table", type=Path)
    p.add_argument("--encoder", type=Path, default=None, help="text encoder folder (default: the shipped one)")
    p.add_argument("--threshold", type=float, default=None, help="default: IMOS_INTENT_MIN_SIMILARITY")
    p.add_argument("--rows", action="store_true", help="print every row")
    args = p.parse_args(argv)
    settings = get_settings()
    threshold = settings.intent_min_similarity if args.threshold is None else args.threshold
    resolver = IntentResolver(TextEncoder(args.encoder or settings.text_encoder_dir), threshold)
    scored = score_rows(resolver, load_table(args.table))
    if args.rows:
        for r in scored:
            mark = "ok " if correct(r, threshold) else "BAD"
            print(f"{mark} {r['text']!r:45} want {r['intent']!s:12} got {r['best']:12} {r['score']:.3f} "
                  f"(then {r['second']} {r['second_score']:.3f})")
    best = max(sweep(scored), key=lambda x: x[1])
    print(json.dumps({"rows": len(scored), "threshold": threshold, "accuracy": round(accuracy(scored, threshold), 4),
                      "best_threshold": best[0], "best_accuracy": round(best[1], 4)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
