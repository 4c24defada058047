"""The streamed form of a motion: newline-delimited JSON, one message a line.

    {"type": "header", "id", "seed", "resolved_intent", "intent_similarity", "intent_text", "model", "fps",
     "num_frames", "duration_s", "convention", "request", "skeleton", "object": {"name", "mesh"}, "num_samples"}
    {"type": "frame", "frame": j, "time_s", "samples": [{"root_translation": [3],
     "rotations": [J][4], "positions"?: [J][3], "object": {"translation": [3], "rotation": [4]},
     "holding": "none" | "left" | "right" | "both"}, ...]}             one per output frame, in order
    {"type": "end", "id", "links", "flags": [[str] per sample], "cached", "timings_ms"}
    {"type": "error", "status", "error", "message", "details"}       instead of "end" when it fails

Every number is computed as service.export.motion_json computes the JSON document (node-local
rotations q_bind * q_rel made sign-continuous along time, the object's rotation likewise,
rounded to 6 decimals), so the frames assembled (`assemble`) equal the JSON document's samples
byte for byte. The encoder keeps the sign-continuity state from one batch of frames to the next.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import roma
import torch

from service.body.frame import CONVENTION
from service.export.motion_json import _r, bind_local
from service.motion import HOLD_NAMES
from service.runtime.stream import FrameBatch

try:
    import orjson

    def _dumps(obj) -> bytes:
        return orjson.dumps(obj)
except ImportError:  # pragma: no cover
    import json

    def _dumps(obj) -> bytes:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")

MEDIA_TYPE = "application/x-ndjson"
DECIMALS = 6


def line(message: dict) -> bytes:
    return _dumps(message) + b"\n"


class SignContinuity:
    """motion_json.quat_continuity over consecutive chunks of frames: (n, ..., 4) in,
    normalised and flipped where the dot with the frame before is negative, the first frame
    of all with w >= 0."""

    def __init__(self) -> None:
        self._last: np.ndarray | None = None  # the previous frame, normalised, before flipping
        self._sign: np.ndarray | None = None  # its sign

    def __call__(self, q: np.ndarray) -> np.ndarray:
        q = np.array(q, dtype=np.float64, copy=True)
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        if len(q) == 0:
            return q
        if self._last is None:
            first = np.where(q[:1, ..., 3:4] < 0, -1.0, 1.0)
            step = np.where((q[1:] * q[:-1]).sum(-1, keepdims=True) < 0, -1.0, 1.0)
            signs = np.concatenate([first, first * np.cumprod(step, axis=0)])
        else:
            prev = np.concatenate([self._last[None], q])
            step = np.where((prev[1:] * prev[:-1]).sum(-1, keepdims=True) < 0, -1.0, 1.0)
            signs = self._sign[None] * np.cumprod(step, axis=0)
        self._last, self._sign = q[-1].copy(), signs[-1].copy()
        return q * signs

    def copy(self) -> "SignContinuity":
        out = SignContinuity()
        out._last, out._sign = (None if a is None else a.copy() for a in (self._last, self._sign))
        return out


class FrameEncoder:
    """Frame batches -> NDJSON frame lines, for one request (one body shape)."""

    def __init__(self, body, rest, num_samples: int, fps: float, *, include_positions: bool = False,
                 bind: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.body, self.rest, self.fps = body, rest, float(fps)
        self.include_positions = include_positions
        _, bind_q = bind if bind is not None else bind_local(rest)
        self._bind = torch.as_tensor(bind_q, dtype=torch.float64)
        self._rot = [SignContinuity() for _ in range(num_samples)]
        self._obj = [SignContinuity() for _ in range(num_samples)]

    def copy(self) -> "FrameEncoder":
        """An independent copy of the sign-continuity state (body, rest and bind shared, read-only)."""
        out = copy.copy(self)
        out._rot, out._obj = [c.copy() for c in self._rot], [c.copy() for c in self._obj]
        return out

    def lines(self, batch: FrameBatch | None) -> bytes:
        if batch is None or len(batch) == 0:
            return b""
        per_sample = [self._sample(i, batch) for i in range(batch.rotations.shape[0])]
        out = []
        for k, j in enumerate(batch.index.tolist()):
            samples = [{key: (v[k] if key != "object" else {n: a[k] for n, a in v.items()}) for key, v in s.items()}
                       for s in per_sample]
            out.append(line({"type": "frame", "frame": j, "time_s": round(j / self.fps, DECIMALS),
                             "samples": samples}))
        return b"".join(out)

    def _sample(self, i: int, batch: FrameBatch) -> dict:
        """One sample's columns for the batch, as motion_to_json writes them (lists per frame)."""
        rel = torch.as_tensor(np.asarray(batch.rotations[i]), dtype=torch.float64)
        q = roma.quat_product(self._bind.expand_as(rel), roma.quat_normalize(rel)).numpy()
        cols = {"root_translation": _r(batch.root[i], DECIMALS), "rotations": _r(self._rot[i](q), DECIMALS)}
        if self.include_positions:
            with torch.no_grad():
                world = self.body.forward_kinematics(
                    self.rest, torch.as_tensor(np.asarray(batch.rotations[i]), dtype=torch.float32)[None],
                    torch.as_tensor(np.asarray(batch.root[i]), dtype=torch.float32)[None])
            cols["positions"] = _r(world[0, ..., :3, 3].numpy(), DECIMALS)
        cols["object"] = {"translation": _r(batch.object_translation[i], DECIMALS),
                          "rotation": _r(self._obj[i](batch.object_rotation[i]), DECIMALS)}
        cols["holding"] = [HOLD_NAMES[int(h)] for h in batch.holding[i]]
        return cols


@dataclass
class FirstFrame:
    """A stream's grasp-frame line(s) and copies of its frame assembler and encoder just after
    them: the same request with another seed sends these before generating (Engine.stream)."""

    chunk: bytes
    frames: Any  # service.runtime.stream.FrameAssembler
    encoder: FrameEncoder
    arrays: tuple[np.ndarray, ...]  # frame 0 as the generation gave it (rotations, root, object, holding)

    @classmethod
    def of(cls, chunk: bytes, frames, encoder: FrameEncoder, arrays) -> "FirstFrame":
        return cls(chunk, frames.copy(), encoder.copy(), tuple(np.array(a) for a in arrays))

    def matches(self, arrays) -> bool:
        return all(np.array_equal(a, b) for a, b in zip(self.arrays, arrays))


def header(*, motion_id: str, seed: int, model: dict, spec: dict, body, bind: tuple[np.ndarray, np.ndarray],
           num_frames: int, fps: float, object_name: str, prefix: str = "", intent: dict | None = None) -> dict:
    """The first line: what the frames need (skeleton, conventions) and what the motion is.
    bind: motion_json.bind_local(rest) of the request's body shape; intent: the resolved intent's
    fields (resolved_intent, intent_similarity, intent_text)."""
    bind_t, bind_q = bind
    out = {
        "type": "header", "id": motion_id, "seed": int(seed), **(intent or {}), "model": model, "fps": float(fps),
        "num_frames": int(num_frames), "duration_s": round((num_frames - 1) / float(fps), DECIMALS),
        "convention": dict(CONVENTION), "request": spec,
        "skeleton": {"joints": list(body.joint_names), "parents": list(body.parents),
                     "bind_translations": _r(bind_t, DECIMALS), "bind_rotations": _r(bind_q, DECIMALS)},
        "object": {"name": object_name, "mesh": f"{prefix}/v1/objects/{object_name}.glb"},
        "num_samples": int(spec["num_samples"]),
    }
    return out


def stored_batches(motions, size: int = 32) -> Iterable[FrameBatch]:
    """A finished motion's frames (output rate, every sample) in batches of `size`."""
    n = motions[0].num_frames
    for start in range(0, n, size):
        s = slice(start, min(start + size, n))
        yield FrameBatch(np.arange(s.start, s.stop), np.stack([m.rotations[s] for m in motions]),
                         np.stack([m.root_translation[s] for m in motions]),
                         np.stack([m.object_translation[s] for m in motions]),
                         np.stack([m.object_rotation[s] for m in motions]),
                         np.stack([np.asarray(m.holding)[s] for m in motions]))


def assemble(messages: Iterable[dict]) -> dict:
    """Parsed stream messages -> the header, the per-sample columns (as the JSON document's
    `samples`: index, num_frames, root_translation, rotations, positions?, object, holding, flags)
    and the end (or error) message."""
    head, end, columns = None, None, None
    for m in messages:
        kind = m["type"]
        if kind == "header":
            head = m
            columns = [{"index": i, "root_translation": [], "rotations": [], "positions": [], "translation": [],
                        "rotation": [], "holding": []} for i in range(m["num_samples"])]
        elif kind == "frame":
            for col, s in zip(columns, m["samples"]):
                for key in ("root_translation", "rotations", "holding"):
                    col[key].append(s[key])
                if "positions" in s:
                    col["positions"].append(s["positions"])
                col["translation"].append(s["object"]["translation"])
                col["rotation"].append(s["object"]["rotation"])
        else:
            end = m
    samples = []
    for i, col in enumerate(columns or []):
        sample = {"index": i, "num_frames": len(col["rotations"]), "root_translation": col["root_translation"],
                  "rotations": col["rotations"]}
        if col["positions"]:
            sample["positions"] = col["positions"]
        sample["object"] = {"name": head["object"]["name"], "mesh": head["object"]["mesh"],
                            "translation": col["translation"], "rotation": col["rotation"]}
        sample["holding"] = col["holding"]
        sample["flags"] = (end or {}).get("flags", [[]] * len(columns))[i] if end and end["type"] == "end" else []
        samples.append(sample)
    return {"header": head, "samples": samples, "end": end}
