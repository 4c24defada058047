"""The object optimizer: kinematics and energy model, rigid recovery, two hands, offhand, degenerate input.

Scenes are built from the body model: a water bottle in the right hand (rest arm pose, no IK),
and, for two hands, one IK solve putting both palms on a 12 cm cube. Motions are rigid body
motions (pelvis, root) plus arm joint rotations, so the expected answers are known.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch

from service.body.skeleton import FINGER_JOINTS, JOINT_INDEX
from service.optimizer import ObjectOptimizer, Weights, quality
from benchmarks import optimizer as bench
from service.optimizer.energy import HandRig, distance_energy, grasp_model, pair_distances

J = JOINT_INDEX
FID = [J[n] for n in FINGER_JOINTS]


# ---------------------------------------------------------------------------------------------
# scene helpers
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def rest(body):
    from service.body.shape import shape_vector

    return body.rest(shape_vector())


@pytest.fixture(scope="session")
def bottle():
    return bench.object_mesh("waterbottle")


@pytest.fixture(scope="session")
def cube():
    return bench.object_mesh("cubelarge")


def _rot(rotvec) -> torch.Tensor:
    return roma.rotvec_to_rotmat(torch.as_tensor(rotvec, dtype=torch.float32))


def _world(body, rest, rotations: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
    """rotations (T, J, 3, 3), root (T, 3) -> (T, J, 4, 4)."""
    return body.forward_kinematics(rest, rotations[:, None], root[:, None])[:, 0]


def _scene(body, landmarks, rest, mesh, rotations, root, pose, holding, prob=None, fingers=None):
    fingers = torch.eye(3).expand(30, 3, 3).clone() if fingers is None else fingers
    rotations = rotations.clone()
    rotations[:, FID] = fingers
    return bench.Scene(name="test", body=body, landmarks=landmarks, rest=rest, mesh_vertices=mesh[0],
                       mesh_faces=mesh[1], rotations=rotations, root=root, world=_world(body, rest, rotations, root),
                       grasp_fingers=fingers, object_pose=pose.float(), holding=torch.tensor(holding), contact_prob=prob)


def _bottle_in_right_hand(body, landmarks, rest, bottle, arm0=None):
    rot0 = torch.eye(3).expand(body.num_joints, 3, 3).clone()
    if arm0 is not None:
        for name, rv in arm0.items():
            rot0[J[name]] = _rot(rv)
    world0 = _world(body, rest, rot0[None], torch.zeros(1, 3))[0]
    frame = bench._palm_frames(body, landmarks, rest, world0, ["right"])["right"]
    pose = bench._place(frame, bench._library("waterbottle"), "body", 0.038, 0.09)
    return rot0, pose


def _pose_error(a: torch.Tensor, b: torch.Tensor) -> tuple[float, float]:
    """Largest translation (m) and rotation (deg) difference between pose stacks (..., 4, 4)."""
    dt = (a[..., :3, 3].double() - b[..., :3, 3].double()).norm(dim=-1).max()
    rel = a[..., :3, :3].double().transpose(-1, -2) @ b[..., :3, :3].double()
    ang = roma.rotmat_to_rotvec(rel).norm(dim=-1).max()
    return float(dt), float(torch.rad2deg(ang))


@pytest.fixture(scope="session")
def two_hand_pose(body, landmarks, rest):
    """Arm rotations with both palms facing each other on either side of a 12 cm cube."""
    half = 0.064
    n_l, n_r, up = (-1.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    rot, _ = bench._arm_ik(body, landmarks, rest, {"left": ((half, 1.0, 0.38), n_l, up),
                                                   "right": ((-half, 1.0, 0.38), n_r, up)})
    world0 = _world(body, rest, rot[None], torch.zeros(1, 3))[0]
    fr = bench._palm_frames(body, landmarks, rest, world0, ["left", "right"])
    pose = torch.eye(4, dtype=torch.float64)
    pose[:3, 3] = 0.5 * (fr["left"][0] + fr["right"][0]).double() - torch.tensor([0.0, 0.06, 0.0], dtype=torch.float64)
    return rot, pose


def _run(scene, **kwargs):
    opt = ObjectOptimizer(scene.body, scene.landmarks, scene.mesh_vertices, scene.mesh_faces, **kwargs)
    state, results = bench.run_optimizer(scene, opt)
    poses = torch.stack([scene.object_pose] + [r.object_pose[0] for r in results]).double()
    return opt, state, results, poses


# ---------------------------------------------------------------------------------------------
# kinematics and the energy model
# ---------------------------------------------------------------------------------------------


def test_hand_rig_matches_body_skinning_and_its_jacobian(body, landmarks, rest):
    torch.manual_seed(0)
    rig = HandRig(body, landmarks.hand_vertices_sparse)
    hr = rig.prepare(rest)
    rot = _rot(0.3 * torch.randn(body.num_joints, 3))
    world = _world(body, rest, rot[None], torch.tensor([[0.1, 0.0, 0.2]])).double()
    fingers = rot[FID].double().view(1, 2, 15, 3, 3)
    fixed = world[:, rig.fixed_idx]
    ev = rig.evaluate(hr, fixed, fingers, [0, 1])
    ref = torch.stack([body.skin(rest, world.float(), rig.vertex_ids[s]) for s in range(2)], 1)
    assert (ev.vertices - ref).abs().max() < 1e-5
    # the hand-frame linearisation reproduces the vertices and the (world) finger Jacobian
    qh, dh = rig.hand_frame_eval(hr, torch.nn.functional.pad(fingers, (0, 1, 0, 1)) + torch.eye(4)[3:].T @ torch.eye(4)[3:],
                                 slice(None))
    assert (qh @ rig.stack_fixed(fixed) - ev.vertices).abs().max() < 1e-9
    r_hand = fixed[:, :, rig.hand_slot, :3, :3]
    assert (dh @ r_hand.transpose(-1, -2)[:, :, None] - ev.dh).abs().max() < 1e-6
    # the Jacobian against finite differences of the hinge angles
    eps = 1e-6
    for k in (0, 4, 13):
        th = torch.zeros(15, 1, dtype=torch.float64)
        th[k] = eps
        axes = hr.axes[0, 1]
        d = fingers[:, 1:] @ roma.rotvec_to_rotmat((th[..., None] * axes).sum(-2))[None, None]
        h1 = rig.evaluate(hr, fixed[:, 1:], d, [1], jacobian=False).vertices
        fd = (h1 - ev.vertices[:, 1:]) / eps
        assert (fd[0, 0] - ev.dh[0, 1, k]).abs().max() < 1e-5


def test_grasp_model_matches_the_exact_distance_energy(body, landmarks, rest, bottle):
    rot0, pose = _bottle_in_right_hand(body, landmarks, rest, bottle)
    rig = HandRig(body, landmarks.hand_vertices_sparse)
    hr = rig.prepare(rest)
    world = _world(body, rest, rot0[None], torch.zeros(1, 3)).double()
    h = rig.evaluate(hr, world[:, rig.fixed_idx[1:]], torch.eye(3, dtype=torch.float64).expand(1, 1, 15, 3, 3),
                     [1], jacobian=False).vertices
    y = (h - pose[:3, 3]) @ pose[:3, :3]  # object frame
    obj = bottle[0]
    gm = grasp_model(y, obj, tau=0.02, lambda_d=1.0, lambda_c=0.0)
    d0 = pair_distances(y[0, 0], obj)
    torch.manual_seed(1)
    for scale in (1e-3, 3e-3):
        dz = scale * torch.randn_like(y)
        exact = float(distance_energy(y[0, 0] + dz[0, 0], obj, d0))
        model = float(((gm.metric_d * dz[..., None, :]).sum(-1) * dz).sum())
        assert model == pytest.approx(exact, rel=0.05)
    assert float(gm.num_contacts[0, 0]) > 0
    assert float(gm.min_distance[0, 0]) < 0.02


# ---------------------------------------------------------------------------------------------
# behaviour
# ---------------------------------------------------------------------------------------------


def test_recovers_a_rigid_hand_motion(body, landmarks, rest, bottle):
    """Body turns and walks, the arm swings (the hand's own joint fixed): the hand moves rigidly,
    so the object must stay attached to it: under 1 mm and 1 degree."""
    rot0, pose = _bottle_in_right_hand(body, landmarks, rest, bottle)
    frames = 10
    rots, root = [], []
    for t in range(frames):
        r = rot0.clone()
        r[J["pelvis"]] = _rot([0.0, 0.08 * t, 0.02 * t])
        r[J["upperarm_r"]] = _rot([0.06 * t, 0.0, -0.04 * t])
        r[J["lowerarm_r"]] = _rot([0.0, 0.0, 0.05 * t])
        rots.append(r)
        root.append(torch.tensor([0.03 * t, 0.0, 0.05 * t]))
    scene = _scene(body, landmarks, rest, bottle, torch.stack(rots), torch.stack(root), pose, [False, True])
    _, _, results, poses = _run(scene)
    hand = scene.world[:, J["hand_r"]].double()
    expected = hand @ torch.linalg.inv(hand[0]) @ pose
    dt, da = _pose_error(poses, expected)
    assert dt < 1e-3 and da < 1.0, (dt, da)
    for r in results:
        assert r.flags[0] == [] and r.holding[0].tolist() == [False, True]
        assert all(math.isfinite(float(v[0])) for v in r.energies.values())
    # the fingers did not need to move
    assert (torch.stack([r.fingers[0] for r in results]) - scene.grasp_fingers).abs().max() < 1e-3


def test_object_follows_a_bending_wrist_like_least_squares(body, landmarks, rest, bottle):
    """A non-rigid hand (the wrist bends, so forearm-weighted hand vertices move against the rest):
    the optimizer reaches the authors' formulation's E_d (scipy least_squares, all pairs)."""
    rot0, pose = _bottle_in_right_hand(body, landmarks, rest, bottle)
    rots = []
    for t in range(3):
        r = rot0.clone()
        r[J["hand_r"]] = _rot([0.25 * t, 0.1 * t, 0.0])
        r[J["upperarm_r"]] = _rot([0.1 * t, 0.0, 0.0])
        rots.append(r)
    scene = _scene(body, landmarks, rest, bottle, torch.stack(rots), torch.zeros(3, 3), pose, [False, True])
    _, _, results, poses = _run(scene)
    fingers = torch.stack([scene.grasp_fingers] + [r.fingers[0] for r in results])
    hands = bench.hand_vertices(scene, scene.world, fingers)
    d0 = bench.grasp_distances(scene, hands[0], poses[0].double())[None]
    hold = scene.holding[None].expand(2, 2)
    ed = bench.exact_energy(scene, hands[1:], poses[1:], hold, d0)
    ref_poses, _ = bench.least_squares_reference(scene)
    ref_hands = bench.hand_vertices(scene, scene.world, scene.grasp_fingers[None].expand(3, -1, -1, -1))
    ed_ref = bench.exact_energy(scene, ref_hands[1:], ref_poses[1:], hold, d0)
    assert float(ed_ref.mean()) > 0
    assert float(ed.mean()) <= 1.05 * float(ed_ref.mean())
    dt, da = _pose_error(poses[1:], ref_poses[1:])
    assert dt < 3e-3 and da < 3.0


def test_two_handed_object_stays_between_both_hands(body, landmarks, rest, cube, two_hand_pose):
    rot0, pose = two_hand_pose
    frames = 10
    rots, root = [], []
    for t in range(frames):
        r = rot0.clone()
        r[J["pelvis"]] = _rot([0.0, 0.05 * t, 0.0]) @ rot0[J["pelvis"]]
        # the hands do not move quite rigidly together: the left shoulder drifts
        r[J["upperarm_l"]] = rot0[J["upperarm_l"]] @ _rot([0.004 * t, 0.0, 0.006 * t])
        rots.append(r)
        root.append(torch.tensor([0.0, 0.0, 0.04 * t]))
    scene = _scene(body, landmarks, rest, cube, torch.stack(rots), torch.stack(root), pose, [True, True])
    _, _, results, poses = _run(scene)
    centre = cube[0].mean(0).double()
    c_world = (poses[:, :3, :3] @ centre + poses[:, :3, 3])  # (T, 3)
    frs = [bench._palm_frames(body, landmarks, rest, scene.world[t], ["left", "right"]) for t in range(frames)]
    a = torch.stack([fr["left"][0].reshape(3) for fr in frs]).double()
    b = torch.stack([fr["right"][0].reshape(3) for fr in frs]).double()
    ab = b - a
    s = ((c_world - a) * ab).sum(-1) / (ab * ab).sum(-1)
    off_axis = (c_world - (a + s[:, None] * ab)).norm(dim=-1)
    assert bool(((s > 0.35) & (s < 0.65)).all()), s
    assert float(off_axis.max()) < 0.03
    drift = (a - b).norm(dim=-1)
    assert abs(float(drift[-1] - drift[0])) > 0.003  # the hands really did move relative to each other
    for r in results:
        assert r.holding[0].tolist() == [True, True]
        assert torch.isfinite(r.object_pose).all() and torch.isfinite(r.fingers).all()


def test_offhand_transfer_is_continuous(body, landmarks, rest, cube, two_hand_pose):
    """The cube passes from the right hand to the left: the switch follows the contact prediction
    (with hysteresis), the path has no jump, and afterwards the cube rides with the left hand."""
    rot0, pose = two_hand_pose
    frames = 12
    rots, root = [], []
    for t in range(frames):
        r = rot0.clone()
        r[J["pelvis"]] = _rot([0.0, 0.04 * t, 0.0]) @ rot0[J["pelvis"]]
        if t > 5:  # the right arm lets go and drops away
            r[J["upperarm_r"]] = rot0[J["upperarm_r"]] @ _rot([0.0, 0.0, -0.12 * (t - 5)])
        rots.append(r)
        root.append(torch.tensor([0.0, 0.0, 0.03 * t]))
    f = torch.arange(frames, dtype=torch.float32)
    prob = torch.stack([torch.sigmoid(3.0 * (f - 3.5)), 1 - torch.sigmoid(3.0 * (f - 4.5))], 1)  # [left, right]
    scene = _scene(body, landmarks, rest, cube, torch.stack(rots), torch.stack(root), pose, [False, True], prob)
    _, _, results, poses = _run(scene)
    switches = [(t + 1, fl) for t, r in enumerate(results) for fl in r.flags[0] if fl.startswith("switched_hand@")]
    assert len(switches) == 1
    k = switches[0][0]
    assert switches[0][1] == f"switched_hand@{k}"
    assert 4 <= k <= 6  # right < 0.4 and left > 0.6 from frame 5 on; two frames of hysteresis
    holding = [r.holding[0].tolist() for r in results]
    assert all(h == [False, True] for h in holding[:k - 1]) and all(h == [True, False] for h in holding[k - 1:])
    # continuity: no step of the object is much larger than the hands' own steps
    step = (poses[1:, :3, 3] - poses[:-1, :3, 3]).norm(dim=-1)
    hl = scene.world[:, J["hand_l"], :3, 3].double()
    hand_step = (hl[1:] - hl[:-1]).norm(dim=-1)
    assert float((step - hand_step).max()) < 0.005
    # after the switch the cube rides rigidly with the left hand (which moves rigidly)
    hand_l = scene.world[:, J["hand_l"]].double()
    rel = torch.linalg.inv(hand_l[k - 1:]) @ poses[k - 1:].double()
    dt, da = _pose_error(rel, rel[:1].expand_as(rel))
    assert dt < 1e-3 and da < 1.0
    assert float(poses[-1, 1, 3] - poses[0, 1, 3]) > -0.05  # not dropped with the right hand


def test_offhand_is_taken_over_while_both_hands_hold(body, landmarks, rest, cube, two_hand_pose):
    """The data hands over with both hands on the object for two keyframes, the holder letting go
    after: the receiving hand takes the object once its own probability is high, within that overlap,
    not only after the holder's falls (by then the receiving hand had moved on)."""
    rot0, pose = two_hand_pose
    frames = 12
    rots = torch.stack([rot0.clone() for _ in range(frames)])
    f = torch.arange(frames, dtype=torch.float32)
    prob = torch.stack([torch.sigmoid(3.0 * (f - 3.5)), 1 - torch.sigmoid(3.0 * (f - 8.5))], 1)  # both high 4-8
    scene = _scene(body, landmarks, rest, cube, rots, torch.zeros(frames, 3), pose, [False, True], prob)
    _, _, results, _ = _run(scene)
    switches = [t + 1 for t, r in enumerate(results) for fl in r.flags[0] if fl.startswith("switched_hand@")]
    assert len(switches) == 1 and 4 <= switches[0] <= 6  # the holder's probability is still above 0.9


# ---------------------------------------------------------------------------------------------
# degenerate input
# ---------------------------------------------------------------------------------------------


def _finite(result) -> bool:
    ok = torch.isfinite(result.object_pose).all() and torch.isfinite(result.fingers).all()
    return bool(ok) and all(bool(torch.isfinite(v).all()) for v in result.energies.values())


def test_degenerate_inputs_give_flags_not_nan(body, landmarks, rest, bottle):
    rot0, pose = _bottle_in_right_hand(body, landmarks, rest, bottle)
    rots = torch.stack([rot0.clone() for _ in range(4)])
    for t in range(4):
        rots[t, J["pelvis"]] = _rot([0.0, 0.05 * t, 0.0])
    scene = _scene(body, landmarks, rest, bottle, rots, torch.zeros(4, 3), pose, [False, True])
    opt = ObjectOptimizer(body, landmarks, bottle[0], bottle[1])
    b = 5
    world = scene.world[:, None].repeat(1, b, 1, 1, 1)  # (T, B, J, 4, 4)
    poses = scene.object_pose[None].repeat(b, 1, 1)
    poses[1, 0, 3] = float("nan")  # 1: NaN from upstream at the grasp
    normal = bench._palm_frames(body, landmarks, rest, scene.world[0], ["right"])["right"][1].reshape(3)
    poses[2, :3, 3] += 0.4 * normal  # 2: hand far from the object
    poses[3, :3, 3] += 0.03 * normal  # 3: near, but no vertex pair within tau
    holding = torch.tensor([[False, True]] * b)
    holding[4] = False  # 4: nobody holds it
    fingers = scene.grasp_fingers[None].repeat(b, 1, 1, 1)
    state = opt.start(rest, world[0], fingers, poses, holding)
    world[2, 0, J["hand_r"], 0, 0] = float("nan")  # frame 2, sample 0: NaN joints
    prob = torch.tensor([[0.1, 0.9]] * b)
    prob[0] = float("nan")
    results = [opt.step(state, world[t], prob if t == 1 else None) for t in range(1, 4)]
    for r in results:
        assert _finite(r)
        assert r.holding[2].tolist() == [False, True]
    r1, r2, r3 = results
    assert "nan_input" in r1.flags[0]  # NaN contact probability
    assert "nan_input" in r2.flags[0]
    assert torch.equal(r2.object_pose[0], r1.object_pose[0])  # kept its last pose
    assert r3.flags[0] == []  # and carried on
    for r in results:
        assert "nan_input" in r.flags[1] and "not_held" in r.flags[1]
        assert "hand_far_from_object" in r.flags[2] and "no_contact_pairs" in r.flags[2]
        assert "no_contact_pairs" in r.flags[3] and "hand_far_from_object" not in r.flags[3]
        assert r.flags[4] == ["not_held"]
        assert torch.equal(r.object_pose[4], scene.object_pose)  # an object nobody holds stays put
    # a degenerate grasp still follows the hand (by its distances), it is not dropped
    hand = scene.world[:, J["hand_r"]].double()
    expected = hand[3] @ torch.linalg.inv(hand[0]) @ poses[2].double()
    assert _pose_error(r3.object_pose[2], expected)[0] < 2e-3


def test_all_nan_sequence_and_empty_holding(body, landmarks, rest, bottle):
    opt = ObjectOptimizer(body, landmarks, bottle[0], bottle[1])
    nan = torch.full((1, body.num_joints, 4, 4), float("nan"))
    state = opt.start(rest, nan, torch.full((1, 30, 3, 3), float("nan")), torch.full((1, 4, 4), float("nan")),
                      torch.tensor([[True, True]]))
    for _ in range(2):
        r = opt.step(state, nan, torch.tensor([[float("nan"), 0.5]]))
        assert _finite(r) and "nan_input" in r.flags[0] and "not_held" in r.flags[0]
        assert torch.allclose(r.object_pose[0], torch.eye(4))


# ---------------------------------------------------------------------------------------------
# options and batching
# ---------------------------------------------------------------------------------------------


def test_batch_matches_single_and_options_work(body, landmarks, rest, bottle):
    rot0, pose = _bottle_in_right_hand(body, landmarks, rest, bottle)
    rots = []
    for t in range(4):
        r = rot0.clone()
        r[J["hand_r"]] = _rot([0.15 * t, 0.0, 0.05 * t])
        r[J["upperarm_r"]] = _rot([0.1 * t, 0.0, 0.0])
        rots.append(r)
    scene = _scene(body, landmarks, rest, bottle, torch.stack(rots), torch.zeros(4, 3), pose, [False, True])
    opt = ObjectOptimizer(body, landmarks, bottle[0], bottle[1])
    _, single = bench.run_optimizer(scene, opt)
    _, double = bench.run_optimizer(scene, opt, batch=2)
    for a, b2 in zip(single, double):
        assert (b2.object_pose - a.object_pose).abs().max() < 1e-6
        assert (b2.fingers[1] - a.fingers[0]).abs().max() < 1e-6
    # all finger DoF, and a strong E_r (the object then lags behind the hand)
    _, _, _, full = _run(scene, finger_dof="full")
    _, _, _, hinge = _run(scene)
    assert _pose_error(full, hinge)[0] < 2e-3
    _, _, _, stiff = _run(scene, weights={"lambda_r": 1e6})
    moved = (hinge[-1, :3, 3] - hinge[0, :3, 3]).norm()
    lag = (stiff[-1, :3, 3] - stiff[0, :3, 3]).norm()
    assert float(lag) < 0.5 * float(moved)
    assert Weights(lambda_c=0.1).lambda_c == 0.1


# ---------------------------------------------------------------------------------------------
# quality measures
# ---------------------------------------------------------------------------------------------


def test_quality_measures(cube):
    v, f = cube  # 12 cm cube, base at y = 0
    pose = torch.eye(4, dtype=torch.float64)
    pose[:3, 3] = torch.tensor([1.0, 0.5, 0.0], dtype=torch.float64)
    inside = torch.tensor([[1.0, 0.5 + 0.06, 0.05]], dtype=torch.float64)  # 1 cm inside the +z face
    outside = torch.tensor([[1.0, 0.5 + 0.06, 0.08], [1.0, 0.5 + 0.06, 0.09]], dtype=torch.float64)  # 2, 3 cm out
    q = quality.frame_quality(torch.cat([inside, outside])[None], pose[None], v, f)
    assert float(q["penetration"][0]) == pytest.approx(0.01, abs=1e-4)
    assert float(q["contact"][0]) == 0.0
    q2 = quality.frame_quality(outside[None], pose[None], v, f)
    assert float(q2["contact"][0]) == pytest.approx(0.02, abs=1e-4) and float(q2["penetration"][0]) == 0.0
    # jitter: zero for constant velocity, a jump shows in the largest step
    poses = torch.eye(4, dtype=torch.float64).repeat(6, 1, 1)
    poses[:, 0, 3] = torch.arange(6, dtype=torch.float64) * 0.01
    jit = quality.object_jitter(poses)
    assert float(jit["translation"]) < 1e-12 and float(jit["max_step_translation"]) == pytest.approx(0.01)
    poses[3, 0, 3] += 0.05
    assert float(quality.object_jitter(poses)["translation"]) > 0.01


def test_benchmark_reports_every_key_it_promises():
    """`imos bench`'s optimizer section, run on a short scene: each promised key comes out finite,
    and the optimizer lands within reach of its least-squares reference."""
    res = bench.evaluate_scene(bench.make_scene("single", frames=3), repeats=1)
    missing = set(bench.REPORT_KEYS) - set(res)
    assert not missing, missing
    assert all(np.isfinite(res[k]) for k in bench.REPORT_KEYS)
    assert res["pose_vs_least_squares_mm"] < 10.0


def test_offhand_in_a_mixed_batch(body, landmarks, rest, cube, two_hand_pose):
    """Two samples, only the first hands over: each follows its own hand, as when run alone."""
    rot0, pose = two_hand_pose
    frames = 9
    rots = []
    for t in range(frames):
        r = rot0.clone()
        if t > 4:
            r[J["upperarm_r"]] = rot0[J["upperarm_r"]] @ _rot([0.0, 0.0, -0.1 * (t - 4)])
        rots.append(r)
    f = torch.arange(frames, dtype=torch.float32)
    prob = torch.stack([torch.sigmoid(3.0 * (f - 2.5)), 1 - torch.sigmoid(3.0 * (f - 3.5))], 1)
    scene = _scene(body, landmarks, rest, cube, torch.stack(rots), torch.zeros(frames, 3), pose, [False, True], prob)
    opt = ObjectOptimizer(body, landmarks, cube[0], cube[1])
    _, alone = bench.run_optimizer(scene, opt)
    w = scene.world
    state = opt.start(rest, w[:1].expand(2, -1, -1, -1), scene.grasp_fingers[None].expand(2, -1, -1, -1),
                      scene.object_pose[None].expand(2, -1, -1), torch.tensor([[False, True]] * 2))
    keep = torch.tensor([[0.05, 0.95]])
    mixed = [opt.step(state, w[t:t + 1].expand(2, -1, -1, -1), torch.cat([prob[t:t + 1], keep])) for t in range(1, frames)]
    for a, m in zip(alone, mixed):
        assert (m.object_pose[0] - a.object_pose[0]).abs().max() < 1e-4
        assert m.holding[0].tolist() == a.holding[0].tolist() and m.holding[1].tolist() == [False, True]
        assert _finite(m)
    assert alone[-1].holding[0].tolist() == [True, False]
    hand_r = w[:, J["hand_r"]].double()
    expected = hand_r[-1] @ torch.linalg.inv(hand_r[0]) @ scene.object_pose.double()
    assert _pose_error(mixed[-1].object_pose[1], expected)[0] < 1e-3  # the second sample's cube went with the right hand


def test_two_handed_hold_keeps_the_grasp_fingers(body, landmarks, rest, cube, two_hand_pose):
    """Both hands on the cube, the hands disagreeing (the left arm drifts and its wrist turns against
    the right): the object is fitted between them, but no hand's fingers move (the runtime's two-hand
    grip puts each hand back on its grasp, where the grasp's fingers fit; fingers fitted to the
    disagreement curled into the object by up to max_finger_offset). A one-handed sample of the same
    batch follows its own hand, and `two_hand_fingers=True` fits the fingers of two hands too."""
    rot0, pose = two_hand_pose
    frames = 8
    rots = []
    for t in range(frames):
        r = rot0.clone()
        r[J["upperarm_l"]] = rot0[J["upperarm_l"]] @ _rot([0.01 * t, 0.0, 0.015 * t])
        r[J["hand_l"]] = rot0[J["hand_l"]] @ _rot([0.0, 0.04 * t, 0.03 * t])
        rots.append(r)
    scene = _scene(body, landmarks, rest, cube, torch.stack(rots), torch.zeros(frames, 3), pose, [True, True])
    opt, _, results, poses = _run(scene)
    g = scene.grasp_fingers
    for r in results:
        assert r.holding[0].tolist() == [True, True]
        assert float((r.fingers[0] - g).abs().max()) < 1e-6
    # the object did follow the hands (between them, not left behind)
    assert _pose_error(poses[-1:], poses[:1])[1] > 1.0
    _, _, fitted, _ = _run(scene, two_hand_fingers=True)
    assert float((fitted[-1].fingers[0] - g).abs().max()) > 1e-3  # the scene does pull on the fingers
    # a mixed batch: sample 0 holds with both hands, sample 1 with the right only
    w = scene.world
    state = opt.start(rest, w[:1].expand(2, -1, -1, -1), g[None].expand(2, -1, -1, -1),
                      scene.object_pose[None].expand(2, -1, -1), torch.tensor([[True, True], [False, True]]))
    mixed = [opt.step(state, w[t:t + 1].expand(2, -1, -1, -1)) for t in range(1, frames)]
    assert float((mixed[-1].fingers[0] - g).abs().max()) < 1e-6
    assert float((mixed[-1].object_pose[0] - results[-1].object_pose[0]).abs().max()) < 1e-4
    assert _pose_error(mixed[-1].object_pose[1], scene.object_pose)[0] < 1e-3  # it rides with the still right hand


def test_offhand_receiving_fingers_are_opened_out_of_the_object(body, landmarks, rest, cube, two_hand_pose):
    """The left hand takes the cube over with its fingers curled into it: before its grasp is taken
    its fingers are opened just out of the cube (service/optimizer/handover.py), so the penetration
    is not kept for the rest of the motion; without the object's faces (no signed distances) it is."""
    rot0, pose = two_hand_pose
    frames = 10
    rots = []
    for t in range(frames):
        r = rot0.clone()
        if t > 5:
            r[J["upperarm_r"]] = rot0[J["upperarm_r"]] @ _rot([0.0, 0.0, -0.1 * (t - 5)])
        rots.append(r)
    axes = ObjectOptimizer(body, landmarks, cube[0], cube[1]).rig.prepare(rest).axes[0, :, :, 0].float()  # (2, 15, 3)
    fingers = torch.eye(3).expand(30, 3, 3).clone()
    fingers[:15] = roma.rotvec_to_rotmat(axes[0] * 0.9)  # the left hand's fingers curled hard
    f = torch.arange(frames, dtype=torch.float32)
    prob = torch.stack([torch.sigmoid(3.0 * (f - 2.5)), 1 - torch.sigmoid(3.0 * (f - 3.5))], 1)
    scene = _scene(body, landmarks, rest, cube, torch.stack(rots), torch.zeros(frames, 3), pose, [False, True],
                   prob, fingers=fingers)

    def left_penetration(results, poses, t):
        rot = scene.rotations[t].clone()
        rot[FID] = results[t - 1].fingers[0]
        w = _world(body, rest, rot[None], torch.zeros(1, 3))
        v = body.skin(rest, w[None], landmarks.hand_vertices_sparse["left"])[0, 0]
        return float(quality.penetration_depth(v, poses[t], cube[0], cube[1]))

    v0 = body.skin(rest, scene.world[None, :1], landmarks.hand_vertices_sparse["left"])[0, 0]
    assert float(quality.penetration_depth(v0, scene.object_pose, cube[0], cube[1])) > 0.005  # curled into it
    _, _, results, poses = _run(scene)
    k = next(t + 1 for t, r in enumerate(results) if r.holding[0].tolist() == [True, False])
    assert all(left_penetration(results, poses, t) < 0.002 for t in range(k, frames))
    opt = ObjectOptimizer(body, landmarks, cube[0], None)  # no faces: the fingers stay where they were
    _, kept = bench.run_optimizer(scene, opt)
    kept_poses = torch.stack([scene.object_pose] + [r.object_pose[0] for r in kept]).double()
    assert left_penetration(kept, kept_poses, frames - 1) > 0.005


def test_two_handed_grasps_are_kept_within_reach(body, landmarks, rest, cube, two_hand_pose):
    """A two-handed hold whose fitted object would put a wrist past its arm's reach (the shoulder
    pulled 25 cm back here) is translated, not turned, until both grasps are within reach; a
    one-handed hold is left as fitted."""
    rot0, pose = two_hand_pose
    world = _world(body, rest, rot0[None], torch.zeros(1, 3))
    opt = ObjectOptimizer(body, landmarks, cube[0], cube[1])
    state = opt.start(rest, world, torch.eye(3).expand(1, 30, 3, 3), pose[None].float(), torch.tensor([[True, True]]))
    far = world.clone()
    up = J["upperarm_l"]
    far[:, up, 2, 3] -= 0.25
    before = state.object_pose.clone()
    opt._keep_in_reach(state, far)
    after = state.object_pose
    wrist = (after[:, None, :3, :3] @ torch.linalg.inv(state.attach)[..., :3, 3:])[..., 0] + after[:, None, :3, 3]
    shoulder = far[:, [J["upperarm_l"], J["upperarm_r"]], :3, 3].double()
    dist = (wrist - shoulder).norm(dim=-1)
    assert bool((dist <= state.reach + 1e-4).all()), (dist, state.reach)
    assert float((after[:, :3, 3] - before[:, :3, 3]).norm()) > 0.05
    assert float((after[:, :3, :3] - before[:, :3, :3]).abs().max()) == 0.0
    one = opt.start(rest, world, torch.eye(3).expand(1, 30, 3, 3), pose[None].float(), torch.tensor([[False, True]]))
    kept = one.object_pose.clone()
    opt._keep_in_reach(one, far)
    assert bool((one.object_pose == kept).all())


def test_an_offhand_switch_never_turns_a_stuck_finger_further_in():
    """The benchmark's offhand scene: at the switch (frame 6) the receiving fingers are inside the
    cube and no opening candidate frees every one of them. The fallback was the widest candidate,
    which on this hand turned fingers 42 mm into the cube for the rest of the motion; it is now the
    least deep (the hand as it is among equals)."""
    scene = bench.make_scene("offhand")
    state, results = bench.run_optimizer(scene)
    fingers = torch.stack([r.fingers[0] for r in results])
    poses = torch.stack([r.object_pose[0].double() for r in results])
    hands = bench.hand_vertices(scene, scene.world[1:], fingers)
    pen = quality.frame_quality(hands[:, 0], poses, scene.mesh_vertices, scene.mesh_faces)["penetration"]
    switch = next(t for t, r in enumerate(results) if r.holding[0, 0])
    assert switch > 0
    before = float(pen[:switch].max())  # the scene puts the left hand ~15 mm into the cube at rest
    assert float(pen[switch:].max()) <= before + 1e-3
