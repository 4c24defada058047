"""Tuning the free-text intents (service.intents) on paraphrase tables: per row (text, the
request's object, the intent it should resolve to) the resolver's answer, the best intent for the
object and the runner-up, the accuracy, and a sweep of thresholds.

    python -m model_export.intent_tuning tests/data/paraphrases_tuning*.json [--rows] [--sweep]

A row is right when the resolver answers its expected intent, or, for an unrelated text (intent
null), when it refuses (IntentUnresolved). Only the tuning tables (paraphrases_tuning.json to
paraphrases_tuning4.json, the last the held-back table of round 3) are for tuning; the held-back
table (tests/data/paraphrases_heldout4.json) is scored once, with the settings chosen here.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def load_table(path: Path) -> list[dict]:
    return json.loads(Path(path).read_text())["items"]


def resolved(resolver, text: str, obj: str | None) -> tuple[str | None, str]:
    """(the intent the resolver answers or None for a refusal, why it refused)."""
    from service.intents import IntentUnresolved

    try:
        return resolver.resolve(text, obj).intent, ""
    except IntentUnresolved as e:
        return None, e.reason or "below the threshold"


def score_rows(resolver, rows: list[dict]) -> list[dict]:
    """Each row with the resolver's answer ("got"), the best intent for its object, its
    similarity and the runner-up."""
    out = []
    for row in rows:
        scores = resolver.scores(row["text"], row.get("object"))
        order = np.argsort(-scores, kind="stable")
        got, why = resolved(resolver, row["text"], row.get("object"))
        out.append({**row, "got": got, "why": why, "best": resolver.intents[order[0]], "score": float(scores[order[0]]),
                    "second": resolver.intents[order[1]], "second_score": float(scores[order[1]])})
    return out


def correct(row: dict) -> bool:
    return row["got"] == row["intent"]


def accuracy(scored: list[dict]) -> float:
    return sum(correct(r) for r in scored) / len(scored)


def sweep(resolver, rows: list[dict], lo: float = 0.3, hi: float = 0.6, step: float = 0.01,
          setting: str = "threshold") -> list[tuple[float, float]]:
    """The accuracy at each value of one setting (threshold, dominance or named_weight; the
    resolver's other settings as they are)."""
    kept, out = getattr(resolver, setting), []
    try:
        for t in np.arange(lo, hi + 1e-9, step):
            setattr(resolver, setting, float(t))
            resolver._cache.clear()
            out.append((round(float(t), 2), accuracy(score_rows(resolver, rows))))
    finally:
        setattr(resolver, setting, kept)
        resolver._cache.clear()
    return out


def main(argv: list[str] | None = None) -> int:
    from service.config import get_settings
    from service.intents import DOMINANCE, NAMED_WEIGHT, IntentResolver, TextEncoder

    p = argparse.ArgumentParser(prog="python -m model_export.intent_tuning")
    p.add_argument("tables", type=Path, nargs="+")
    p.add_argument("--encoder", type=Path, default=None, help="text encoder folder (default: the shipped one)")
    p.add_argument("--threshold", type=float, default=None, help="default: IMOS_INTENT_MIN_SIMILARITY")
    p.add_argument("--dominance", type=float, default=DOMINANCE, help="refusal of another object's action")
    p.add_argument("--named-weight", type=float, default=NAMED_WEIGHT, help="a text naming the object: weight as said")
    p.add_argument("--rows", action="store_true", help="print every row")
    p.add_argument("--sweep", action="store_true",
                   help="the best threshold (0.30-0.60), dominance (0.05-0.50) and named weight (0-1) too, each alone")
    args = p.parse_args(argv)
    settings = get_settings()
    threshold = settings.intent_min_similarity if args.threshold is None else args.threshold
    resolver = IntentResolver(TextEncoder(args.encoder or settings.text_encoder_dir), threshold, args.dominance,
                              args.named_weight)
    tables = {Path(table).name: load_table(table) for table in args.tables}
    rows = [row for table in tables.values() for row in table]
    scored = score_rows(resolver, rows)
    if args.rows:
        for r in scored:
            mark = "ok " if correct(r) else "BAD"
            print(f"{mark} {r['text']!r:45} {r.get('object')!s:13} want {r['intent']!s:12} got {r['got']!s:12} "
                  f"best {r['best']} {r['score']:.3f} (then {r['second']} {r['second_score']:.3f}) {r['why']}")
    out = {"rows": len(scored), "threshold": threshold, "dominance": args.dominance, "named_weight": args.named_weight,
           "accuracy": round(accuracy(scored), 4), "right": sum(map(correct, scored))}
    if len(tables) > 1:
        start, out["tables"] = 0, {}
        for name, table in tables.items():
            part = scored[start:start + len(table)]
            out["tables"][name] = f"{sum(map(correct, part))}/{len(part)}"
            start += len(table)
    if args.sweep:
        for setting, lo, hi, step in (("threshold", 0.3, 0.6, 0.01), ("dominance", 0.05, 0.5, 0.05),
                                      ("named_weight", 0.0, 1.0, 0.1)):
            best = max(sweep(resolver, rows, lo, hi, step, setting), key=lambda x: x[1])  # the lowest of the best
            out.update({f"best_{setting}": best[0], f"best_{setting}_accuracy": round(best[1], 4)})
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
