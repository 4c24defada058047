"""Chained intents: one object, several intents in a row, one motion (README, "Chained intents").

    segments [lift 15, drink 15, pass 20]  ->  keyframes 0..14 | 14..28 | 28..47  (joins shared)

The first segment is an ordinary request (`Synthesizer.generate`: the grasp, then the networks from
it). Each later segment continues from where the one before left the body: its frame 0 is the
previous segment's last keyframe and the networks' autoregressive past (k frames) is the chain's
last k keyframes, exactly as frames inside one take continue (docs/ARCHITECTURE.md, "Pipeline",
stage 4), with the new intent's condition. The canonical frame of a segment is its own frame 0's
root (training's convention: a take's first frame at the horizontal origin). The object stays in
hand: the object optimizer starts again at the join from the hands and object as they are there
(its distances and contacts are the join's), and an offhand segment moves it to the other hand
by the contact heads as in a single take. The grasp's hands are chosen once, by the first
segment (`hands: auto` as for a single request); offhand needs one holding hand.

Closing segment `place` (not an intent of the trained vocabulary; no network runs): the object is
put back on the table. The holding hand returns to the grasp the grasp initialiser makes for it
(at the request's object_position, or the default placement beside that hand, the table the
chain began at), on a minimum-jerk blend from the join (every joint's rotation by slerp, the root
linearly), the object carried in the hand with its grip blended to that grasp's, so the last
keyframe is that grasp exactly: the object standing upright on the table, where the hand lets go.

Noise: segment 0 draws as a single request does (so a one-segment chain is that request bit for
bit); segment s >= 1 draws from its own PCG64 streams, SeedSequence(seed, spawn_key=(CHAIN_STREAM,
s)).spawn(num_samples), so a seed gives the same chain bit for bit and sample i does not depend on
how many samples were asked for.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from service.body.rotations import matrix_to_quat_np, quat_to_matrix, slerp_np
from service.limits import (
    CHAIN_KEYFRAMES_MAX,
    KEYFRAMES_DEFAULT,
    PLACE,
    SEGMENT_KEYFRAMES_MAX,
    SEGMENT_KEYFRAMES_MIN,
    SEGMENTS_MAX,
    SEGMENTS_MIN,
    chain_keyframes,
)
from service.motion import Motion
from service.runtime.errors import RequestError, UnknownIntentError
from service.runtime.grip import TwoHandGrip, grips
from service.runtime.interpolate import sample_times
from service.runtime.networks import unit_noise
from service.runtime.placement import REACH_TOLERANCE
from service.runtime.request import GenerationResult, MotionRequest
from service.runtime.rollout import Frame, roll_out
from service.runtime.synthesizer import to_motions

CHAIN_STREAM = 0xC4A1  # the spawn key that sets the later segments' noise apart from a single request's


class ChainLimitError(RequestError):
    """A chain over a limit that the request schema cannot express (the total keyframes)."""


class ChainHandsError(RequestError):
    """An offhand segment in a chain that holds the object with both hands."""


class ChainPlaceError(RequestError):
    """`place` anywhere but last, or with nothing before it."""


@dataclass(frozen=True)
class Segment:
    intent: str
    keyframes: int = KEYFRAMES_DEFAULT


@dataclass
class ChainResult(GenerationResult):
    segments: list[dict] = field(default_factory=list)  # segment_ranges(...)


# ---- limits and frame ranges -----------------------------------------------------------------------


def check_segments(segments: list[Segment], intents: tuple[str, ...]) -> None:
    """RequestError (ChainLimitError for the total) naming what is accepted."""
    if not SEGMENTS_MIN <= len(segments) <= SEGMENTS_MAX:
        raise RequestError(f"{len(segments)} segments; accepted: {SEGMENTS_MIN} to {SEGMENTS_MAX}")
    for i, seg in enumerate(segments):
        if seg.intent == PLACE:
            if i == 0 or i != len(segments) - 1:
                raise ChainPlaceError(f"segment {i}: {PLACE} puts the object back on the table; accepted: as the last "
                                      "segment, after at least one other")
        elif seg.intent not in intents:
            raise UnknownIntentError(seg.intent, (*intents, PLACE), extra=f" (segment {i})")
        if not isinstance(seg.keyframes, int) or not SEGMENT_KEYFRAMES_MIN <= seg.keyframes <= SEGMENT_KEYFRAMES_MAX:
            raise RequestError(f"segment {i}: keyframes = {seg.keyframes!r}; accepted: an integer in "
                               f"[{SEGMENT_KEYFRAMES_MIN}, {SEGMENT_KEYFRAMES_MAX}]")
    total = chain_keyframes(s.keyframes for s in segments)
    if total > CHAIN_KEYFRAMES_MAX:
        raise ChainLimitError(f"the chain has {total} keyframes (1 + the sum of keyframes - 1 over its segments), "
                              f"over the limit of {CHAIN_KEYFRAMES_MAX}; ask for fewer or shorter segments")


def segment_ranges(segments: list[Segment], keyframe_fps: float, fps: float) -> list[dict]:
    """Where each segment lies in the chain: its keyframes [first, last] (the joins are shared) and
    its output frames [frame_start, frame_end) at `fps` (each frame in exactly one segment: the
    one whose time span holds it, the last segment keeping the final frame), as interpolate_motion
    lays the frames out."""
    total = chain_keyframes(s.keyframes for s in segments)
    if total < 2 or abs(fps - keyframe_fps) < 1e-9:
        times = np.arange(total, dtype=np.float64) / keyframe_fps
    else:
        times = sample_times(total, keyframe_fps, fps)[0]
    out, first = [], 0
    for i, seg in enumerate(segments):
        last = first + seg.keyframes - 1
        start = int(np.searchsorted(times, first / keyframe_fps - 1e-9))
        end = len(times) if i == len(segments) - 1 else int(np.searchsorted(times, last / keyframe_fps - 1e-9))
        out.append({"index": i, "intent": seg.intent, "keyframes": seg.keyframes, "keyframe_range": [first, last],
                    "frame_start": start, "frame_end": end, "start_s": round(first / keyframe_fps, 6),
                    "end_s": round(last / keyframe_fps, 6)})
        first = last
    return out


# ---- generation ---------------------------------------------------------------------------------------


def chain_hands(synth, req: MotionRequest, segments: list[Segment]) -> str:
    """The hands of the chain's grasp, as an explicit choice (left, right or both): the first
    segment's (`auto` as for a single request of it). Offhand needs one holding hand."""
    obj = synth._object(req.object)
    hands = synth.grasp_hands(replace(req, intent=segments[0].intent), obj)
    if len(hands) == 2 and any(s.intent == "offhand" for s in segments):
        raise ChainHandsError("offhand passes the object from one hand to the other, but this chain holds it with "
                              "both hands (chosen by its first segment, or hands=both); accepted: hands left or "
                              "right, or a first segment that grasps with one hand")
    return "both" if len(hands) == 2 else hands[0]


def segment_noise(seed: int, segment: int, num_samples: int, frames: int, latent: int) -> np.ndarray:
    """(num_samples, frames, latent) float32 unit noise of a later segment (s >= 1)."""
    return unit_noise(np.random.SeedSequence(int(seed), spawn_key=(CHAIN_STREAM, int(segment))), num_samples, frames,
                      latent)


def generate_chain(synth, req: MotionRequest, segments: list[Segment], *, on_keyframe=None) -> ChainResult:
    """The chain as one motion per sample (all segments on one time line) and its segment ranges.
    req gives the object, shape, placement, hands, fps, seed, samples and in_place; its intent and
    keyframes are the segments'. on_keyframe(t, ...) as for Synthesizer.generate, t along the chain."""
    t_start = time.perf_counter()
    segments = list(segments)
    check_segments(segments, synth.intents)
    hands = chain_hands(synth, req, segments)
    keys: list[Frame] = []

    def record(t, rot, root, obj, holding):
        keys.append(Frame(np.array(rot), np.array(root), np.array(obj), np.array(holding)))
        if on_keyframe is not None:
            on_keyframe(t, rot, root, obj, holding)

    first = replace(req, intent=segments[0].intent, keyframes=segments[0].keyframes, hands=hands, in_place=False)
    res = synth.generate(first, on_keyframe=record)
    flags = [list(m.flags) for m in res.keyframes]
    timings = {k: v for k, v in res.timings.items() if k != "total_ms"}
    for s in range(1, len(segments)):
        seg_req = replace(first, intent=segments[s].intent, keyframes=segments[s].keyframes)
        step = _place if segments[s].intent == PLACE else _continue
        seg_flags, seg_timings = step(synth, seg_req, s, keys, record)
        for mine, new in zip(flags, seg_flags):
            mine.extend(f for f in new if f not in mine)
        for k, v in seg_timings.items():
            timings[k] = timings.get(k, 0.0) + v
    t0 = time.perf_counter()
    keyframes, motions = _motions(synth, keys, req, flags, res.keyframes[0])
    timings["interpolate_ms"] = timings.get("interpolate_ms", 0.0) + 1000 * (time.perf_counter() - t0)
    timings["total_ms"] = 1000 * (time.perf_counter() - t_start)
    return ChainResult(motions=motions, seed=req.seed, timings=timings, keyframe_fps=synth.keyframe_fps,
                       keyframes=keyframes, segments=segment_ranges(segments, synth.keyframe_fps, float(req.fps)))


def _continue(synth, req: MotionRequest, s: int, keys: list[Frame], record) -> tuple[list[list[str]], dict]:
    """Segment s >= 1: keyframes 1 .. req.keyframes-1 after the chain's last one (keys[-1]),
    appended through record(t, ...). Returns the flags per sample and the stage timings (ms)."""
    cond = synth.condition(req)
    join, g0, b, n = keys[-1], len(keys) - 1, req.num_samples, req.keyframes
    with torch.no_grad():
        rest = synth.body.rest(cond.shape)
    # The segment's frame 0 is the join; its past, the chain's keyframes before it (the first standing in
    # for frames before the chain began, as in a single take).
    history = [keys[max(i, 0)] for i in range(g0 - synth.networks.k + 1, g0)]
    t0 = time.perf_counter()
    phi = synth.encode(cond, join.holding)
    noise = segment_noise(req.seed, s, b, n - 1, synth.networks.latent)
    encode_ms = 1000 * (time.perf_counter() - t0)
    tracker = synth._tracker(cond.obj)
    # the two-hand grip keeps the hands where the chain's grasp (frame 0) put them
    grip = TwoHandGrip(synth.body, rest, keys[0].rot[0], keys[0].root[0], keys[0].obj[0]) if len(cond.hands) == 2 else None
    flags: list[list[str]] = [list(cond.flags) for _ in range(b)]
    with torch.no_grad():
        t0 = time.perf_counter()
        world0 = synth.body.forward_kinematics(rest, torch.from_numpy(join.rot), torch.from_numpy(join.root))
        state = tracker.start(rest, world0, torch.from_numpy(join.rot[:, synth._finger_idx]), torch.from_numpy(join.obj),
                              torch.from_numpy(join.holding))
        start_ms = 1000 * (time.perf_counter() - t0)
        _, stages = roll_out(synth, rest, tracker, state, grip, phi, noise, join, flags, history=history, first=g0,
                             emit=record)
    stages["optimizer_ms"] += start_ms
    return flags, {"encode_ms": encode_ms, **stages}


def _place(synth, req: MotionRequest, s: int, keys: list[Frame], record) -> tuple[list[list[str]], dict]:
    """The closing segment: keyframes 1 .. req.keyframes-1 from the join to the holding hand's grasp
    on the table (see the module's docstring), appended through record(t, ...)."""
    from service.body.shape import body_shape_vector

    t0 = time.perf_counter()
    join, g0, b, n = keys[-1], len(keys) - 1, req.num_samples, req.keyframes
    body = synth.body
    obj = synth._object(req.object)
    shape = body_shape_vector(req.shape, body.shape_params)
    with torch.no_grad():
        rest = body.rest(shape)
        targets = [_table_grasp(synth, req, rest, shape, obj, tuple(join.holding[i]) if join.holding[i].any()
                                else tuple(keys[0].holding[i])) for i in range(b)]
    rot_t = np.stack([x[0] for x in targets])  # (B, J, 3, 3)
    root_t = np.stack([x[1] for x in targets])
    obj_t = np.stack([x[2] for x in targets])
    hand = [synth._hand_joint["left" if join.holding[i, 0] or not join.holding[i].any() else "right"]
            for i in range(b)]
    chain = body.chain_closure(sorted(set(hand)))
    rows = np.arange(b)

    def hand_world(rot, root):  # (B, 4, 4): each sample's holding hand
        return body.forward_kinematics_chain(rest, rot, root, chain)[rows, hand].astype(np.float64)

    # the object follows one hand; with both on it, the two-hand grip keeps the other there
    two_hands = TwoHandGrip(body, rest, keys[0].rot[0], keys[0].root[0], keys[0].obj[0]) \
        if grips(keys[0].holding) else None
    grip0 = np.linalg.inv(hand_world(join.rot, join.root)) @ join.obj  # the object in the hand at the join
    grip1 = np.linalg.inv(hand_world(rot_t, root_t)) @ obj_t  # ... and in the grasp on the table
    q0, q1 = matrix_to_quat_np(join.rot), matrix_to_quat_np(rot_t)  # (B, J, 4)
    g0q, g1q = matrix_to_quat_np(grip0[:, :3, :3]), matrix_to_quat_np(grip1[:, :3, :3])
    for t in range(1, n):
        u = t / (n - 1)
        w = u ** 3 * (10 - 15 * u + 6 * u ** 2)  # minimum jerk: at rest at the end
        rot = quat_to_matrix(torch.from_numpy(slerp_np(q0, q1, np.full(q0.shape[:-1], w)).astype(np.float32))).numpy()
        root = ((1 - w) * join.root + w * root_t).astype(np.float32)
        grip = np.repeat(np.eye(4)[None], b, 0)
        grip[:, :3, :3] = quat_to_matrix(torch.from_numpy(slerp_np(g0q, g1q, np.full(b, w)).astype(np.float32))).numpy()
        grip[:, :3, 3] = (1 - w) * grip0[:, :3, 3] + w * grip1[:, :3, 3]
        pose = (hand_world(rot, root) @ grip).astype(np.float32)
        if t == n - 1:  # exactly the grasp on the table, and the hand lets go
            rot, root, pose = rot_t, root_t, obj_t
        elif two_hands is not None:  # the other hand stays on the object as well
            world = torch.from_numpy(body.forward_kinematics_chain(rest, rot, root, two_hands.chain))
            rot = two_hands(world, torch.from_numpy(pose), torch.from_numpy(join.holding), rot)
        holding = join.holding if t < n - 1 else np.zeros_like(join.holding)
        record(g0 + t, rot, root, pose, holding)
    return [[] for _ in range(b)], {"place_ms": 1000 * (time.perf_counter() - t0)}


def _table_grasp(synth, req: MotionRequest, rest, shape, obj, holding: tuple) -> tuple[np.ndarray, ...]:
    """The grasp frame (rotations (J, 3, 3), root (3,), object pose (4, 4)) of these holding hands
    ([left, right] bools) on the table: the request's object_position, else the default placement
    beside that hand; as Synthesizer.generate builds its frame 0."""
    hands = tuple(side for side, held in zip(("left", "right"), holding) if held)
    hand_req = replace(req, hands="both" if len(hands) == 2 else hands[0])
    placement, _ = synth.placement(hand_req, rest, hands)
    g = synth.cached_grasp(shape, rest, obj, placement, hands)
    if req.object_position is not None and g.reach_error > REACH_TOLERANCE:  # the other hand: its own side
        placement, _ = synth.placement(replace(hand_req, object_position=None), rest, hands)
        g = synth.cached_grasp(shape, rest, obj, placement, hands)
    return synth.grasp_frame(g, hands, shape, rest)


def _motions(synth, keys: list[Frame], req: MotionRequest, flags, template: Motion):
    """The chain's keyframes as Motions (keyframe rate and req.fps), as Synthesizer.generate makes them."""
    stacked = Frame(np.stack([k.rot for k in keys], 1), np.stack([k.root for k in keys], 1).astype(np.float32),
                    np.stack([k.obj for k in keys], 1), np.stack([k.holding for k in keys], 1))  # (B, F, ...)
    with torch.no_grad():
        rest = synth.body.rest(torch.from_numpy(template.shape))
    return to_motions(stacked, synth.keyframe_fps, req, template.object_name, template.shape, flags, synth.body, rest)
