"""Intents in the user's own words: free text -> the nearest vocabulary intent, or a refusal.

    encoder = TextEncoder(settings.text_encoder_dir)   # onnxruntime + tokenizers, no torch, no train extra
    resolver = IntentResolver(encoder, threshold=settings.intent_min_similarity)
    resolver.resolve("take a sip")  # -> Resolution(intent="drink", similarity=0.71, ...)
    resolver.resolve("asdf")        # -> raises IntentUnresolved (the nearest intents and their scores)

The encoder is the training text encoder (all-MiniLM-L6-v2, model_export.text_encoder) exported
once to ONNX with int8 weights (`imos export-text-encoder`, service/models/text_encoder/: graph,
tokenizer, manifest with checksums). Each intent is embedded in several phrasings: the word as the
model was trained on it (model_export.text_encoder.INTENT_PHRASES spelled out, e.g. "take a
picture") and the short descriptions of service.vocabulary.INTENT_TEMPLATES. A text's score for
an intent is its best cosine similarity with those phrasings; the best intent is taken when its
score reaches the threshold (IMOS_INTENT_MIN_SIMILARITY), else the text is refused with the nearest
intents and their scores, never guessed. A vocabulary word is itself (no encoder call).
The model is then conditioned on the resolved intent's own embedding from the bundle.
"""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from service.vocabulary import INTENT_PHRASES, INTENT_TEMPLATES, INTENTS

CACHE_SIZE = 1024  # resolved texts kept (the encoder costs a few ms a text)
NEAREST = 3


class TextEncoderError(RuntimeError):
    """The shipped text encoder is missing or corrupt."""


class IntentUnresolved(ValueError):
    """No intent is near enough the text: `nearest` are [(intent, similarity)], best first."""

    def __init__(self, text: str, nearest: list[tuple[str, float]], threshold: float) -> None:
        self.text, self.nearest, self.threshold = text, nearest, threshold
        near = ", ".join(f"{i} ({s:.2f})" for i, s in nearest) or "none"
        super().__init__(f"no intent is near enough {text[:64]!r} (a cosine similarity of at least {threshold:.2f} "
                         f"is needed); nearest: {near}")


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


def intent_phrasings(intents: tuple[str, ...] = INTENTS) -> list[tuple[str, str]]:
    """(intent, phrase) pairs: the word as trained (spelled out) and its templates."""
    out = []
    for intent in intents:
        for phrase in (INTENT_PHRASES.get(intent, intent), *INTENT_TEMPLATES.get(intent, ())):
            out.append((intent, phrase))
    return out


def clean(text: str) -> str:
    return " ".join(str(text).split())


class IntentResolver:
    def __init__(self, encoder: TextEncoder, threshold: float, intents: tuple[str, ...] = INTENTS) -> None:
        self.encoder, self.threshold, self.intents = encoder, float(threshold), tuple(intents)
        pairs = intent_phrasings(self.intents)
        self._owner = np.array([self.intents.index(i) for i, _ in pairs])
        self._phrases = encoder.encode([p for _, p in pairs])  # (P, 384), unit rows
        self._cache: OrderedDict[str, Resolution | IntentUnresolved] = OrderedDict()
        self._lock = threading.Lock()

    def scores(self, text: str) -> np.ndarray:
        """Per intent, the best cosine similarity of the text with its phrasings."""
        sims = self._phrases @ self.encoder.encode([clean(text)])[0]
        best = np.full(len(self.intents), -1.0, np.float32)
        np.maximum.at(best, self._owner, sims)
        return best

    def cached(self, text: str) -> Resolution | None:
        """A resolution without the encoder: a vocabulary word, or a text seen before (raises
        IntentUnresolved for a text refused before); None when the encoder must run."""
        if text in self.intents:
            return Resolution(text, text, 1.0, True)
        with self._lock:
            hit = self._cache.get(clean(text))
        if isinstance(hit, IntentUnresolved):
            raise hit
        return hit

    def resolve(self, text: str) -> Resolution:
        hit = self.cached(text)
        if hit is not None:
            return hit
        key = clean(text)
        outcome = self._decide(key)
        with self._lock:
            self._cache[key] = outcome
            while len(self._cache) > CACHE_SIZE:
                self._cache.popitem(last=False)
        if isinstance(outcome, IntentUnresolved):
            raise outcome
        return outcome

    def _decide(self, key: str) -> Resolution | IntentUnresolved:
        if not any(c.isalnum() for c in key):
            return IntentUnresolved(key, [], self.threshold)
        scores = self.scores(key)
        order = np.argsort(-scores, kind="stable")[:NEAREST]
        nearest = tuple((self.intents[i], round(float(scores[i]), 4)) for i in order)
        if nearest[0][1] < self.threshold:
            return IntentUnresolved(key, list(nearest), self.threshold)
        return Resolution(key, nearest[0][0], nearest[0][1], False, nearest)
