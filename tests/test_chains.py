"""Chained intents (service/runtime/chain.py; README, "Chained intents"): one motion from several
intents in a row, each segment continuing from the chain's last k keyframes, on the bundled
default model with few keyframes. The runtime (bit-identical by seed, a one-segment chain is the
single request, the networks get the chain's past, the object stays in hand, the limits), the
frame ranges, the API (POST, the stream equal to it byte for byte, the 422s) and the CLI's parser."""

from __future__ import annotations

import numpy as np
import orjson
import pytest
import torch
from fastapi.testclient import TestClient

from service.api.commands import parse_segments
from service.body.rotations import matrix_to_rot6d_np
from service.config import get_settings
from service.limits import (
    CHAIN_KEYFRAMES_MAX,
    SEGMENT_KEYFRAMES_MAX,
    SEGMENTS_MAX,
    chain_keyframes,
)
from service.runtime import MotionRequest, RequestError, Synthesizer, UnknownIntentError
from service.runtime.chain import (
    ChainHandsError,
    ChainLimitError,
    Segment,
    check_segments,
    generate_chain,
    segment_ranges,
)
from service.vocabulary import INTENTS

CHAIN = [Segment("lift", 4), Segment("drink", 4), Segment("pass", 3)]  # 1 + 3 + 3 + 2 = 9 keyframes


def bundle_dir():
    d = get_settings().model_dir
    if not (d / "manifest.json").is_file():
        pytest.xfail(f"no model bundle at {d}")
    return d


@pytest.fixture(scope="module")
def synth(body, landmarks):
    return Synthesizer(bundle_dir(), body, landmarks)


@pytest.fixture(scope="module")
def chained(synth):
    return generate_chain(synth, MotionRequest(intent="lift", object="mug", seed=7, num_samples=2), CHAIN)


# ---- runtime ----------------------------------------------------------------------------------------
def test_a_seed_gives_the_same_chain_bit_for_bit_and_another_seed_another(synth, chained):
    again = generate_chain(synth, MotionRequest(intent="lift", object="mug", seed=7, num_samples=2), CHAIN)
    other = generate_chain(synth, MotionRequest(intent="lift", object="mug", seed=8, num_samples=2), CHAIN)
    for a, b, c in zip(chained.motions, again.motions, other.motions):
        for name in ("rotations", "root_translation", "object_translation", "object_rotation", "holding"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert not np.array_equal(a.rotations, c.rotations)
    assert chained.keyframes[0].num_frames == chain_keyframes(s.keyframes for s in CHAIN) == 9


def test_a_one_segment_chain_is_the_single_request(synth):
    req = MotionRequest(intent="drink", object="cup", seed=4, keyframes=5, fps=24)
    single = synth.generate(req)
    chain = generate_chain(synth, req, [Segment("drink", 5)])
    for a, b in zip(single.motions, chain.motions):
        assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.object_translation, b.object_translation)
        assert np.array_equal(a.root_translation, b.root_translation) and a.flags == b.flags


def test_each_segment_starts_from_the_chains_last_k_keyframes(synth, monkeypatch):
    """The networks' past at a join is the chain's keyframes before it (not the grasp repeated), in
    the segment's canonical frame (its first frame's root at the horizontal origin)."""
    seen = []
    rollout = synth.networks.rollout

    def spy(phi, pose0, root0, obj0, noise, n, **kw):
        seen.append((pose0, root0, kw.get("past")))
        return rollout(phi, pose0, root0, obj0, noise, n, **kw)

    monkeypatch.setattr(synth.networks, "rollout", spy)
    res = generate_chain(synth, MotionRequest(intent="lift", object="mug", seed=2), [Segment("lift", 5),
                                                                                     Segment("inspect", 3)])
    k = synth.networks.k
    assert len(seen) == 2 and seen[0][2] is None  # the first segment: from the grasp, as a single request
    pose0, root0, (past_pose, past_root, past_obj) = seen[1]
    assert past_pose.shape == (1, k - 1, 22, 6) and past_obj.shape == (1, k - 1, 9)
    key = res.keyframes[0]
    rot = _quat_to_matrix(key.rotations)  # (F, J, 3, 3)
    join = 4
    assert np.allclose(pose0[0], matrix_to_rot6d_np(rot[join, synth._pose_idx]), atol=1e-5)
    assert np.allclose(root0[0, [0, 2]], 0.0) and np.isclose(root0[0, 1], key.root_translation[join, 1])
    offset = key.root_translation[join] * [1, 0, 1]
    for i, frame in enumerate(range(join - k + 1, join)):
        assert np.allclose(past_pose[0, i], matrix_to_rot6d_np(rot[frame, synth._pose_idx]), atol=1e-5)
        assert np.allclose(past_root[0, i], key.root_translation[frame] - offset, atol=1e-6)


def test_the_object_stays_in_hand_across_the_joins(chained):
    for m in chained.keyframes:
        assert (m.holding > 0).all()  # held at every keyframe
        # the object's step at a join is like its steps inside the segments (no jump back to the table)
        step = np.linalg.norm(np.diff(m.object_translation, axis=0), axis=1)
        joins = [r["keyframe_range"][1] for r in chained.segments[:-1]]
        assert step[joins].max() <= max(0.05, 2 * step.max())
        assert np.isfinite(m.rotations).all()


def test_limits_are_explicit_and_say_what_is_accepted(synth):
    with pytest.raises(RequestError, match=f"accepted: 1 to {SEGMENTS_MAX}"):
        check_segments([Segment("lift", 3)] * (SEGMENTS_MAX + 1), synth.intents)
    with pytest.raises(RequestError, match=f"accepted: an integer in \\[2, {SEGMENT_KEYFRAMES_MAX}\\]"):
        check_segments([Segment("lift", SEGMENT_KEYFRAMES_MAX + 1)], synth.intents)
    with pytest.raises(ChainLimitError, match=f"limit of {CHAIN_KEYFRAMES_MAX}"):
        check_segments([Segment("lift", SEGMENT_KEYFRAMES_MAX)] * 5, synth.intents)  # 146 keyframes
    with pytest.raises(UnknownIntentError) as e:
        check_segments([Segment("lift", 3), Segment("drnk", 3)], synth.intents)
    assert "drink" in e.value.nearest and "segment 1" in str(e.value)
    with pytest.raises(ChainHandsError, match="both hands"):  # lift of a bowl grasps it with both hands
        generate_chain(synth, MotionRequest(intent="lift", object="bowl"), [Segment("lift", 3), Segment("offhand", 3)])


def test_place_puts_the_object_back_on_the_table_and_lets_go(synth):
    """The closing segment ends in the grasp the grasp initialiser makes for the holding hand (after
    offhand: the other hand, beside it), the object standing where that grasp has it, released."""
    from service.body.shape import body_shape_vector
    from service.runtime.chain import _table_grasp

    req = MotionRequest(intent="lift", object="cup", seed=3, num_samples=2)
    res = generate_chain(synth, req, [Segment("offhand", 6), Segment("place", 5)])
    with torch.no_grad():
        shape = body_shape_vector(None, synth.body.shape_params)
        rest = synth.body.rest(shape)
        for k in res.keyframes:
            side = (bool(k.holding[-2] & 1), bool(k.holding[-2] & 2))  # the hand that holds at the end
            _, root, pose = _table_grasp(synth, req, rest, shape, synth._object("cup"), side)
            assert k.holding[-1] == 0 and (k.holding[:-1] > 0).all()
            assert np.allclose(k.object_translation[-1], pose[:3, 3], atol=1e-6)
            assert np.allclose(k.root_translation[-1], root, atol=1e-6)
            step = np.linalg.norm(np.diff(k.object_translation, axis=0), axis=1)
            assert step[-4:].max() < 0.25  # carried down in steps, not teleported
    with pytest.raises(RequestError, match="as the last segment"):
        check_segments([Segment("place", 3), Segment("lift", 3)], synth.intents)
    with pytest.raises(RequestError, match="after at least one other"):
        check_segments([Segment("place", 3)], synth.intents)


def test_segment_ranges_cover_the_time_line_once():
    for fps in (8.0, 30.0, 24.0, 120.0):
        ranges = segment_ranges(CHAIN, 8.0, fps)
        frames = int(np.floor(8 / 8.0 * fps + 1e-6)) + 1 if fps != 8.0 else 9  # (9 - 1) keyframes at 8 per s
        assert ranges[0]["frame_start"] == 0 and ranges[-1]["frame_end"] == frames
        assert [r["frame_end"] for r in ranges[:-1]] == [r["frame_start"] for r in ranges[1:]]
        assert [r["keyframe_range"] for r in ranges] == [[0, 3], [3, 6], [6, 8]]
        for r in ranges:  # a segment's first frame is the first at or after its start
            assert r["frame_start"] / fps >= r["start_s"] - 1e-9 and (r["frame_start"] - 1) / fps < r["start_s"]
    assert [r["intent"] for r in ranges] == ["lift", "drink", "pass"]


# ---- API --------------------------------------------------------------------------------------------
BODY = {"segments": [{"intent": "lift", "keyframes": 4}, {"intent": "drink"}, {"intent": "pass", "keyframes": 3}],
        "object": "mug", "keyframes": 4, "seed": 5, "fps": 24}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    from service.api.app import create_app

    bundle_dir()
    settings = get_settings().replace(store_backend="memory", workers=1, worker_mode="thread", warmup=False)
    app = create_app(settings, load="sync")
    assert app.state.engine.ready, app.state.engine.error
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def test_post_gives_one_motion_with_its_segments(client):
    r = client.post("/v1/motions", json=BODY)
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["resolved_intent"] == "lift+drink+pass" and doc["request"]["keyframes"] == 9
    assert doc["request"]["segments"] == [{"intent": "lift", "keyframes": 4}, {"intent": "drink", "keyframes": 4},
                                          {"intent": "pass", "keyframes": 3}]
    assert doc["num_frames"] == 25 == doc["segments"][-1]["frame_end"]  # 1 s at 24 fps
    assert [s["intent"] for s in doc["segments"]] == ["lift", "drink", "pass"]
    assert len(doc["samples"][0]["rotations"]) == 25
    again = client.post("/v1/motions", json=BODY).json()
    assert again["id"] == doc["id"] and again["samples"] == doc["samples"]
    single = client.post("/v1/motions", json={"intent": "lift", "object": "mug", "keyframes": 9, "seed": 5, "fps": 24})
    assert single.status_code == 200 and single.json()["id"] != doc["id"] and "segments" not in single.json()
    fetched = client.get(f"/v1/motions/{doc['id']}")
    assert fetched.status_code == 200 and fetched.json()["segments"] == doc["segments"]


def test_the_stream_of_a_chain_is_the_posted_motion_byte_for_byte(client):
    from service.export.stream_json import assemble

    body = {**BODY, "seed": 6}
    r = client.post("/v1/motions/stream", json=body)
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/x-ndjson")
    messages = [orjson.loads(x) for x in r.content.splitlines() if x]
    assert messages[0]["request"]["segments"] and messages[-1]["type"] == "end"
    doc = client.post("/v1/motions", json=body).json()
    assert messages[-1]["id"] == doc["id"] and doc["cached"] is True  # the stream stored it
    assert orjson.dumps(assemble(messages)["samples"]) == orjson.dumps(doc["samples"])


@pytest.mark.parametrize("change, kind", [
    ({"intent": "drink"}, "intent_or_segments"),
    ({"segments": None}, "intent_or_segments"),
    ({"segments": []}, "too_short"),
    ({"segments": [{"intent": "lift"}] * (SEGMENTS_MAX + 1)}, "too_long"),
    ({"segments": [{"intent": "lift", "keyframes": SEGMENT_KEYFRAMES_MAX + 1}]}, "less_than_equal"),
    ({"segments": [{"intent": "lift", "keyframes": 30}] * 5}, "chain_limit"),
    ({"segments": [{"intent": "lift"}], "keyframes": 40}, "chain_limit"),
    ({"segments": [{"intent": "lift", "keyframes": 9}] * 2, "num_samples": 16}, "work_limit"),  # 16 x 17 > 240
    ({"segments": [{"intent": "drnk"}]}, "unknown_intent"),
    ({"segments": [{"intent": "take a sip"}]}, "unknown_intent"),  # segments take vocabulary words
    ({"segments": [{"intent": "lift", "hands": "left"}]}, "extra_forbidden"),
    ({"segments": [{"intent": "place"}, {"intent": "lift"}]}, "chain_place"),
    ({"segments": [{"intent": "place"}]}, "chain_place"),
])
def test_bad_chains_get_a_422_that_says_what_is_accepted(client, change, kind):
    body = {k: v for k, v in {**BODY, **change}.items() if v is not None}
    r = client.post("/v1/motions", json=body)
    assert r.status_code == 422, r.text[:300]
    types = {d["type"] for d in r.json()["details"]}
    assert kind in types, r.text[:500]


def test_place_over_the_api_ends_on_the_table(client):
    r = client.post("/v1/motions", json={**BODY, "segments": [{"intent": "drink"}, {"intent": "place"}]})
    assert r.status_code == 200, r.text[:300]
    doc = r.json()
    assert doc["resolved_intent"] == "drink+place" and doc["segments"][-1]["intent"] == "place"
    sample = doc["samples"][0]
    assert sample["holding"][-1] == "none" and sample["holding"][0] != "none"
    assert abs(sample["object"]["translation"][-1][1] - sample["object"]["translation"][0][1]) < 1e-4  # on its table


def test_offhand_in_a_two_handed_chain_is_a_documented_422(client):
    r = client.post("/v1/motions", json={"segments": [{"intent": "lift", "keyframes": 3},
                                                      {"intent": "offhand", "keyframes": 3}], "object": "bowl"})
    assert r.status_code == 422 and r.json()["details"][0]["type"] == "chain_hands", r.text


def test_the_vocabulary_publishes_the_chain_limits(client):
    limits = client.get("/v1/vocabulary").json()["limits"]
    assert limits["segments"] == {"min": 1, "max": SEGMENTS_MAX}
    assert limits["segment_keyframes"]["max"] == SEGMENT_KEYFRAMES_MAX
    assert limits["chain_keyframes"]["max"] == CHAIN_KEYFRAMES_MAX


def test_the_cli_parses_segments():
    assert parse_segments("lift,drink,pass:20") == [{"intent": "lift"}, {"intent": "drink"},
                                                   {"intent": "pass", "keyframes": 20}]
    import argparse

    for bad in ("lift,,pass", "lift:x"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_segments(bad)
    assert set(INTENTS) >= {"lift", "drink", "pass"}


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*q.shape[:-1], 3, 3).astype(np.float32)


# ---- the generator's chained takes (model_export/synth; a tiny generation) -------------------------------
def test_chain_takes_put_the_main_intent_after_the_lead():
    from model_export.synth.choreography import chain_takes, make_take

    rng = np.random.default_rng(0)
    lead, main = make_take("drink", "mug", rng, 1.0, "right", False), make_take("offhand", "mug", rng, 1.0, "right", False)
    take = chain_takes(lead, main)
    assert take.parts == 2 and take.beats[: len(lead.beats)] == lead.beats
    assert [b.part for b in take.beats[len(lead.beats):]] == [1] * (len(main.beats) - 1)  # its grasp beat dropped
    assert take.switch == (1 + main.switch[0], 1 + main.switch[1]) and take.hands == ("right", "left")
    with pytest.raises(ValueError, match="holds the object in"):  # a chain keeps the lead's hands
        chain_takes(make_take("lift", "mug", rng, 1.0, "left", False), make_take("drink", "mug", rng, 1.0, "right", False))


def test_the_plan_chains_a_fraction_of_takes_with_compatible_leads():
    from model_export.synth.generator import HELDOUT_PAIRS, plan
    from service.vocabulary import PAIRS

    assert all(it["lead"] is None for it in plan(0)[:200])
    half = plan(0, 0.5)
    leads = [it for it in half if it["lead"]]
    assert 0.4 < len(leads) / len(half) < 0.6
    assert [it["lead"] for it in plan(0, 0.5)[:50]] == [it["lead"] for it in half[:50]]  # by index: prefixes agree
    for it in leads:
        assert (it["lead"], it["object"]) in PAIRS and it["lead"] not in ("pass", "offhand")
        assert (it["lead"], it["object"]) not in HELDOUT_PAIRS or it["subject"] == 10


def test_a_tiny_chained_generation_starts_mid_hold_and_does_its_intent(tmp_path):
    from model_export.dataset import load_meta, load_split
    from model_export.synth.check import check_dataset
    from model_export.synth.generator import synth

    meta = synth(tmp_path, seed=0, limit=2, workers=1, chained_fraction=1.0)
    assert meta["chained_fraction"] == 1.0 and meta["chained"] == 2
    key = next(load_split(tmp_path, s) for s in ("train", "val", "test") if (tmp_path / f"{s}.npz").is_file())
    assert (key["lead"] >= 0).all() and key["rot6d"].shape[1:] == (15, 53, 6)
    # frame 0 is where the lead left the body: the object held in the air, not standing on the table
    assert (key["obj_transl"][:, 0, 1] > key["table"][:, 1] + 0.05).all() and (key["contact"][:, 0].sum(-1) > 0).all()
    report = check_dataset(tmp_path, workers=1)
    assert report["sequences"] == 2 and report["semantic_ok_frac"] == 1.0, report["per_intent"]
    assert load_meta(tmp_path)["chained"] == 2


def test_a_chained_lift_rises_from_where_the_lead_left_the_object():
    from model_export.synth.generator import generate_one, plan

    item = {**plan(0)[0], "intent": "lift", "object": "cup", "lead": "drink", "subject": 3, "split": "train"}
    out = generate_one(item, 0)
    y = out["full"]["obj_transl"][:, 1]
    assert y[0] > out["variation"]["table"][1] + 0.1  # it starts near the chest, after drinking
    assert y.max() - y[0] > 0.1  # and lifts it again (the semantic check's rise), not back to the table


def test_the_chain_evaluation_names_the_joint_of_each_join_over_the_ground_truths_step():
    from model_export.evaluate_chains import joint_steps, markdown, step_degrees, summarise

    rot = torch.eye(3).repeat(4, 53, 1, 1)  # (F=4, J, 3, 3): one joint turns 20 degrees between frames 1 and 2
    a = np.radians(20.0)
    rot[2:, 7] = torch.tensor([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]], dtype=torch.float32)
    assert joint_steps(rot).shape == (3, 53)
    np.testing.assert_allclose(step_degrees(rot), [0.0, 20.0, 0.0], atol=1e-3)
    seg = {"intent": "lift", "semantic_ok": True, "frames": [0, 1]}
    chain = {"chain": 3, "intents": ["lift", "drink", "pass"], "served": True, "segments": [seg] * 3, "seconds": 1.0,
             "inner_p99_deg": 2.0, "joins": [{"deg": 5.0, "cm": 1.0, "joint": "hand_r"},
                                             {"deg": 25.0, "cm": 2.0, "joint": "lowerarm_l"}]}
    gt = {"p99_deg": 19.0, "p99_cm": 3.0, "frame_steps": 100}
    s = summarise([chain], gt)
    assert s["joins_over_gt_p99_deg"] == 1
    assert s["joins_over"] == [{"chain": 3, "intents": ["drink", "pass"], "deg": 25.0, "cm": 2.0, "joint": "lowerarm_l"}]
    assert s["failed_segments"] == [] and s["chain_all_ok_frac"] == 1.0
    chain["segments"] = [seg, {**seg, "semantic_ok": False}, seg]
    assert summarise([chain], gt)["failed_segments"] == [{"chain": 3, "intents": ["lift", "drink", "pass"], "segment": 1}]
    text = markdown(s, {"fps": 30, "command": "imos evaluate-chains", "keyframes": 15})
    assert "drink -> pass (lowerarm_l, 25.0 deg)" in text
    assert "not trained on chained takes" in text
    trained = markdown(s, {"fps": 30, "command": "imos evaluate-chains", "keyframes": 15, "chained_fraction": 0.3})
    assert "trained on data with 30% chained takes" in trained
