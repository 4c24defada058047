"""The model that must do its intent: normalisation that is the same in training and serving, the
object carried by the predicted hands (closed loop), free-bits KL, the holding hands in the
condition, and validation served by the runtime itself."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from model_export.closed_loop import ObjectCarry, hand_attachments, object_matrix, object_vector
from model_export.dataset import load_split, save_split
from model_export.losses import JointPositions, free_bits_kl
from model_export.model import build_model, unroll
from model_export.train import TrainConfig, condition, load_data, load_trained, train
from service.vocabulary import INTENTS, OBJECTS
from tests.helpers_dataset import write_random_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, body):
    """Random keyframes; the validation takes' mugs stand at the service's default placement, in the
    right hand, so that the runtime can serve them."""
    from service.grasp import LATERAL, default_placement

    folder = write_random_dataset(tmp_path_factory.mktemp("cl"), n=24, n_val=4, n_frames=6)
    val = load_split(folder, "val")
    for i in range(len(val["intent"])):
        rest = body.rest(torch.as_tensor(val["shape"][i]))
        pos = default_placement(rest, LATERAL["right"] * 0.1).position
        val["obj_transl"][i] += pos.numpy() - val["obj_transl"][i, 0]
        val["object"][i] = OBJECTS.index("mug")
        val["hands"][i] = val["contact"][i] = [0.0, 1.0]
    val["intent"][:2] = [INTENTS.index("drink"), INTENTS.index("lift")]
    save_split(folder, "val", val)
    full = {k: val[k] for k in ("rot6d", "root_transl", "obj_transl", "obj_rot6d", "contact")}
    save_split(folder, "val", full, full=True)
    return folder


@pytest.fixture(scope="module")
def data(dataset, body):
    from model_export.train import add_joints

    splits, info = load_data(dataset)
    joints = JointPositions(body, torch.as_tensor(info["shapes"], dtype=torch.float32))
    add_joints(splits["train"], joints)
    return splits["train"], joints


def test_layernorm_steps_agree_in_training_and_eval_mode():
    """The first model's BatchNorm served other statistics than it trained with; now a step is one
    function: a training-mode forward equals the eval-mode rollout."""
    torch.manual_seed(0)
    model = build_model("tiny", text_dim=12, zero_init_out=False)
    b, n = 5, 6
    phi = torch.randn(b, model.cfg.phi_dim)
    pose = torch.randn(b, n, 22, 6)
    root, obj = torch.randn(b, n, 3), torch.randn(b, n, 9)
    noise = torch.randn(b, n - 1, model.cfg.arm_latent + model.cfg.body_latent)
    with torch.no_grad():
        model.eval()
        served = unroll(model, phi, pose, root, obj, noise=noise)
        model.train()
        trained = unroll(model, phi, pose, root, obj, noise=noise)
    for name in ("pose", "root", "contact"):
        assert torch.allclose(served[name], trained[name], atol=1e-5), name
    assert all(not isinstance(m, torch.nn.BatchNorm1d) for m in model.modules())


def test_the_carried_object_follows_the_predicted_hand(data):
    train_d, joints = data
    batch = {k: v[:6].clone() for k, v in train_d.items()}
    batch["contact"][:2] = 0.0  # two takes where no hand holds (the object stays on the table)
    carry = ObjectCarry(joints, batch)
    t = 3
    held = (batch["contact"][:, t] > 0.5).any(-1)
    assert held.tolist() == [False, False, True, True, True, True]
    # On the data's own hands the carried object is the data's object.
    same = carry(t, batch["pose"][:, t], batch["root"][:, t])
    assert torch.allclose(same, batch["obj"][:, t], atol=1e-4)
    # Moving the body moves a held object with it, by the same offset; an unheld one stays.
    shift = torch.tensor([0.1, 0.0, -0.05])
    moved = carry(t, batch["pose"][:, t], batch["root"][:, t] + shift)
    assert torch.allclose(moved[held, :3], batch["obj"][held, t, :3] + shift, atol=1e-4)
    assert torch.allclose(moved[~held], batch["obj"][~held, t])


def test_attachments_invert_the_hand_transforms(data):
    train_d, joints = data
    hands = joints.hands(train_d["rest_idx"][:3], train_d["pose"][:3], train_d["root"][:3])
    back = hands @ hand_attachments(joints, {k: v[:3] for k, v in train_d.items()})
    assert torch.allclose(object_vector(back[:, :, 1]), train_d["obj"][:3], atol=1e-4)
    assert torch.allclose(object_matrix(train_d["obj"][:3]), back[:, :, 0], atol=1e-4)


def test_closed_loop_training_feeds_back_the_carried_object(data):
    """With the model's own past (p_own = 1) the object fed back is not the data's path."""
    train_d, joints = data
    torch.manual_seed(0)
    model = build_model("tiny", text_dim=12, zero_init_out=False)
    batch = {k: v[:8] for k, v in train_d.items()}
    table = torch.randn(len(INTENTS), 12)
    phi = condition(model, batch, table)
    seen = []
    original_step = model.step

    def spy(phi, past_pose, past_obj, past_root, target=None, unit=None, progress=None):
        seen.append(past_obj[:, -1].clone())
        return original_step(phi, past_pose, past_obj, past_root, target, unit, progress)

    model.step = spy
    gen = torch.Generator().manual_seed(0)
    unroll(model, phi, batch["pose"], batch["root"], batch["obj"], batch["contact"], p_own=1.0, posterior=True,
           generator=gen, carry=ObjectCarry(joints, batch))
    held = (batch["contact"][:, 1] > 0.5).any(-1)
    assert not torch.allclose(seen[1][held], batch["obj"][held, 1], atol=1e-3)  # frame 1 fed to frame 2
    seen.clear()
    unroll(model, phi, batch["pose"], batch["root"], batch["obj"], batch["contact"], p_own=0.0, posterior=True,
           generator=gen, carry=ObjectCarry(joints, batch))
    assert torch.allclose(seen[1], batch["obj"][:, 1])  # teacher forcing: the data's path


def test_free_bits_floor_the_kl_per_dimension():
    kl = torch.zeros(4, 3, 10, requires_grad=True)
    with torch.no_grad():
        kl[..., :5] += 2.0  # five dimensions above a floor of 8 / 10 nats, five below
    term = free_bits_kl(kl, 8.0)
    assert float(term.detach()) == pytest.approx(5 * 2.0 + 5 * 0.8)
    term.backward()
    assert (kl.grad[..., :5] > 0).all() and (kl.grad[..., 5:] == 0).all()
    assert float(free_bits_kl(kl.detach(), 0.0)) == pytest.approx(10.0)


def test_the_holding_hands_change_the_condition():
    torch.manual_seed(0)
    model = build_model("tiny", text_dim=12, zero_init_out=False).eval()
    onehot, text, shape = torch.eye(51)[:1].repeat(2, 1), torch.randn(1, 12).repeat(2, 1), torch.rand(1, 6).repeat(2, 1)
    phi = model.encoder(onehot, text, shape, torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
    assert not torch.allclose(phi[0], phi[1])


def test_training_selects_on_validation_served_by_the_runtime(dataset, tmp_path, body):
    cfg = TrainConfig(epochs=2, size="tiny", text_encoder="random", batch_size=8, ss_start=0.0, ss_end=0.5,
                      val_every=1, val_limit=3)
    run = train(dataset, tmp_path / "run", cfg, progress=False, body=body)
    _, meta = load_trained(tmp_path / "run" / "best.pt")
    served = meta["metrics"]["served"]
    assert meta["metrics"]["selected_on"] == "served score"
    assert served["takes"] + served["unserved"] == 3 and served["takes"] >= 1
    assert 0.0 <= served["semantic_ok"] <= 1.0 and np.isfinite(served["mpjpe_mm"]) and served["mpjpe_mm"] > 0
    assert served["score"] == pytest.approx(served["mpjpe_mm"] + 100 * (1 - served["semantic_ok"]))
    assert run["best_val"] == pytest.approx(served["score"])


def test_seed_rows_get_a_mean_and_sd_over_their_seeds():
    from model_export.evaluate import add_seed_means

    rows = {"ours": {"mpjpe": {"mean": 20.0}}, "ours@seed0": {"mpjpe": {"mean": 24.0}},
            "no-attention@seed0": {"mpjpe": {"mean": 50.0}}, "no-attention@seed1": {"mpjpe": {"mean": 60.0}}}
    add_seed_means(rows, own_seed={"ours": "seed1"})
    assert rows["no-attention"]["seeds"] == ["seed0", "seed1"]
    assert rows["no-attention"]["mpjpe"]["mean"] == pytest.approx(55.0)
    assert rows["no-attention"]["mpjpe"]["sd"] == pytest.approx(np.std([50, 60], ddof=1))
    assert rows["ours-seeds"]["seeds"] == ["seed0", "seed1"]  # the committed model is seed 1 of its run
    assert rows["ours-seeds"]["mpjpe"]["mean"] == pytest.approx(22.0)


def test_the_object_loss_sees_a_wrist_turn_that_moves_no_core_joint(data):
    """The wrist's own rotation moves none of the 23 core joints, so the joint loss is blind to it;
    the carried-object loss is zero on the data's own pose and grows with the turn."""
    from model_export.losses import carried_object_error
    from service.body.rotations import matrix_to_rot6d, rot6d_to_matrix
    from service.body.skeleton import ARM_IDX, BODY_IDX, JOINT_INDEX

    train_d, joints = data
    batch = {k: v[:6].clone() for k, v in train_d.items()}
    batch["contact"][:] = torch.tensor([0.0, 1.0])
    batch["attach"] = hand_attachments(joints, batch)
    batch["obj_matrix"] = object_matrix(batch["obj"])
    exact = {"pose": batch["pose"][:, 1:], "root": batch["root"][:, 1:]}
    assert float(carried_object_error(exact, batch, joints)) < 1e-6

    col = (ARM_IDX + BODY_IDX).index(JOINT_INDEX["hand_r"])
    errors = []
    for deg in (20.0, 60.0):
        a = torch.deg2rad(torch.tensor(deg))
        turn = torch.tensor([[1.0, 0, 0], [0, torch.cos(a), -torch.sin(a)], [0, torch.sin(a), torch.cos(a)]])
        pose = exact["pose"].clone()
        pose[:, :, col] = matrix_to_rot6d(rot6d_to_matrix(pose[:, :, col]) @ turn)
        turned = {"pose": pose, "root": exact["root"]}
        assert torch.allclose(joints(batch["rest_idx"], pose, exact["root"]),
                              joints(batch["rest_idx"], exact["pose"], exact["root"]), atol=1e-5)
        errors.append(float(carried_object_error(turned, batch, joints)))
    assert 0.005 < errors[0] < errors[1]


def test_intent_balancing_draws_rare_intents_more_often():
    from model_export.train import batches, intent_weights

    data = {"intent": torch.tensor([0] * 90 + [1] * 10)}
    assert intent_weights(data, 0.0) is None
    w = intent_weights(data, 1.0)
    gen = torch.Generator().manual_seed(0)
    assert len(torch.cat(batches(100, 10, gen, w))) == 100  # an epoch keeps its size
    picks = torch.cat([torch.cat(batches(100, 10, gen, w)) for _ in range(20)])
    rare = float((data["intent"][picks] == 1).float().mean())
    assert 0.4 < rare < 0.6  # balance 1: each intent half the draws, against 0.1 in the data


def test_validation_leaves_out_chained_takes(tmp_path, body, landmarks):
    """A chained take starts where another intent left the body: no request asks for that start,
    so the runtime validation (and best-epoch selection) serves only the takes that start at a grasp."""
    from model_export.validate import RuntimeValidator

    folder = write_random_dataset(tmp_path, n=8, n_val=10, n_frames=6)
    val = load_split(folder, "val")
    val["lead"] = np.array([-1, 3, -1, -1, 7, -1, 2, -1, -1, -1], np.int64)
    save_split(folder, "val", val)
    every = RuntimeValidator(folder, body, landmarks, limit=None)
    assert len(every) == 7 and (every.key["lead"] < 0).all()
    assert np.array_equal(every.key["intent"], val["intent"][val["lead"] < 0])
    some = RuntimeValidator(folder, body, landmarks, limit=3)
    assert len(some) == 3 and (some.key["lead"] < 0).all()


def test_the_wrist_weight_adds_the_forearm_and_hand_rotations_only():
    from model_export.losses import LossWeights, WRIST_POSE_COLUMNS, imos_loss
    from service.body.skeleton import ARM_IDX, BODY_IDX, JOINT_INDEX

    g = torch.Generator().manual_seed(0)
    b, t = 3, 5
    pose = torch.randn(b, t, 22, 6, generator=g)
    batch = {"pose": pose, "root": torch.zeros(b, t, 3), "contact": torch.zeros(b, t, 2)}
    out = {"pose": pose[:, 1:].clone(), "prev_pose": pose[:, :-1], "root": torch.zeros(b, t - 1, 3),
           "contact": torch.zeros(b, t - 1, 2), "kl": torch.zeros(b, t - 1, 4)}
    out["pose"][:, :, (ARM_IDX + BODY_IDX).index(JOINT_INDEX["upperarm_r"])] += 0.5  # not a wrist joint
    _, plain = imos_loss(out, batch, LossWeights(wrist=1.0, free_bits=0.0), None)
    assert plain["wrist"] == 0.0
    out["pose"][:, :, WRIST_POSE_COLUMNS[3]] += 0.4  # hand_r
    total, terms = imos_loss(out, batch, LossWeights(wrist=2.0, free_bits=0.0), None)
    total0, _ = imos_loss(out, batch, LossWeights(wrist=0.0, free_bits=0.0), None)
    assert abs(terms["wrist"] - 0.4 / 4) < 1e-6 and abs(float(total - total0) - 2.0 * terms["wrist"]) < 1e-5
