"""Benchmark of the object optimizer against the authors' formulation (the reference lives here only).

Reference: `scipy.optimize.least_squares` on the 6-DoF (rotation vector, translation) distance
residuals |h_i - o_j| - D0_ij of every hand-vertex x object-vertex pair, per frame, warm-started
from the previous frame's solution, the fingers kept at the grasp (the authors fit the fingers
afterwards with 160 Adam iterations a frame; that part is not timed). Both solve the same inputs:
15 keyframes (the grasp + 14 generated frames) of a body whose arms reach along a path of palm
targets (IK per frame, warm-started) with per-frame noise on the arm joints, as a model would
make, one sample, one thread. The optimizer's time is whole sequences: `start` (taking the grasp)
and the 14 `step`s, with the inputs prepared beforehand.

Scenes: 'single' (the timed one: a water bottle in the right hand, lifted and tilted to drink; the
wrist bends, so the hand is not rigid), 'two_handed' (a 12 cm cube between both palms, lifted, the
hands drifting apart and jittering a little against each other) and 'offhand' (the cube passes from
the right hand to the left, the switch driven by a contact-probability curve). Objects come from
`service.objects` (`waterbottle`, `cubelarge`), or primitives of the same size without it.

`run_benchmark()` returns, for 'single':
  optimizer_ms_p50       one 15-keyframe sequence, object pose and fingers, one thread (wall clock)
  optimizer_cpu_ms_p50   the same in process CPU time (what a busy machine's wall clock hides)
  optimizer_ms_min       the fastest of the runs (the least disturbed, on a shared machine)
  least_squares_ms_p50   the reference on the same sequence (median of 5 runs: one run of it
                         varied by 1.5x on a shared machine, and with it the speed-up)
  optimizer_speedup      their ratio, same run
  optimizer_Ed, least_squares_Ed   mean exact E_d over the generated frames (m^2, the sum over all
                         hand-vertex x object-vertex pairs of the squared change in distance)
  contact_mm_p50         the holding hand's contact distance over the frames (median, mm)
  penetration_mm_p95     the deepest hand vertex inside the object (95th percentile over frames, mm)
and more (RMS distance change, jitter of the object and of the holding palm, iterations, flags),
the same prefixed `two_handed_` and `offhand_` (no reference for 'offhand': it cannot hand over),
`targets_met`, and the machine's load average (timings on a shared machine are noisy).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import roma
import torch

from service.body.skeleton import FINGER_JOINTS, JOINT_INDEX
from service.optimizer.energy import HandRig, pair_distances
from service.optimizer.quality import frame_quality, object_jitter
from service.optimizer.solver import ObjectOptimizer

REPORT_KEYS = ("optimizer_ms_p50", "least_squares_ms_p50", "optimizer_speedup", "optimizer_Ed", "least_squares_Ed",
               "contact_mm_p50", "penetration_mm_p95")
TARGETS = {"optimizer_ms_p50": 15.0, "optimizer_speedup": 100.0, "optimizer_Ed_ratio": 1.05}
ARM = {"left": ("upperarm_l", "lowerarm_l", "hand_l"), "right": ("upperarm_r", "lowerarm_r", "hand_r")}
SIDE_INDEX = {"left": 0, "right": 1}


@dataclass
class Scene:
    """A grasp and a sequence of frames: everything the optimizer and the reference consume."""

    name: str
    body: object
    landmarks: object
    rest: object
    mesh_vertices: torch.Tensor  # (Vo, 3) object frame
    mesh_faces: torch.Tensor  # (F, 3)
    rotations: torch.Tensor  # (T, J, 3, 3) local rotations per frame (fingers at the grasp)
    root: torch.Tensor  # (T, 3)
    world: torch.Tensor  # (T, J, 4, 4)
    grasp_fingers: torch.Tensor  # (30, 3, 3)
    object_pose: torch.Tensor  # (4, 4) at frame 0
    holding: torch.Tensor  # (2,) bool
    contact_prob: torch.Tensor | None = None  # (T, 2)


# ---------------------------------------------------------------------------------------------
# Scene construction
# ---------------------------------------------------------------------------------------------


def _body():
    from service.body import load_body_model
    from service.body.landmarks import compute_landmarks
    from service.body.shape import shape_vector

    body = load_body_model(progress=False)
    return body, compute_landmarks(body), body.rest(shape_vector())


def _library(name: str):
    """The object library's spec, or None when the library (or the object) is not available."""
    try:
        from service.objects import get_object

        return get_object(name)
    except Exception:  # noqa: BLE001 - the library is another part; fall back to primitives
        return None


def object_mesh(kind: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(vertices, faces) of a ~300-vertex mesh, object frame (+Y up, origin at the base centre):
    a `service.objects` name, or the primitives 'bottle' (7 x 21.5 cm cylinder) and 'box' (12 cm cube)."""
    import trimesh

    spec = _library(kind)
    if spec is not None:
        m = spec.mesh
    elif kind in ("bottle", "waterbottle"):
        m = trimesh.creation.cylinder(radius=0.035, height=0.215, sections=36).subdivide()
        m.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
        m.apply_translation([0.0, 0.1075, 0.0])
    elif kind in ("box", "cubelarge"):
        from trimesh.remesh import subdivide_to_size

        b = trimesh.creation.box(extents=(0.12, 0.12, 0.12))
        v, f = subdivide_to_size(b.vertices, b.faces, max_edge=0.03)
        m = trimesh.Trimesh(v, f)
        m.merge_vertices()
        m.apply_translation([0.0, 0.06, 0.0])
    else:
        raise ValueError(f"unknown object {kind!r} (and no object library)")
    return torch.tensor(np.asarray(m.vertices), dtype=torch.float64), torch.tensor(np.asarray(m.faces), dtype=torch.long)


def _palm_frames(body, landmarks, rest, world: torch.Tensor, sides) -> dict:
    """{side: (palm point, palm normal, thumb dir)} for world (..., J, 4, 4)."""
    from service.body.landmarks import hand_frame

    names = [f"palm_{s[0]}" for s in sides]
    pts = landmarks.skin_points(body, rest, world, names)
    out = {}
    for i, s in enumerate(sides):
        fr = hand_frame(world, s)
        out[s] = (pts[..., i, :], fr["normal"], fr["thumb"])
    return out


def _arm_ik(body, landmarks, rest, targets: dict[str, tuple], x0=None, max_nfev: int = 30):
    """Arm joint rotations (relative to rest) putting each palm at a target (palm point, palm
    normal, thumb direction). Finite differences in one batched forward kinematics."""
    from scipy.optimize import least_squares

    sides = list(targets)
    idx = [JOINT_INDEX[j] for s in sides for j in ARM[s]]
    base = torch.eye(3).expand(body.num_joints, 3, 3)
    tgt = {s: tuple(torch.tensor(v, dtype=torch.float32) for v in targets[s]) for s in sides}

    def pose(x: torch.Tensor) -> torch.Tensor:  # (P, D) -> (P, J, 3, 3)
        rot = base.expand(x.shape[0], -1, -1, -1).clone()
        rot[:, idx] = roma.rotvec_to_rotmat(x.view(x.shape[0], -1, 3))
        return rot

    def residuals(x: np.ndarray) -> np.ndarray:  # (P, D) -> (P, R)
        xt = torch.tensor(x, dtype=torch.float32)
        world = body.forward_kinematics(rest, pose(xt)[None], torch.zeros(1, len(x), 3))[0]
        fr = _palm_frames(body, landmarks, rest, world[None], sides)
        out = []
        for s in sides:
            p, n, t = fr[s]
            out += [p[0] - tgt[s][0], 0.1 * (n[0] - tgt[s][1]), 0.05 * (t[0] - tgt[s][2])]
        return torch.cat(out, -1).double().numpy()

    h = 1e-3

    def fun(x):
        return residuals(x[None])[0]

    def jac(x):
        pts = np.vstack([x[None], x[None] + h * np.eye(len(x))])
        r = residuals(pts)
        return ((r[1:] - r[0]) / h).T

    x0 = np.zeros(3 * len(idx)) if x0 is None else x0
    with torch.no_grad():
        sol = least_squares(fun, x0, jac=jac, max_nfev=max_nfev, xtol=1e-6, ftol=1e-9)
    return pose(torch.tensor(sol.x, dtype=torch.float32)[None])[0], sol.x


def _curl_fingers(body, landmarks, rest, world, mesh_v, mesh_f, object_pose, side: str) -> torch.Tensor:
    """Per finger, the largest common flexion of its three joints that leaves it just touching
    (signed distance of the finger's sparse vertices above 2 mm), on a 0..1.5 rad grid."""
    from service.geometry import signed_distance

    rig = _rig_for(body, landmarks)
    hr = rig.prepare(rest)
    s = SIDE_INDEX[side]
    grid = torch.linspace(0.0, 1.5, 13, dtype=torch.float64)
    axes = hr.axes[0, s, :, 0]  # (15, 3)
    rots = roma.rotvec_to_rotmat(grid[:, None, None] * axes)  # (G, 15, 3, 3)
    g = len(grid)
    fixed = world.double()[None, rig.fixed_idx[[s]]].expand(g, -1, -1, -1, -1)
    h = rig.evaluate(hr.expand(g), fixed, rots[:, None], [s], jacobian=False).vertices
    pose = object_pose.double()
    dominant = body.skin_weights[rig.vertex_ids[s]].argmax(1)
    fidx = rig.finger_idx[s]
    finger_v = torch.isin(dominant, fidx)
    p = (h[:, 0, finger_v] - pose[:3, 3]) @ pose[:3, :3]
    sd = signed_distance(p, mesh_v.double(), mesh_f)  # (G, V')
    dom = dominant[finger_v]
    angle = torch.zeros(15, dtype=torch.float64)
    for f in range(5):
        mine = torch.isin(dom, fidx[3 * f:3 * f + 3])
        touch = sd[:, mine].amin(1) < 0.002
        first = int(torch.nonzero(touch)[0, 0]) if bool(touch.any()) else g - 1
        angle[3 * f:3 * f + 3] = grid[max(first - 1, 0)]
    return roma.rotvec_to_rotmat(angle[:, None] * axes)  # (15, 3, 3)


def _place(frame: tuple, spec, site: str | None, offset: float, height: float) -> torch.Tensor:
    """Object pose putting a grasp site (library) on the palm, or, for a primitive, +Y along the
    thumb direction with the surface `offset` out of the palm centre at `height` above the base."""
    palm, normal, thumb = (v.double().reshape(3) for v in frame)
    x = normal - (normal @ thumb) * thumb
    x = x / x.norm()
    hand = torch.stack([x, thumb, torch.linalg.cross(x, thumb)], 1)  # columns: normal, thumb, third
    pose = torch.eye(4, dtype=torch.float64)
    chosen = None if spec is None else next((s for s in spec.sites if s.name == site), None)
    if chosen is not None:
        n_o = torch.tensor(chosen.palm_normal, dtype=torch.float64)
        t_o = torch.tensor(chosen.thumb_dir, dtype=torch.float64)
        obj = torch.stack([n_o, t_o, torch.linalg.cross(n_o, t_o)], 1)
        pose[:3, :3] = hand @ obj.T
        pose[:3, 3] = palm - pose[:3, :3] @ torch.tensor(chosen.position, dtype=torch.float64)
    else:
        pose[:3, :3] = torch.stack([x, thumb, torch.linalg.cross(x, thumb)], 1)
        pose[:3, 3] = palm + normal * offset - pose[:3, :3] @ torch.tensor([0.0, height, 0.0], dtype=torch.float64)
    return pose


def _lerp_targets(a: dict, b: dict, s: float) -> dict:
    out = {}
    for side in a:
        p = [(1 - s) * np.asarray(u) + s * np.asarray(v) for u, v in zip(a[side], b[side])]
        out[side] = (p[0], p[1] / np.linalg.norm(p[1]), p[2] / np.linalg.norm(p[2]))
    return out


def _motion(body, lm, rest, keys: list[tuple[float, dict]], frames: int, noise: float, seed: int):
    """Arm rotations per frame: palm targets interpolated between keys (time in [0, 1], targets),
    IK warm-started from the previous frame, then small per-frame noise on the arm joints (a
    model's imperfection). Returns (frames, J, 3, 3) local rotations."""
    gen = torch.Generator().manual_seed(seed)
    arm = [JOINT_INDEX[j] for s in keys[0][1] for j in ARM[s]]
    out, x = [], None
    for f in range(frames):
        u = f / (frames - 1)
        i = max(j for j, (tk, _) in enumerate(keys[:-1]) if tk <= u) if u < 1 else len(keys) - 2
        (ta, a), (tb, b) = keys[i], keys[i + 1]
        rot, x = _arm_ik(body, lm, rest, _lerp_targets(a, b, (u - ta) / (tb - ta)), x, max_nfev=30 if f == 0 else 8)
        if noise and f > 0:
            rot[arm] = rot[arm] @ roma.rotvec_to_rotmat(noise * torch.randn(len(arm), 3, generator=gen))
        out.append(rot)
    return torch.stack(out)


_T = lambda *v: tuple(float(x) for x in v)  # noqa: E731


@lru_cache(maxsize=8)
def make_scene(name: str, frames: int = 15, seed: int = 0) -> Scene:
    """'single' (a water bottle in the right hand, lifted and tilted to drink), 'two_handed' (a
    large cube between both palms, lifted, the hands drifting 1 cm apart on the way as a model's
    might) or 'offhand' (the cube passes from the right hand to the left)."""
    body, lm, rest = _body()
    fid = [JOINT_INDEX[n] for n in FINGER_JOINTS]
    n_l, n_r, up = _T(-1, 0, 0), _T(1, 0, 0), _T(0, 1, 0)
    prob = None
    if name == "single":
        obj_name, site = "waterbottle", "body"
        keys = [(0.0, {"right": (_T(-0.22, 1.0, 0.35), n_r, up)}),
                (1.0, {"right": (_T(-0.12, 1.3, 0.30), _T(0.7, -0.7, 0), _T(0.7, 0.7, 0))})]
        holding = torch.tensor([False, True])
    elif name in ("two_handed", "offhand"):
        obj_name, site = "cubelarge", None
        half = 0.06 + 0.004
        start = {"left": (_T(half, 1.0, 0.38), n_l, up), "right": (_T(-half, 1.0, 0.38), n_r, up)}
        if name == "two_handed":
            end = {"left": (_T(half + 0.005, 1.25, 0.42), n_l, up), "right": (_T(-half - 0.005, 1.25, 0.42), n_r, up)}
            keys = [(0.0, start), (1.0, end)]
            holding = torch.tensor([True, True])
        else:  # lift together, then the right hand lets go and drops, the left carries on
            mid = {"left": (_T(half, 1.1, 0.38), n_l, up), "right": (_T(-half, 1.1, 0.38), n_r, up)}
            end = {"left": (_T(0.2, 1.25, 0.35), n_l, up), "right": (_T(-0.3, 0.95, 0.25), n_r, up)}
            keys = [(0.0, start), (0.45, mid), (1.0, end)]
            holding = torch.tensor([False, True])
            f = torch.arange(frames, dtype=torch.float32)
            prob = torch.stack([torch.sigmoid(3.0 * (f - 4.5)), 1 - torch.sigmoid(3.0 * (f - 5.5))], 1)
    else:
        raise ValueError(f"unknown scene {name!r}; accepted: single, two_handed, offhand")
    mesh_v, mesh_f = object_mesh(obj_name)
    spec = _library(obj_name)
    rotations = _motion(body, lm, rest, keys, frames, noise=0.004, seed=seed)
    root = torch.zeros(frames, 3)
    root[:, 2] = torch.linspace(0, 0.1, frames)  # a slow step forward
    world0 = body.forward_kinematics(rest, rotations[:1], root[:1])[0]
    if name == "single":
        frame = _palm_frames(body, lm, rest, world0, ["right"])["right"]
        pose = _place(frame, spec, site, 0.035 + 0.003, 0.09)
    else:
        fr = _palm_frames(body, lm, rest, world0, ["left", "right"])
        pose = torch.eye(4, dtype=torch.float64)
        pose[:3, 3] = 0.5 * (fr["left"][0] + fr["right"][0]).double() - torch.tensor([0.0, 0.06, 0.0], dtype=torch.float64)
    fingers = torch.eye(3).expand(30, 3, 3).clone()
    for s in ("left", "right"):
        if name != "single" or holding[SIDE_INDEX[s]]:
            c = _curl_fingers(body, lm, rest, world0, mesh_v, mesh_f, pose, s).float()
            fingers[15 * SIDE_INDEX[s]:15 * SIDE_INDEX[s] + 15] = c
    rotations[:, fid] = fingers
    world = body.forward_kinematics(rest, rotations[:, None], root[:, None])[:, 0]
    return Scene(name=name, body=body, landmarks=lm, rest=rest, mesh_vertices=mesh_v, mesh_faces=mesh_f,
                 rotations=rotations, root=root, world=world, grasp_fingers=fingers, object_pose=pose.float(),
                 holding=holding, contact_prob=prob)


# ---------------------------------------------------------------------------------------------
# Running the optimizer and the reference
# ---------------------------------------------------------------------------------------------


def run_optimizer(scene: Scene, opt: ObjectOptimizer | None = None, batch: int = 1, **kwargs):
    """The whole sequence through the optimizer: poses (T, B, 4, 4), fingers (T, B, 30, 3, 3),
    holding (T, B, 2), flags per frame, results."""
    opt = opt or ObjectOptimizer(scene.body, scene.landmarks, scene.mesh_vertices, scene.mesh_faces, **kwargs)
    w = scene.world
    ex = lambda x: x[None].expand(batch, *x.shape)  # noqa: E731
    state = opt.start(scene.rest, ex(w[0]), ex(scene.grasp_fingers), ex(scene.object_pose), ex(scene.holding))
    results = []
    for t in range(1, w.shape[0]):
        prob = None if scene.contact_prob is None else ex(scene.contact_prob[t])
        results.append(opt.step(state, ex(w[t]), prob))
    return state, results


def hand_vertices(scene: Scene, world: torch.Tensor, fingers: torch.Tensor) -> torch.Tensor:
    """Both hands' sparse vertices (T, 2, V, 3) for world (T, J, 4, 4) and fingers (T, 30, 3, 3)."""
    rig = _rig(scene)
    hr = rig.prepare(scene.rest)
    t = world.shape[0]
    h = rig.evaluate(hr.expand(t), world.double()[:, rig.fixed_idx], fingers.double().view(t, 2, 15, 3, 3), [0, 1],
                     jacobian=False).vertices
    return h


_RIGS: dict[int, HandRig] = {}


def _rig_for(body, landmarks) -> HandRig:
    key = id(body)
    if key not in _RIGS:
        _RIGS[key] = HandRig(body, landmarks.hand_vertices_sparse)
    return _RIGS[key]


def _rig(scene: Scene) -> HandRig:
    return _rig_for(scene.body, scene.landmarks)


def object_world(scene: Scene, pose: torch.Tensor) -> torch.Tensor:
    pose = pose.double()
    return scene.mesh_vertices.double() @ pose[..., :3, :3].transpose(-1, -2) + pose[..., None, :3, 3]


def exact_energy(scene: Scene, hands: torch.Tensor, poses: torch.Tensor, holding: torch.Tensor,
                 d0: torch.Tensor) -> torch.Tensor:
    """Exact E_d per frame over the holding hands: hands (T, 2, V, 3), poses (T, 4, 4), holding (T, 2),
    d0 (T, 2, V, Vo) the grasp distances in force at each frame."""
    obj = object_world(scene, poses)  # (T, Vo, 3)
    d = pair_distances(hands, obj[:, None])
    return (((d - d0) ** 2).sum((-1, -2)) * holding.double()).sum(1)


def grasp_distances(scene: Scene, hands: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    return pair_distances(hands, object_world(scene, pose)[..., None, :, :])


def least_squares_reference(scene: Scene) -> tuple[torch.Tensor, float]:
    """The authors' formulation: per frame, scipy least_squares on the 6-DoF distance residuals,
    warm-started from the previous frame, fingers at the grasp. Returns poses (T, 4, 4), seconds."""
    from scipy.optimize import least_squares
    from scipy.spatial.distance import cdist
    from scipy.spatial.transform import Rotation

    t_frames = scene.world.shape[0]
    fingers = scene.grasp_fingers[None].expand(t_frames, -1, -1, -1)
    hands = hand_vertices(scene, scene.world, fingers).numpy()  # (T, 2, V, 3)
    holding = scene.holding.numpy()
    pts = [hands[:, s] for s in range(2) if holding[s]]
    h_all = np.concatenate(pts, 1)  # (T, nV, 3)
    p = scene.mesh_vertices.numpy()
    pose0 = scene.object_pose.double().numpy()
    obj0 = p @ pose0[:3, :3].T + pose0[:3, 3]
    d0 = cdist(h_all[0], obj0)
    x = np.concatenate([Rotation.from_matrix(pose0[:3, :3]).as_rotvec(), pose0[:3, 3]])
    poses = [pose0]
    start = time.perf_counter()
    for t in range(1, t_frames):
        h = h_all[t]

        def residual(x, h=h):
            obj = p @ Rotation.from_rotvec(x[:3]).as_matrix().T + x[3:]
            return (cdist(h, obj) - d0).ravel()

        x = least_squares(residual, x).x
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
        pose[:3, 3] = x[3:]
        poses.append(pose)
    return torch.tensor(np.stack(poses)), time.perf_counter() - start


def _time_optimizer(scene: Scene, repeats: int, **kwargs):
    """Wall and CPU seconds of whole sequences (start + every step), inputs prepared beforehand."""
    opt = ObjectOptimizer(scene.body, scene.landmarks, scene.mesh_vertices, scene.mesh_faces, **kwargs)
    w = scene.world
    args = (scene.rest, w[:1], scene.grasp_fingers[None], scene.object_pose[None], scene.holding[None])
    frames = [w[t:t + 1] for t in range(w.shape[0])]
    probs = [None if scene.contact_prob is None else scene.contact_prob[t:t + 1] for t in range(w.shape[0])]

    def once():
        state = opt.start(*args)
        return state, [opt.step(state, frames[t], probs[t]) for t in range(1, len(frames))]

    import gc

    for _ in range(5):  # warm-up
        out = once()
    times, cpu = [], []
    enabled = gc.isenabled()
    gc.disable()  # as timeit does: the collector's pauses are not the optimizer's
    try:
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            out = once()
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    finally:
        if enabled:
            gc.enable()
    return times, cpu, out


def evaluate_scene(scene: Scene, repeats: int = 50, ref_repeats: int = 1, reference: bool = True, **kwargs) -> dict:
    """Time the optimizer on a scene (p50 of `repeats` runs, wall clock and CPU time), measure what
    it reached (exact E_d, contact, penetration, jitter), and, with `reference`, the same for the
    least-squares reference."""
    times, cpu, (state, results) = _time_optimizer(scene, repeats, **kwargs)
    t_frames = scene.world.shape[0]
    poses = torch.cat([scene.object_pose.double()[None], torch.stack([r.object_pose[0].double() for r in results])])
    fingers = torch.cat([scene.grasp_fingers[None], torch.stack([r.fingers[0] for r in results])])
    holding = torch.cat([scene.holding[None], torch.stack([r.holding[0] for r in results])])
    hands = hand_vertices(scene, scene.world, fingers)  # (T, 2, V, 3)
    # the grasp distances in force at each frame (re-taken at a switch, where it was taken)
    d0 = grasp_distances(scene, hands[0], poses[0])[None].repeat(t_frames, 1, 1, 1)
    for t in range(1, t_frames):
        if not torch.equal(holding[t], holding[t - 1]):
            d0[t:] = grasp_distances(scene, hands[t - 1], poses[t - 1])
    ed = exact_energy(scene, hands[1:], poses[1:], holding[1:], d0[1:])
    hold_idx = holding[1:].float().argmax(1)  # the (first) holding hand
    held = hands[1:][torch.arange(t_frames - 1), hold_idx]
    q = frame_quality(held, poses[1:], scene.mesh_vertices, scene.mesh_faces)
    jit = object_jitter(poses)
    palm = scene.landmarks.skin_points(scene.body, scene.rest, scene.world, ["palm_l", "palm_r"]).double()
    h_mid = holding[1:-1].float().argmax(1)  # the holding palm's own acceleration, for comparison
    idx = torch.arange(1, t_frames - 1)
    hand_acc = palm[idx + 1, h_mid] - 2 * palm[idx, h_mid] + palm[idx - 1, h_mid]
    n_pairs = hands.shape[2] * scene.mesh_vertices.shape[0] * int(scene.holding.sum())
    ms = 1000 * float(np.median(times))
    out = {
        "optimizer_ms_p50": ms,
        "optimizer_cpu_ms_p50": 1000 * float(np.median(cpu)),
        "optimizer_ms_min": 1000 * float(min(times)),  # the least disturbed run (shared machines)
        "optimizer_Ed": float(ed.mean()),
        "optimizer_Ed_rms_mm": 1000 * float((ed.mean() / n_pairs).sqrt()),
        "contact_mm_p50": 1000 * float(q["contact"].median()),
        "penetration_mm_p95": 1000 * float(torch.quantile(q["penetration"], 0.95)),
        "jitter_mm": 1000 * float(jit["translation"]),
        "hand_jitter_mm": 1000 * float(hand_acc.norm(dim=-1).mean()),
        "jitter_deg": float(torch.rad2deg(jit["rotation"])),
        "max_step_mm": 1000 * float(jit["max_step_translation"]),
        "iterations_mean": float(np.mean([r.iterations for r in results])),
        "flags": sorted({f for r in results for f in r.flags[0]}),
    }
    if reference:
        ref_times, ref_poses = [], None
        for _ in range(max(1, ref_repeats)):
            ref_poses, sec = least_squares_reference(scene)
            ref_times.append(sec)
        g_fingers = scene.grasp_fingers[None].expand(t_frames, -1, -1, -1)
        ref_hands = hand_vertices(scene, scene.world, g_fingers)
        d0_ref = grasp_distances(scene, ref_hands[0], ref_poses[0])[None]
        hold0 = scene.holding[None].expand(t_frames - 1, 2)
        ed_ref = exact_energy(scene, ref_hands[1:], ref_poses[1:], hold0, d0_ref)
        ls_ms = 1000 * float(np.median(ref_times))
        out.update({
            "least_squares_ms_p50": ls_ms,
            "optimizer_speedup": ls_ms / ms,
            "least_squares_Ed": float(ed_ref.mean()),
            "least_squares_Ed_rms_mm": 1000 * float((ed_ref.mean() / n_pairs).sqrt()),
            "Ed_ratio": float(ed.mean()) / max(float(ed_ref.mean()), 1e-30),
            "pose_vs_least_squares_mm": 1000 * float((poses[:, :3, 3] - ref_poses[:, :3, 3]).norm(dim=-1).max()),
        })
    return out


def run_benchmark(repeats: int = 50, ref_repeats: int = 5,
                  scenes: tuple[str, ...] = ("single", "two_handed", "offhand")) -> dict:
    """The benchmark's keys (module docstring) for the first scene ('single', the timed one), and
    the same measures prefixed by the scene's name for the others (the least-squares reference is
    run for 'single' and 'two_handed'; it cannot hand over, so not for 'offhand')."""
    torch.set_num_threads(1)
    out: dict = {}
    for name in scenes:
        res = evaluate_scene(make_scene(name), repeats=repeats, ref_repeats=ref_repeats, reference=name != "offhand")
        if name == scenes[0]:
            out.update(res)
        else:
            out.update({f"{name}_{k}": v for k, v in res.items()})
    if "least_squares_Ed" in out:
        out["targets_met"] = bool(out["optimizer_ms_p50"] <= TARGETS["optimizer_ms_p50"]
                                  and out["optimizer_speedup"] >= TARGETS["optimizer_speedup"]
                                  and out["optimizer_Ed"] <= out["least_squares_Ed"] * TARGETS["optimizer_Ed_ratio"])
    out["threads"] = torch.get_num_threads()
    try:
        import os

        out["load_average_1min"] = round(os.getloadavg()[0], 2)
    except OSError:  # pragma: no cover - not on every platform
        pass
    return out


if __name__ == "__main__":  # python -m benchmarks.optimizer
    print(json.dumps(run_benchmark(), indent=2))
