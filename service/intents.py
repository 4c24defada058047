"""Intents in the user's own words: free text -> the nearest vocabulary intent, or a refusal.

    encoder = TextEncoder(settings.text_encoder_dir)   # onnxruntime + tokenizers, no torch, no train extra
    resolver = IntentResolver(encoder, threshold=settings.intent_min_similarity)
    resolver.resolve("take a sip", "mug")       # -> Resolution(intent="drink", similarity=0.71, ...)
    resolver.resolve("asdf", "mug")             # -> raises IntentUnresolved (the nearest intents and their scores)
    resolver.resolve("fly to the moon", "mug")  # -> raises IntentUnresolved (fly is the toy airplane's)

The encoder is the training text encoder (all-MiniLM-L6-v2, model_export.text_encoder) exported
once to ONNX with int8 weights (`imos export-text-encoder`, service/models/text_encoder/: graph,
tokenizer, manifest with checksums). The text is compared only with the intents that make sense
for the request's object (service.vocabulary.object_intents: the basic intents, which fit every
object, and the object's own GRAB use-actions; every intent for an uploaded object). Each intent is
embedded in several phrasings: the word as the model was trained on it (INTENT_PHRASES spelled out,
e.g. "take a picture"), the basic intents' descriptions and the verbs users say for them, and each
use-action's templates, verbs and description with that object (service.vocabulary.PAIR_PHRASES). A
text's score for an intent is its best cosine similarity with those phrasings (blended with the
object said "it" when the text names the object: NAMED_WEIGHT); the best intent is taken when its
score reaches the threshold (IMOS_INTENT_MIN_SIMILARITY), else the text is refused with the nearest
intents and their scores, never guessed; it is refused too when it reads as another object's action
far better (DOMINANCE). A vocabulary word is itself (no encoder call). The model is then conditioned
on the resolved intent's own embedding from the bundle. The phrasings and settings are tuned on
tests/data/paraphrases_tuning*.json (paraphrases_tuning4.json was round 3's held-back table); the
held-back table, paraphrases_heldout4.json, is scored once (model_export.intent_tuning).
"""

from __future__ import annotations

import json
import re
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from service.vocabulary import (
    BASIC_TEMPLATES,
    INTENT_PHRASES,
    INTENTS,
    OBJECTS,
    PAIR_PHRASES,
    USE_ACTIONS,
    object_intents,
    object_names,
)

CACHE_SIZE = 1024  # resolved texts kept (the encoder costs a few ms a text)
NEAREST = 3
# A text whose best phrasing is another object's use-action, this much above every intent of the
# request's object, asks for what the object is not used for: refused (chosen on
# tests/data/paraphrases_tuning*.json, where 0.3 cost no row; 0.1 and 0.2 cost 8 and 3 of 194
# action-with-its-objects pairs; on the four tuning tables of round 4, 0.15 to 0.4 score alike).
DOMINANCE = 0.3
# A text that names the request's object ("lift the frying pan") shares that noun with every
# phrasing of the object's use-actions ("cook with the frying pan": 0.79, against 0.49 for "lift
# the object up"). Its score is then NAMED_WEIGHT x the similarity as said plus the rest x the
# similarity with the object said "it" in the text and the phrasings ("lift it" against "cook with
# it", "lift it up"). Chosen on the three tuning tables: 212/219 against 205 without, at 0.40; on
# the four of round 4 (with its phrasings) 289/293 at 0.4, 285-287 at 0.3 and 0.5, 263 without.
NAMED_WEIGHT = 0.4
_DETERMINER = r"(?:the|a|an|this|that|my|his|her|your|their|our)"


class TextEncoderError(RuntimeError):
    """The shipped text encoder is missing or corrupt."""


class IntentUnresolved(ValueError):
    """No intent is near enough the text: `nearest` are [(intent, similarity)], best first."""

    def __init__(self, text: str, nearest: list[tuple[str, float]], threshold: float, reason: str = "") -> None:
        self.text, self.nearest, self.threshold, self.reason = text, nearest, threshold, reason
        near = ", ".join(f"{i} ({s:.2f})" for i, s in nearest) or "none"
        super().__init__(f"no intent is near enough {text[:64]!r} (a cosine similarity of at least {threshold:.2f} "
                         f"is needed); nearest: {near}" + (f"; {reason}" if reason else ""))


@dataclass(frozen=True)
class Resolution:
    text: str
    intent: str
    similarity: float
    exact: bool  # the text is a vocabulary word (no encoder call)
    nearest: tuple[tuple[str, float], ...] = field(default=())

    def as_dict(self) -> dict:
        return {"text": self.text, "intent": self.intent, "similarity": self.similarity,
                "method": "vocabulary" if self.exact else "encoder",
                "nearest": [{"intent": i, "similarity": s} for i, s in self.nearest]}


def read_manifest(folder: Path, verify: bool = True) -> dict:
    """The text encoder's manifest, its files checked against their sha256 (`verify`)."""
    from service.runtime.bundle import file_sha256, manifest_digest

    path = Path(folder) / "manifest.json"
    if not path.is_file():
        raise TextEncoderError(f"no text encoder at {folder} (export one with `imos export-text-encoder`)")
    manifest = json.loads(path.read_text())
    if manifest.get("manifest_sha256") != manifest_digest(manifest):
        raise TextEncoderError(f"text encoder {folder}: manifest.json was modified after export")
    for name, info in manifest["files"].items() if verify else ():
        file = Path(folder) / name
        if not file.is_file() or file_sha256(file) != info["sha256"]:
            raise TextEncoderError(f"text encoder {folder}: {name} is missing or corrupt (checksum mismatch)")
    return manifest


class TextEncoder:
    """Texts -> unit sentence embeddings (N, 384) float32, in onnxruntime."""

    def __init__(self, folder: Path, *, graph: str | None = None, verify: bool = True, threads: int = 1) -> None:
        import onnxruntime as ort
        from tokenizers import Tokenizer

        from service.runtime.bundle import session_options

        folder = Path(folder)
        if graph is None:
            self.manifest = read_manifest(folder, verify)
            graph, tokenizer, max_length = self.manifest["graph"], self.manifest["tokenizer"], self.manifest["max_length"]
        else:  # the exporter's parity check, before there is a manifest
            self.manifest, tokenizer, max_length = {}, "tokenizer.json", 64
        self.id = self.manifest.get("encoder", "")
        self._tok = Tokenizer.from_file(str(folder / tokenizer))
        self._tok.no_padding()
        self._tok.enable_truncation(max_length=int(max_length))
        self._session = ort.InferenceSession(str(folder / graph), session_options(threads),
                                             providers=["CPUExecutionProvider"])
        self._lock = threading.Lock()

    def encode(self, texts: list[str]) -> np.ndarray:
        encodings = self._tok.encode_batch(list(texts))
        width = max(len(e.ids) for e in encodings)
        feeds = {name: np.zeros((len(encodings), width), np.int64)
                 for name in ("input_ids", "attention_mask", "token_type_ids")}
        for row, e in enumerate(encodings):
            feeds["input_ids"][row, :len(e.ids)] = e.ids
            feeds["attention_mask"][row, :len(e.ids)] = e.attention_mask
            feeds["token_type_ids"][row, :len(e.ids)] = e.type_ids
        with self._lock:
            return np.asarray(self._session.run(["embedding"], feeds)[0], np.float32)


def intent_phrasings() -> list[tuple[str, str | None, str]]:
    """(intent, object, phrase): the word as trained (spelled out) and the basic intents'
    descriptions for any object (None), and each use-action's phrasings with each of its objects."""
    out = []
    for intent in INTENTS:
        out += [(intent, None, p) for p in (INTENT_PHRASES.get(intent, intent), *BASIC_TEMPLATES.get(intent, ()))]
    for (action, obj), phrases in PAIR_PHRASES.items():
        out += [(action, obj, p) for p in phrases]
    return out


def clean(text: str) -> str:
    return " ".join(str(text).split())


def without_object(text: str, obj: str | None) -> str:
    """The text with the object, where it names it after a determiner ("the frying pan", "my
    glasses"), said "it"; so "phone a friend" keeps its verb. As it was when it does not name it."""
    names = object_names(obj) if obj in OBJECTS else ()
    if not names:
        return text
    alternatives = "|".join(re.escape(n) for n in sorted(names, key=len, reverse=True))
    return re.sub(rf"\b{_DETERMINER}\s+(?:{alternatives})(?:e?s)?\b", "it", text, flags=re.IGNORECASE)


class IntentResolver:
    """Free text -> one of the intents that make sense for the request's object
    (service.vocabulary.object_intents: the basic intents and the object's own use-actions), compared
    with the phrasings for that object; a text that reads as another object's action, by `dominance`
    more than as any of these, is refused too ("fly to the moon" with a mug)."""

    def __init__(self, encoder: TextEncoder, threshold: float, dominance: float = DOMINANCE,
                 named_weight: float = NAMED_WEIGHT) -> None:
        self.encoder, self.threshold, self.dominance, self.intents = encoder, float(threshold), float(dominance), INTENTS
        self.named_weight = float(named_weight)
        rows = intent_phrasings()
        # Each phrasing also with its object said "it" (the basic intents': "the object" said "it").
        neutral = [without_object(p, o) if o else p.replace("the object", "it") for _, o, p in rows]
        # One phrase at a time, as a request's text is encoded: the int8 graph quantises its
        # activations per batch, so a phrase's embedding would depend on the batch it is in.
        embedded = {p: encoder.encode([p])[0] for p in dict.fromkeys([p for _, _, p in rows] + neutral)}
        self._phrases = np.stack([embedded[p] for _, _, p in rows])  # (P, 384), unit rows
        self._neutral = np.stack([embedded[p] for p in neutral])
        self._owner = np.array([INTENTS.index(i) for i, _, _ in rows])
        self._for = [o for _, o, _ in rows]
        self._masks: dict[str | None, tuple[np.ndarray, np.ndarray]] = {}
        self._cache: OrderedDict[tuple[str, str | None], Resolution | IntentUnresolved] = OrderedDict()
        self._lock = threading.Lock()

    def _object_masks(self, obj: str | None) -> tuple[np.ndarray, np.ndarray]:
        """(phrases of the intents fitting the object, with it; phrases of the other intents)."""
        key = obj if obj in OBJECTS else None
        if key not in self._masks:
            fits = np.isin(self._owner, [INTENTS.index(i) for i in object_intents(key)])
            said = np.array([o is None or key is None or o == key for o in self._for])
            self._masks[key] = (fits & said, ~fits)
        return self._masks[key]

    def _sims(self, text: str, obj: str | None) -> tuple[np.ndarray, np.ndarray]:
        """Per phrasing: the text's similarity for the object's intents (blended with the object
        said "it" when the text names it), and as said (for other objects' actions)."""
        text = clean(text)
        said = self._phrases @ self.encoder.encode([text])[0]
        neutral = without_object(text, obj)
        if neutral == text:
            return said, said
        w = self.named_weight
        return w * said + (1 - w) * (self._neutral @ self.encoder.encode([neutral])[0]), said

    def _best(self, sims: np.ndarray, mask: np.ndarray) -> np.ndarray:
        best = np.full(len(self.intents), -np.inf, np.float32)
        np.maximum.at(best, self._owner[mask], sims[mask])
        return best

    def scores(self, text: str, obj: str | None = None) -> np.ndarray:
        """Per intent, the best cosine similarity of the text with its phrasings for the object;
        -inf for an intent that does not fit it. Any object outside the vocabulary: all intents."""
        return self._best(self._sims(text, obj)[0], self._object_masks(obj)[0])

    def cached(self, text: str, obj: str | None = None) -> Resolution | None:
        """A resolution without the encoder: a vocabulary word, or a text seen before with such an
        object (raises IntentUnresolved for a text refused before); None when the encoder must run."""
        if text in self.intents:
            return Resolution(text, text, 1.0, True)
        with self._lock:
            hit = self._cache.get((clean(text), obj if obj in OBJECTS else None))
        if isinstance(hit, IntentUnresolved):
            raise hit
        return hit

    def resolve(self, text: str, obj: str | None = None) -> Resolution:
        hit = self.cached(text, obj)
        if hit is not None:
            return hit
        key = (clean(text), obj if obj in OBJECTS else None)
        outcome = self._decide(*key)
        with self._lock:
            self._cache[key] = outcome
            while len(self._cache) > CACHE_SIZE:
                self._cache.popitem(last=False)
        if isinstance(outcome, IntentUnresolved):
            raise outcome
        return outcome

    def _decide(self, key: str, obj: str | None) -> Resolution | IntentUnresolved:
        if not any(c.isalnum() for c in key):
            return IntentUnresolved(key, [], self.threshold)
        sims, said = self._sims(key, obj)
        fitting, others = self._object_masks(obj)
        scores = self._best(sims, fitting)
        order = [i for i in np.argsort(-scores, kind="stable")[:NEAREST] if np.isfinite(scores[i])]
        nearest = tuple((self.intents[i], round(float(scores[i]), 4)) for i in order)
        if others.any():
            j = int(np.flatnonzero(others)[np.argmax(said[others])])
            if float(said[j]) - nearest[0][1] >= self.dominance:
                other = self.intents[self._owner[j]]
                return IntentUnresolved(key, list(nearest), self.threshold,
                                        f"it reads as {other} ({float(said[j]):.2f}), an action of the "
                                        f"{' or '.join(USE_ACTIONS[other])}, not of the {obj}")
        if nearest[0][1] < self.threshold:
            return IntentUnresolved(key, list(nearest), self.threshold)
        return Resolution(key, nearest[0][0], nearest[0][1], False, nearest)
