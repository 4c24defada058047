"""The arm IK: joint limits, repeatability, and reach with the shoulder girdle."""

import math

import roma
import torch

from service.body.shape import shape_vector
from service.body.skeleton import JOINT_INDEX, JOINT_NAMES, joint_limit_deg
from service.grasp import elbow_pole
from service.ik import PoseBuilder, _angle, axis_rotation

ARM = ("clavicle", "upperarm", "lowerarm", "hand")


def _targets(pb: PoseBuilder, side: str, n: int, seed: int = 0):
    """n wrist targets around the shoulder (some beyond reach, some by the head) and random
    hand orientations, many of them awkward."""
    gen = torch.Generator().manual_seed(seed)
    shoulder = pb.positions()[0, JOINT_INDEX[f"upperarm_{side[0]}"]]
    d = torch.randn(n, 3, generator=gen)
    d = d / d.norm(dim=-1, keepdim=True)
    wrist = shoulder + d * torch.empty(n, 1).uniform_(0.15, 0.75, generator=gen)
    rot = roma.random_rotmat(n, generator=gen)
    return wrist, rot


def test_arm_stays_within_its_joint_limits(body):
    rest = body.rest(shape_vector({}))
    for side in ("left", "right"):
        pb = PoseBuilder(body, rest, 256)
        wrist, rot = _targets(pb, side, 256)
        pb.solve_arm(side, wrist, rot, elbow_pole(side).expand(256, 3))
        local = pb.local_rotations()
        for name in ARM:
            j = JOINT_INDEX[f"{name}_{side[0]}"]
            worst = math.degrees(float(_angle(local[:, j]).max()))
            assert worst <= joint_limit_deg(JOINT_NAMES[j]) + 1e-3, (name, worst)


def test_solving_for_the_achieved_hand_gives_it_back(body):
    """What the generator relies on: a hand pose the IK produced is one it reproduces, so two
    hands on one object can agree and the grasp frame stays the grasp."""
    rest = body.rest(shape_vector({}))
    pb = PoseBuilder(body, rest, 128)
    wrist, rot = _targets(pb, "right", 128, seed=1)
    pole = elbow_pole("right").expand(128, 3)
    pb.solve_arm("right", wrist, rot, pole)
    hand = JOINT_INDEX["hand_r"]
    achieved = pb.world()[:, hand]
    for _ in range(5):
        pb.solve_arm("right", achieved[:, :3, 3], achieved[:, :3, :3], pole)
    again = pb.world()[:, hand]
    # within a millimetre and a few tenths of a degree, over awkward and out-of-reach targets
    assert (again[:, :3, 3] - achieved[:, :3, 3]).norm(dim=-1).max() < 1e-3
    assert _angle(again[:, :3, :3].transpose(-1, -2) @ achieved[:, :3, :3]).max() < 0.01
    # and the rotations stay rotations however often the arm is solved again
    g = pb.G
    assert (g @ g.transpose(-1, -2) - torch.eye(3)).abs().max() < 1e-4


def test_a_gripping_hand_swings_the_elbow_rather_than_turn_off_its_grip(body):
    """The two-hand grip re-solves each arm onto its grasp: hand poses that some elbow direction
    reaches within the limits (made here by solving on randomly swung poles), solved again on the
    fixed pole, leave a fifth of the hands turned over a degree off (the wrist clamped: fingers
    into the object); solve_arm_holding swings the elbow and lands all but a few of them, and
    leaves the frames the fixed pole already lands exactly as solve_arm (the short twist) does."""
    rest, n, side = body.rest(shape_vector({})), 256, "right"
    hand, up = JOINT_INDEX["hand_r"], JOINT_INDEX["upperarm_r"]
    made = PoseBuilder(body, rest, n)
    wrist, rot = _targets(made, side, n, seed=3)
    swing = torch.empty(n).uniform_(-math.pi / 2, math.pi / 2, generator=torch.Generator().manual_seed(4))
    pole = elbow_pole(side).expand(n, 3)
    swung = (axis_rotation(wrist - made.positions()[0, up], swing) @ pole[..., None])[..., 0]
    made.solve_arm(side, wrist, rot, swung)
    target = made.world()[:, hand]  # reachable within the limits, by construction
    plain, holding = PoseBuilder(body, rest, n), PoseBuilder(body, rest, n)
    plain.solve_arm(side, target[:, :3, 3], target[:, :3, :3], pole, shortest_twist=True)
    off = holding.solve_arm_holding(side, target[:, :3, 3], target[:, :3, :3], pole)
    tol = math.radians(1.0)
    plain_off = _angle(plain.world_rotation(hand).transpose(-1, -2) @ target[:, :3, :3])
    assert int((plain_off > tol).sum()) > n // 10  # the case exists
    assert torch.allclose(off, _angle(holding.world_rotation(hand).transpose(-1, -2) @ target[:, :3, :3]), atol=1e-5)
    assert int((off > tol).sum()) <= n // 50, int((off > tol).sum())
    assert bool((off <= plain_off + 1e-4).all())  # never worse
    reach = lambda pb: (pb.world()[:, hand, :3, 3] - target[:, :3, 3]).norm(dim=-1)  # noqa: E731
    assert float((reach(holding) - reach(plain)).max()) < 1e-3  # the wrist lands as well as before
    landed = plain_off <= tol
    assert torch.equal(holding.G[landed], plain.G[landed])


def test_shoulder_girdle_extends_the_reach(body):
    rest = body.rest(shape_vector({}))
    pb = PoseBuilder(body, rest, 1)
    p = rest.bone_poses[0, :, :3, 3]
    up, lo, hand = (JOINT_INDEX[f"{n}_r"] for n in ("upperarm", "lowerarm", "hand"))
    arm = float((p[lo] - p[up]).norm() + (p[hand] - p[lo]).norm())
    ahead = p[up] + torch.tensor([0.0, 0.0, 1.0]) * (arm + 0.03)  # 3 cm beyond the straight arm
    err = pb.solve_arm("right", ahead[None], torch.eye(3)[None], elbow_pole("right")[None])
    assert float(err) < 0.01
    assert math.degrees(float(_angle(pb.local_rotations()[0, JOINT_INDEX["clavicle_r"]]))) > 1.0


def _arc(body, side: str, n: int = 60):
    """A hand sweeping at arm's length from ahead of the belly, up past the face, to overhead and
    behind, turning about the vertical as it goes: where the elbow must swing out of the way."""
    rest = body.rest(shape_vector({}))
    pb = PoseBuilder(body, rest, n)
    shoulder = pb.positions()[0, JOINT_INDEX[f"upperarm_{side[0]}"]]
    s = torch.linspace(0, 1, n)
    phi = torch.deg2rad(-30 + 170 * s)
    inward = (-0.3 if side == "left" else 0.3) * torch.ones_like(s)
    wrist = shoulder + 0.45 * torch.stack([inward, torch.sin(phi), torch.cos(phi)], 1)
    rot = roma.rotvec_to_rotmat(torch.tensor([0.0, 1.0, 0.0]) * (0.8 * math.pi * s)[:, None])
    return pb, wrist, rot, s


def _worst_step_deg(pb: PoseBuilder) -> float:
    local = pb.local_rotations()
    return math.degrees(float(_angle(local[:-1].transpose(-1, -2) @ local[1:]).max()))


def test_one_motion_keeps_the_arm_continuous(body):
    """Frames that are one motion (times set) get one smooth arm: no joint turns more than the
    data check's 30 degrees between 1/30 s frames, within the limits; the same targets solved
    frame by frame (independent candidates) flip the elbow between solutions."""
    for side in ("left", "right"):
        pb, wrist, rot, s = _arc(body, side)
        pb.times = s * 2.0  # 60 frames over 2 s: 1/30 s apart
        pb.solve_arm(side, wrist, rot, elbow_pole(side).expand(len(s), 3))
        assert _worst_step_deg(pb) < 30, side
        local = pb.local_rotations()
        for name in ARM:
            j = JOINT_INDEX[f"{name}_{side[0]}"]
            assert math.degrees(float(_angle(local[:, j]).max())) <= joint_limit_deg(JOINT_NAMES[j]) + 1e-3
        apart, wrist2, rot2, _ = _arc(body, side)
        apart.solve_arm(side, wrist2, rot2, elbow_pole(side).expand(len(s), 3))
        assert _worst_step_deg(apart) > 30, side  # what the tracking is for


def test_tracked_choice_follows_a_moving_optimum_within_the_rate():
    import numpy as np

    from service.ik import TRACK_RATE, smooth_choice

    # the per-frame best choice leaps from one end of the grid to the other at frame 10
    values = np.linspace(-1.0, 1.0, 21)
    f = 20
    best = np.where(np.arange(f) < 10, 0, 20)
    cost = 5.0 * np.abs(values[None, :] - values[best][:, None])
    dt = np.full(f, 1 / 30.0)
    pick = smooth_choice(cost, np.broadcast_to(values, (f, 21)), (np.arange(f), dt))
    steps = np.abs(np.diff(values[pick]))
    assert steps.max() <= TRACK_RATE / 30 + 0.1 + 1e-9  # one grid step (0.1) of slack
    assert pick[0] == 0 and pick[-1] == 20  # it still gets there
    # frames handed over out of time order are tracked in time order
    perm = np.random.default_rng(0).permutation(f)
    pick2 = smooth_choice(cost[perm], np.broadcast_to(values, (f, 21)), (np.argsort(perm), dt))
    assert np.array_equal(pick2, pick[perm])
