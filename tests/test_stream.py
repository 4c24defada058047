"""Streaming (POST /v1/motions/stream, the WebSocket /v1/motions/ws): the frames as a generation
produces them, assembled, equal the non-streamed motion byte for byte; the frame assembler hands
out the grasp frame first and each interpolated frame once the keyframes on both sides exist.
The HTTP and WebSocket behaviour (admission, disconnects, the closing line) is tested over a
real server in test_stream_http.py."""

from __future__ import annotations


import numpy as np
import orjson
import pytest

from service.api.engine import Engine
from service.api.schemas import MotionCreate
from service.config import get_settings
from service.export.stream_json import assemble
from service.runtime.stream import FrameAssembler, StreamCancelled

CASES = [
    {"intent": "drink", "object": "mug", "seed": 3},
    {"intent": "drink", "object": "mug", "seed": 3, "fps": 8},  # the keyframes are the frames
    {"intent": "see", "object": "binoculars", "seed": 1, "fps": 24, "num_samples": 2, "in_place": True},
    {"intent": "offhand", "object": "mug", "seed": 5, "fps": 120, "keyframes": 8, "include_positions": True},
    {"intent": "pass", "object": "camera", "seed": 7, "fps": 10, "keyframes": 20, "num_samples": 3,
     "hands": "left", "shape": {"height": 0.9, "gender": 0.1}},
    # two hands: the frames between keyframes are gripped (service/runtime/grip.py), in the chain's place too
    {"object": "gamecontroller", "seed": 2, "num_samples": 2, "in_place": True,
     "segments": [{"intent": "play", "keyframes": 6}, {"intent": "pass", "keyframes": 5}, {"intent": "place", "keyframes": 4}]},
]


@pytest.fixture(scope="module")
def engine():
    settings = get_settings()
    if not (settings.model_dir / "manifest.json").is_file():
        pytest.xfail(f"no model bundle at {settings.model_dir}")
    e = Engine(settings.replace(store_backend="memory", warmup=False))
    e.load()
    assert e.ready, e.error
    return e


def _stream(engine, spec, **kw) -> tuple[list[bytes], object]:
    chunks: list[bytes] = []
    item = engine.stream(spec, engine.motion_id(spec), chunks.append, **kw)
    return chunks, item


def _messages(chunks: list[bytes]) -> list[dict]:
    return [orjson.loads(x) for x in b"".join(chunks).splitlines()]


@pytest.mark.parametrize("body", CASES, ids=lambda b: f"{b.get('intent', 'chain')}-{b.get('fps', 30)}fps-{b.get('num_samples', 1)}")
def test_the_assembled_stream_equals_the_json_document_byte_for_byte(engine, body):
    req = MotionCreate.model_validate(body)
    spec = engine.spec_for(req)
    chunks, streamed = _stream(engine, spec, include_positions=req.include_positions)
    fresh = engine.generate(spec, engine.motion_id(spec))  # an independent, non-streamed generation
    doc = orjson.loads(engine.render(fresh, "json", include_positions=req.include_positions).content)
    messages = _messages(chunks)
    end = {"type": "end", "flags": [list(m.flags) for m in streamed.motions]}
    got = assemble([*messages, end])
    assert orjson.dumps(got["samples"]) == orjson.dumps(doc["samples"])
    head = got["header"]
    for key in ("id", "seed", "model", "fps", "num_frames", "duration_s", "convention", "request", "skeleton"):
        assert head[key] == doc[key], key
    assert [m["frame"] for m in messages[1:]] == list(range(doc["num_frames"]))
    for a, b in zip(streamed.motions, fresh.motions):  # the stream's own motion is the same too
        assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.object_rotation, b.object_rotation)


def test_a_stored_motion_streams_the_same_lines(engine):
    spec = engine.spec_for(MotionCreate(intent="lift", object="cup", seed=11, fps=30, keyframes=10))
    chunks, item = _stream(engine, spec)
    again: list[bytes] = []
    engine.stream_stored(item, again.append)
    assert b"".join(again) == b"".join(chunks)


def test_the_grasp_frame_comes_with_the_header_before_any_network_runs(engine):
    spec = engine.spec_for(MotionCreate(intent="drink", object="mug", seed=2))
    calls = []
    real = engine.synth.networks.encode

    def encode(*a):
        calls.append("encode")
        return real(*a)

    engine.synth.networks.encode = encode
    chunks: list[bytes] = []
    try:
        engine.stream(spec, engine.motion_id(spec), lambda c: (chunks.append(c), calls.append("chunk")))
    finally:
        engine.synth.networks.encode = real
    assert calls[:2] == ["chunk", "encode"]
    first = _messages(chunks[:1])
    assert [m["type"] for m in first] == ["header", "frame"] and first[1]["frame"] == 0


def test_interpolated_frames_wait_for_the_keyframes_on_both_sides():
    frames = FrameAssembler(keyframes=4, keyframe_fps=8.0, fps=30.0)  # frames at 0, 1/30, ... 11/30 s
    rot = np.broadcast_to(np.eye(3, dtype=np.float32), (1, 53, 3, 3))
    pose = np.broadcast_to(np.eye(4, dtype=np.float32), (1, 4, 4))
    got = []
    for t in range(4):
        batch = frames.add(t, rot, np.full((1, 3), t, np.float32), pose, np.array([[False, True]]))
        got.append([] if batch is None else batch.index.tolist())
    # keyframe t at t/8 s: frame j (at j/30 s) needs the keyframes before and after it; frame 0 sits
    # on keyframe 0 exactly (weight 0) and goes at once
    assert got == [[0], [1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]]
    assert frames.done and frames.num_frames == 12


def test_a_cancelled_stream_stops_at_the_next_keyframe(engine):
    spec = engine.spec_for(MotionCreate(intent="drink", object="mug", seed=4, keyframes=30))
    chunks: list[bytes] = []
    with pytest.raises(StreamCancelled):
        engine.stream(spec, engine.motion_id(spec), chunks.append, cancelled=lambda: len(chunks) >= 2)
    assert len(chunks) == 2  # the header with the grasp frame, one more keyframe's frames, no more


def _assembled_equals_generated(engine, spec, chunks, item) -> None:
    fresh = engine.generate(spec, engine.motion_id(spec))
    doc = orjson.loads(engine.render(fresh, "json").content)
    got = assemble([*_messages(chunks), {"type": "end", "flags": [list(m.flags) for m in item.motions]}])
    assert orjson.dumps(got["samples"]) == orjson.dumps(doc["samples"])
    assert got["header"]["seed"] == doc["seed"] and got["header"]["id"] == doc["id"]


def test_a_repeated_request_sends_its_grasp_frame_from_the_cache_before_the_grasp(engine):
    body = {"intent": "call", "object": "phone", "fps": 24, "num_samples": 2, "keyframes": 9}
    _stream(engine, engine.spec_for(MotionCreate(**body, seed=21)))  # fills the first-frame cache
    spec = engine.spec_for(MotionCreate(**body, seed=22))
    calls: list[str] = []
    real = engine.synth.cached_grasp

    def grasp(*a, **kw):
        calls.append("grasp")
        return real(*a, **kw)

    engine.synth.cached_grasp = grasp
    chunks: list[bytes] = []
    try:
        item = engine.stream(spec, engine.motion_id(spec), lambda c: (chunks.append(c), calls.append("chunk")))
    finally:
        del engine.synth.cached_grasp
    assert calls[:2] == ["chunk", "grasp"]  # header and grasp frame sent before the grasp was looked up
    _assembled_equals_generated(engine, spec, chunks, item)


def test_a_cached_grasp_frame_that_the_generation_does_not_make_again_ends_the_stream(engine):
    body = {"intent": "lift", "object": "bowl", "keyframes": 6}
    _stream(engine, engine.spec_for(MotionCreate(**body, seed=31)))
    key = next(k for k in reversed(engine._first_frames) if "'bowl'" in k)
    entry = engine._first_frames[key]
    entry.arrays = (entry.arrays[0] * 0.5, *entry.arrays[1:])  # as if frame 0 had changed since
    spec = engine.spec_for(MotionCreate(**body, seed=32))
    with pytest.raises(RuntimeError, match="grasp frame differs"):
        engine.stream(spec, engine.motion_id(spec), lambda c: None)
    assert key not in engine._first_frames  # dropped: the next stream computes it again
    chunks, item = _stream(engine, spec)
    _assembled_equals_generated(engine, spec, chunks, item)
