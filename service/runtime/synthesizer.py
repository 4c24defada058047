"""The per-frame synthesiser: a request -> motions, with onnxruntime for the networks.

    request -> intent embedding (bundle), object one-hot, body shape -> condition encoder -> phi
            -> grasp initialiser: frame 0 (the k past frames are it repeated)
            -> for t = 1 .. keyframes-1, one call per graph for all samples (batch = num_samples):
                 arm step -> body step (+ root and contact heads) -> forward kinematics (torch)
                 -> object optimizer (torch): object pose and fingers at t, fed to frame t+1
            -> public-frame Motion per sample -> interpolation to the requested fps

The networks work in the canonical frame of training (`manifest['canonical_frame']`): the grasp
frame's root at the horizontal origin, y absolute. The service works in the character frame of the
request (the rest body's root at the origin, facing +Z, +Y up;
docs/ARCHITECTURE.md, "Coordinate frames and rotations") and moves
between the two by the grasp root's horizontal offset.

Noise: one numpy Generator (PCG64) per sample, spawned from the request's seed, draws that
sample's unit noise for every frame; so a request and seed give the same output bit for bit, and
sample i does not depend on how many samples were asked for.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from service.limits import (
    FPS_MAX,
    FPS_MIN,
    HANDS,
    KEYFRAMES_MAX,
    KEYFRAMES_MIN,
    SAMPLES_MAX,
    SAMPLES_MIN,
    SEED_MAX,
)
from service.motion import HOLD_LEFT, HOLD_RIGHT, Motion
from service.runtime.bundle import Bundle, check_body, load_bundle
from service.runtime.carry import carried_pose
from service.runtime.interpolate import interpolate_motion
from service.vocabulary import grasps_with_both_hands, is_known_pair, nearest

N_ARM, N_BODY = 6, 16
GRASP_CACHE_SIZE = 256
REACH_TOLERANCE = 0.02  # m: the grasp initialiser's hand may miss its target by at most this
# Accepted object positions, relative to the rest pelvis (x, z) and its height h (y).
REACH_X = (-0.35, 0.35)
REACH_Z = (0.2, 0.6)
REACH_Y = (0.55, 1.25)  # times the pelvis height


# ---- errors --------------------------------------------------------------------------------------


class RequestError(ValueError):
    """A request the synthesiser cannot serve; the message says what is accepted."""


class UnknownNameError(RequestError):
    def __init__(self, kind: str, name: str, choices: tuple[str, ...] | list[str], extra: str = "") -> None:
        self.kind, self.name = kind, name
        self.nearest = nearest(str(name), tuple(choices))
        self.accepted = list(choices)
        super().__init__(f"unknown {kind} {name!r}; nearest valid: {', '.join(self.nearest)}{extra}")


class UnknownIntentError(UnknownNameError):
    def __init__(self, name: str, choices, extra: str = "") -> None:
        super().__init__("intent", name, choices, extra)


class UnknownObjectError(UnknownNameError):
    def __init__(self, name: str, choices, extra: str = "") -> None:
        super().__init__("object", name, choices, extra)


class UnreachableError(RequestError):
    pass


class UnknownUploadError(UnknownObjectError):
    """An upload id (service.objects.ids) with no uploaded object behind it (never uploaded, or evicted)."""


# ---- request and result ----------------------------------------------------------------------------


@dataclass
class MotionRequest:
    intent: str
    object: str
    shape: dict[str, float] | None = None
    # Object base centre, public frame, relative to the character (rest root at the origin, facing +Z).
    object_position: tuple[float, float, float] | None = None
    hands: str = "auto"  # auto | left | right | both
    keyframes: int = 15
    fps: float = 30.0
    seed: int = 0
    num_samples: int = 1
    in_place: bool = False


@dataclass
class GenerationResult:
    motions: list[Motion]
    seed: int
    timings: dict[str, float]  # ms per stage
    keyframe_fps: float
    keyframes: list[Motion] = field(default_factory=list)  # the same motions at the keyframe rate


# ---- numpy rotation helpers ------------------------------------------------------------------------


def rot6d_to_matrix_np(x: np.ndarray) -> np.ndarray:
    """(..., 6) -> (..., 3, 3), Gram-Schmidt on the two columns (as service.body.rotations)."""
    m = x.reshape(*x.shape[:-1], 3, 2).astype(np.float64)
    a = m[..., 0] / np.maximum(np.linalg.norm(m[..., 0], axis=-1, keepdims=True), 1e-12)
    b = m[..., 1] - (a * m[..., 1]).sum(-1, keepdims=True) * a
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
    c = a[..., [1, 2, 0]] * b[..., [2, 0, 1]] - a[..., [2, 0, 1]] * b[..., [1, 2, 0]]  # a x b (np.cross is slow)
    return np.stack([a, b, c], -1).astype(np.float32)


def matrix_to_rot6d_np(r: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(r[..., :, :2].reshape(*r.shape[:-2], 6), dtype=np.float32)


def matrix_to_quat_np(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) unit quaternions [x, y, z, w], w >= 0."""
    r = np.asarray(r, dtype=np.float64)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    # Shepperd's method: the largest of the four squared components picks the branch.
    sq = np.stack([1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + m00 + m11 + m22], -1)
    k = np.argmax(sq, -1)
    s = np.sqrt(np.maximum(np.take_along_axis(sq, k[..., None], -1)[..., 0], 1e-12)) * 2  # 4 |q_k|
    x = np.stack([0.25 * s, (r[..., 0, 1] + r[..., 1, 0]) / s, (r[..., 0, 2] + r[..., 2, 0]) / s,
                  (r[..., 2, 1] - r[..., 1, 2]) / s], -1)
    y = np.stack([(r[..., 0, 1] + r[..., 1, 0]) / s, 0.25 * s, (r[..., 1, 2] + r[..., 2, 1]) / s,
                  (r[..., 0, 2] - r[..., 2, 0]) / s], -1)
    z = np.stack([(r[..., 0, 2] + r[..., 2, 0]) / s, (r[..., 1, 2] + r[..., 2, 1]) / s, 0.25 * s,
                  (r[..., 1, 0] - r[..., 0, 1]) / s], -1)
    w = np.stack([(r[..., 2, 1] - r[..., 1, 2]) / s, (r[..., 0, 2] - r[..., 2, 0]) / s,
                  (r[..., 1, 0] - r[..., 0, 1]) / s, 0.25 * s], -1)
    q = np.choose(k[..., None], [x, y, z, w])
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q).astype(np.float32)


def motion_arrays(rotations, root_w, obj_pose, holding, in_place: bool):
    """Keyframe arrays -> a Motion's: rotations (B, F, J, 3, 3) -> quaternions (B, F, J, 4), the root
    (B, F, 3), the object's translation and quaternion from its poses (B, F, 4, 4), the holding code
    (B, F) from the hands (B, F, 2). in_place: the root over the origin (x = z = 0), the object
    moved with it."""
    quats = matrix_to_quat_np(rotations)
    obj_quat = matrix_to_quat_np(obj_pose[..., :3, :3])
    obj_t = obj_pose[..., :3, 3].copy()
    if in_place:
        drift = root_w.copy()
        drift[..., 1] = 0.0
        root_w = root_w - drift
        obj_t = obj_t - drift
    code = (holding[..., 0] * HOLD_LEFT + holding[..., 1] * HOLD_RIGHT).astype(np.int64)
    return quats, root_w, obj_t, obj_quat, code


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def past_index(t: int, k: int) -> list[int]:
    """Frames t-k .. t-1, the grasp frame 0 standing in for frames before it (as in training)."""
    return [max(i, 0) for i in range(t - k, t)]


def sample_noise(seed: int, num_samples: int, frames: int, latent: int) -> np.ndarray:
    """(num_samples, frames, latent) float32 unit noise; sample i from the i-th spawned PCG64 stream."""
    children = np.random.SeedSequence(int(seed)).spawn(num_samples)
    return np.stack([np.random.Generator(np.random.PCG64(c)).standard_normal((frames, latent), dtype=np.float32)
                     for c in children])


# ---- the networks ----------------------------------------------------------------------------------


class Networks:
    """The bundle's graphs behind numpy calls; all arrays float32, batch first."""

    def __init__(self, bundle: Bundle) -> None:
        m = bundle.manifest
        self.k, self.T = int(m["k"]), int(m["T"])
        self.lat_arm, self.lat_body = int(m["latent"]["arm"]), int(m["latent"]["body"])
        self.decoupled = bundle.decoupled
        s = bundle.sessions
        self._enc = s["condition_encoder"]
        # Bundles since the holding hands joined the condition take them as an input.
        self.hands_input = "hands" in m["graphs"]["condition_encoder"]["inputs"]
        if self.decoupled:
            self._arm, self._body = s["arm_step"], s["body_step"]
        else:
            self._whole = s["whole_step"]

    @property
    def latent(self) -> int:
        return self.lat_arm + self.lat_body

    def encode(self, onehot: np.ndarray, text: np.ndarray, shape: np.ndarray, hands: np.ndarray) -> np.ndarray:
        """(B,51), (B,E), (B,6), hands (B,2) [left, right] holding at the grasp -> phi (B, P)."""
        feeds = {"object_onehot": _f32(onehot), "text_emb": _f32(text), "shape": _f32(shape)}
        if self.hands_input:
            feeds["hands"] = _f32(hands)
        return self._enc.run(["phi"], feeds)[0]

    def step(self, phi, past_pose, past_obj, past_root, z):
        """One frame: past_pose (B,k,22,6) [arms | body] -> pose (B,22,6), root (B,3), contact logits (B,2)."""
        if self.decoupled:
            arm = self._arm.run(["arm"], {"phi": phi, "past_arm": np.ascontiguousarray(past_pose[:, :, :N_ARM]),
                                          "past_obj": past_obj, "z": np.ascontiguousarray(z[:, :self.lat_arm])})[0]
            body, root, logits = self._body.run(
                ["body", "root", "contact_logits"],
                {"phi": phi, "past_body": np.ascontiguousarray(past_pose[:, :, N_ARM:]), "arm": arm,
                 "past_obj": past_obj, "past_root": past_root, "z": np.ascontiguousarray(z[:, self.lat_arm:])})
            return np.concatenate([arm, body], 1), root, logits
        pose, root, logits = self._whole.run(["pose", "root", "contact_logits"],
                                             {"phi": phi, "past_pose": past_pose, "past_obj": past_obj,
                                              "past_root": past_root, "z": np.ascontiguousarray(z)})
        return pose, root, logits

    def rollout(self, phi, pose0, root0, obj0, noise, n_frames: int, obj_traj=None, object_fn=None,
                contact0=None, past=None) -> dict[str, np.ndarray]:
        """Frames 0..n_frames-1 from the grasp frame: pose0 (B,22,6), root0 (B,3), obj0 (B,9) canonical.
        noise (B, n_frames-1, latent). The object at frame t >= 1 is obj_traj[:, t] (teacher-forced),
        else object_fn(t, pose_t, root_t, logits_t) -> (B, 9), else it stays where it was.
        past: the k-1 frames before frame 0, (pose (B,k-1,22,6), root (B,k-1,3), obj (B,k-1,9)), for a
        segment that continues a motion (service/runtime/chain.py); None: frame 0 repeated.
        Returns pose (B,F,22,6), root (B,F,3), contact logits (B,F,2), obj (B,F,9)."""
        b, k, la = phi.shape[0], self.k, self.lat_arm
        # Histories padded in front with k-1 copies of frame 0 (the grasp standing in for the frames
        # before it, as in training): frame t sits at t + k - 1 and its past is one slice.
        pad = k - 1
        hist = lambda x0: np.repeat(_f32(x0)[:, None], pad + n_frames, 1)  # noqa: E731
        root_h, obj_h = hist(root0), hist(obj0)
        if past is not None:
            root_h[:, :pad], obj_h[:, :pad] = past[1], past[2]
        contact = np.zeros((b, n_frames, 2), np.float32)
        if contact0 is not None:
            contact[:, 0] = contact0
        phi = _f32(phi)
        noise = _f32(noise)
        if self.decoupled:
            arm_h, body_h = hist(pose0[:, :N_ARM]), hist(pose0[:, N_ARM:])
            if past is not None:
                arm_h[:, :pad], body_h[:, :pad] = past[0][:, :, :N_ARM], past[0][:, :, N_ARM:]
            z_arm = np.ascontiguousarray(noise[..., :la].transpose(1, 0, 2))
            z_body = np.ascontiguousarray(noise[..., la:].transpose(1, 0, 2))
            arm_run, body_run = _runner(self._arm, ["arm"]), _runner(self._body, ["body", "root", "contact_logits"])
        else:
            pose_h = hist(pose0)
            if past is not None:
                pose_h[:, :pad] = past[0]
            z_all = np.ascontiguousarray(noise.transpose(1, 0, 2))
            whole_run = _runner(self._whole, ["pose", "root", "contact_logits"])
        for t in range(1, n_frames):
            past = slice(t - 1, t - 1 + k)
            now = t + pad
            past_obj, past_root = obj_h[:, past], root_h[:, past]
            if self.decoupled:
                arm = arm_run({"phi": phi, "past_arm": arm_h[:, past], "past_obj": past_obj, "z": z_arm[t - 1]})[0]
                body, r, c = body_run({"phi": phi, "past_body": body_h[:, past], "arm": arm, "past_obj": past_obj,
                                       "past_root": past_root, "z": z_body[t - 1]})
                arm_h[:, now], body_h[:, now] = arm, body
            else:
                p, r, c = whole_run({"phi": phi, "past_pose": pose_h[:, past], "past_obj": past_obj,
                                     "past_root": past_root, "z": z_all[t - 1]})
                pose_h[:, now] = p
            root_h[:, now], contact[:, t] = r, c
            if obj_traj is not None:
                obj_h[:, now] = obj_traj[:, t]
            elif object_fn is not None:
                obj_h[:, now] = object_fn(t, np.concatenate([arm, body], 1) if self.decoupled else p, r, c)
            else:
                obj_h[:, now] = obj_h[:, now - 1]
        pose = np.concatenate([arm_h, body_h], 2)[:, pad:] if self.decoupled else pose_h[:, pad:]
        return {"pose": pose, "root": root_h[:, pad:], "contact": contact, "obj": obj_h[:, pad:]}


def _runner(session, outputs: list[str]):
    """feeds -> outputs. The inference session's own binding when it has one: it skips the Python
    wrapper's per-call input validation (~40 us a call), which matters at ~30 calls a rollout; the
    graphs' inputs were checked against the manifest when the bundle was loaded."""
    inner = getattr(session, "_sess", None)
    if inner is not None and hasattr(inner, "run"):
        return lambda feeds: inner.run(outputs, feeds, None)
    return lambda feeds: session.run(outputs, feeds)


def _rounded(v) -> tuple[float, ...]:
    """A cache key for a vector (shape parameters, a position)."""
    return tuple(round(float(x), 6) for x in v)


def _f32(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float32)


# ---- the object tracker seam ---------------------------------------------------------------------


def make_object_tracker(body, landmarks, obj, **options):
    """The object optimizer for one object (`service.optimizer`), with the interface
    start(rest, grasp_world, grasp_fingers, object_pose, holding) -> state and
    step(state, world, contact_prob) -> FrameResult(object_pose, fingers, holding, flags, ...).
    Without `service.optimizer` (an install that lacks it) the object is carried rigidly by the
    holding hand(s) and every motion is flagged `object_rigid_carry`."""
    try:
        from service.optimizer.solver import ObjectOptimizer
    except ImportError:
        return RigidCarry(body)
    return ObjectOptimizer(body, landmarks, np.asarray(obj.mesh.vertices), np.asarray(obj.mesh.faces), **options)


@dataclass
class _CarryState:
    attach: torch.Tensor  # (B, 2, 4, 4) object pose in each hand joint's frame at the grasp
    holding: torch.Tensor  # (B, 2) bool
    fingers: torch.Tensor  # (B, 30, 3, 3)


@dataclass
class _CarryResult:
    object_pose: torch.Tensor
    fingers: torch.Tensor
    holding: torch.Tensor
    flags: list[list[str]]


class RigidCarry:
    """The fallback object tracker: the object keeps its grasp-frame pose in the holding hand's
    frame (the first holding hand's; no finger update, no hand switch)."""

    def __init__(self, body) -> None:
        from service.body.skeleton import JOINT_INDEX

        self._hands = [JOINT_INDEX["hand_l"], JOINT_INDEX["hand_r"]]
        self.world_joints = list(self._hands)  # the joints `step` reads from `world`

    def start(self, rest, grasp_world, grasp_fingers, object_pose, holding) -> _CarryState:
        hand = grasp_world[:, self._hands].float()
        attach = torch.linalg.inv(hand) @ object_pose.float()[:, None]
        return _CarryState(attach=attach, holding=holding.bool().clone(), fingers=grasp_fingers.float().clone())

    def step(self, state: _CarryState, world, contact_prob=None) -> _CarryResult:
        b = world.shape[0]
        pose = carried_pose(world[:, self._hands].float(), state.attach, state.holding)
        return _CarryResult(object_pose=pose, fingers=state.fingers.clone(), holding=state.holding.clone(),
                            flags=[["object_rigid_carry"] for _ in range(b)])


# ---- the synthesiser -------------------------------------------------------------------------------


class Synthesizer:
    """Loads a bundle once (verifying it) and serves requests.

    bundle_dir: the model bundle; body, landmarks: the body model and its landmarks;
    ort_threads: onnxruntime intra-op threads (1: fastest on small machines). Intents are the
    bundle's vocabulary words (an unknown one is an error naming the nearest).
    Raises BundleError if the bundle is missing, corrupt or of another format.
    """

    def __init__(self, bundle_dir: Path, body, landmarks, *, ort_threads: int = 1,
                 optimizer_options: dict | None = None) -> None:
        self.bundle = load_bundle(Path(bundle_dir), ort_threads=ort_threads)
        self.manifest = self.bundle.manifest
        self.name, self.version = self.bundle.name, self.bundle.version
        self.keyframe_fps = float(self.manifest["keyframe_fps"])
        self.networks = Networks(self.bundle)
        self.body, self.landmarks = body, landmarks
        self.optimizer_options = dict(optimizer_options or {})
        self.intents = tuple(self.manifest["intents"])
        self.objects = tuple(self.manifest["objects"])
        check_body(self.manifest, body, bundle_dir)  # BundleError: another body model or skeleton
        from service.body.skeleton import ARM_IDX, BODY_IDX, FINGER_IDX, JOINT_INDEX

        self._pose_idx = np.array(ARM_IDX + BODY_IDX)
        self._finger_idx = np.array(FINGER_IDX)
        self._arm_joints = [JOINT_INDEX[f"{n}_{s}"] for n in ("upperarm", "lowerarm", "hand") for s in "lr"]
        self._hand_joint = {"left": JOINT_INDEX["hand_l"], "right": JOINT_INDEX["hand_r"]}
        from service.grasp import GraspInitialiser

        self.grasp = GraspInitialiser(body, landmarks)
        self._grasps: OrderedDict = OrderedDict()
        self._relaxed: OrderedDict = OrderedDict()
        self._trackers: dict[str, object] = {}
        self._lock = threading.Lock()

    # ---- vocabulary ---------------------------------------------------------------------------
    def intent_embedding(self, intent: str) -> tuple[np.ndarray, list[str]]:
        """The bundle's embedding of a vocabulary intent (free text is resolved to one before this,
        by service/intents.py)."""
        if intent not in self.intents:
            raise UnknownIntentError(intent, self.intents)
        return self.bundle.intent_table[self.intents.index(intent)], []

    def _object(self, name: str):
        from service.objects import OBJECT_LIBRARY, get_object

        uploaded = self._uploaded(name)
        if uploaded is not None:
            return uploaded.spec
        if name not in self.objects or name not in OBJECT_LIBRARY:
            raise UnknownObjectError(name, tuple(o for o in self.objects if o in OBJECT_LIBRARY))
        return get_object(name)

    def _uploaded(self, name: str):
        """An uploaded object (POST /v1/objects) when `name` is an upload id, else None."""
        from service.objects.upload import is_upload_id

        if not is_upload_id(name):
            return None
        from service.objects.store import uploaded_object

        uploaded = uploaded_object(name)
        if uploaded is None:
            raise UnknownUploadError(name, tuple(self.objects), extra="; no uploaded object has this id "
                                     "(upload it with POST /v1/objects; uploads are evicted when the store is full)")
        return uploaded

    def _condition(self, obj, intent: str) -> tuple[np.ndarray, bool]:
        """The object's one-hot (51,) and whether the (intent, object) pair was seen. An uploaded
        object's is a blend of the library objects it resembles (service.objects.resemblance)."""
        uploaded = self._uploaded(obj.name)
        if uploaded is None:
            onehot = np.zeros(len(self.objects), np.float32)
            onehot[self.objects.index(obj.name)] = 1.0
            return onehot, is_known_pair(intent, obj.name)
        from service.objects.resemblance import onehot as blended

        return blended(uploaded.library_distances, intent, self.objects), intent in uploaded.intents

    def _tracker(self, obj):
        with self._lock:
            if obj.name not in self._trackers:
                self._trackers[obj.name] = make_object_tracker(self.body, self.landmarks, obj,
                                                               **self.optimizer_options)
            return self._trackers[obj.name]

    # ---- validation ---------------------------------------------------------------------------
    def _two_hand_grip(self, rest, g):
        """The networks move the two arms independently; with both hands on the object, each arm
        is re-solved (closed-form IK) so its hand keeps its grasp on the object as fitted."""
        from service.grasp import elbow_pole
        from service.ik import PoseBuilder

        attach = {side: g.hands[side].hand_in_object for side in ("left", "right")}
        arm_ids = {side: [self.body.joint(f"{n}_{side[0]}") for n in ("upperarm", "lowerarm", "hand")]
                   for side in ("left", "right")}
        rest_rot = rest.bone_poses[0, :, :3, :3]

        def grip(world, object_pose, held, rot):
            both = held.all(-1)  # (B,) samples that hold with both hands
            if not bool(both.any()):
                return rot
            b = world.shape[0]
            pb = PoseBuilder(self.body, rest, b)  # frames = samples
            pb.G = world[..., :3, :3] @ rest_rot.transpose(-1, -2)
            pb.root = world[:, 0, :3, 3].clone()
            for side in ("left", "right"):
                target = object_pose.float() @ attach[side]
                pb.solve_arm(side, target[:, :3, 3], target[:, :3, :3], elbow_pole(side).expand(b, 3))
            solved = pb.local_rotations().numpy()
            out = rot.copy()
            for side in ("left", "right"):
                idx = arm_ids[side]
                out[:, idx] = np.where(both.numpy()[:, None, None, None], solved[:, idx], rot[:, idx])
            return out

        return grip

    def cached_grasp(self, shape, rest, obj, placement, hands):
        """The grasp initialiser is deterministic and the costliest stage: keep the recent grasps
        (shape, object, placement, hands) so that repeated requests reuse them (read-only)."""
        key = (_rounded(shape), obj.name, _rounded(placement.position), placement.yaw, tuple(hands))
        g = self._grasps.get(key)
        if g is None:
            g = self.grasp(rest, obj, placement, hands=hands)
            self._grasps[key] = g
            while len(self._grasps) > GRASP_CACHE_SIZE:
                self._grasps.popitem(last=False)
        else:
            self._grasps.move_to_end(key)
        return g

    def relaxed_fingers(self, shape, rest, side: str) -> torch.Tensor:
        """The free hand's relaxed fingers for this shape (15, 3, 3), kept per shape and side: they
        cost as much as a fifth of a one-sample request."""
        key = (_rounded(shape), side)
        fingers = self._relaxed.get(key)
        if fingers is None:
            from service.grasp import relaxed_fingers

            fingers = self._relaxed[key] = relaxed_fingers(self.body, rest, side)
            while len(self._relaxed) > GRASP_CACHE_SIZE:
                self._relaxed.popitem(last=False)
        return fingers

    def grasp_hands(self, req: MotionRequest, obj) -> tuple[str, ...]:
        """Which hands grasp at frame 0. `auto`: as the training data does it -- both hands for the
        object's two-handed actions (lift, pass, inspect of a two-handed object, and GRAB's two-handed
        pairs such as binoculars-see), one hand (the right) otherwise; offhand starts in one hand."""
        if req.hands not in HANDS:
            raise RequestError(f"hands {req.hands!r} is not accepted; accepted: {', '.join(HANDS)}")
        if req.intent == "offhand":
            if req.hands == "both":
                raise RequestError("offhand passes the object from one hand to the other; hands must be "
                                   "auto, left or right (the hand that starts)")
            return ("left",) if req.hands == "left" else ("right",)
        if req.hands == "auto":
            two = grasps_with_both_hands(req.intent, obj.name, obj.two_handed)
            return ("left", "right") if two else ("right",)
        return ("left", "right") if req.hands == "both" else (req.hands,)

    def validate(self, req: MotionRequest) -> None:
        if not isinstance(req.keyframes, int) or not KEYFRAMES_MIN <= req.keyframes <= KEYFRAMES_MAX:
            raise RequestError(f"keyframes = {req.keyframes!r}; accepted: an integer in [{KEYFRAMES_MIN}, {KEYFRAMES_MAX}] "
                               f"(the model was trained on {self.networks.T})")
        if not isinstance(req.num_samples, int) or not SAMPLES_MIN <= req.num_samples <= SAMPLES_MAX:
            raise RequestError(f"num_samples = {req.num_samples!r}; accepted: an integer in [{SAMPLES_MIN}, {SAMPLES_MAX}]")
        fps_ok = isinstance(req.fps, (int, float)) and math.isfinite(req.fps)
        if not (fps_ok and FPS_MIN <= req.fps <= FPS_MAX):
            raise RequestError(f"fps = {req.fps!r}; accepted: a number in [{FPS_MIN:g}, {FPS_MAX:g}]")
        if not isinstance(req.seed, int) or not 0 <= req.seed <= SEED_MAX:
            raise RequestError(f"seed = {req.seed!r}; accepted: an integer in [0, {SEED_MAX}]")

    def reach_range(self, rest) -> dict[str, tuple[float, float]]:
        """The accepted object positions (m) for a body at rest: per axis [lo, hi]."""
        pelvis = rest.bone_poses[0, 1, :3, 3].tolist()
        h = pelvis[1]
        return {"x": (pelvis[0] + REACH_X[0], pelvis[0] + REACH_X[1]),
                "y": (REACH_Y[0] * h, REACH_Y[1] * h),
                "z": (pelvis[2] + REACH_Z[0], pelvis[2] + REACH_Z[1])}

    def placement(self, req: MotionRequest, rest, hands: tuple[str, ...]):
        from service.grasp import LATERAL, Placement, default_placement

        rng = self.reach_range(rest)
        accepted = ", ".join(f"{a} in [{lo:.2f}, {hi:.2f}]" for a, (lo, hi) in rng.items())
        if req.object_position is None:
            lateral = 0.0 if len(hands) == 2 else LATERAL[hands[0]] * 0.1
            return default_placement(rest, lateral), accepted
        try:
            pos = [float(v) for v in req.object_position]
        except (TypeError, ValueError):
            pos = []
        if len(pos) != 3 or not all(math.isfinite(v) for v in pos):
            raise RequestError(f"object_position must be three numbers [x, y, z] in metres; accepted: {accepted}")
        for v, (axis, (lo, hi)) in zip(pos, rng.items()):
            if not lo <= v <= hi:
                raise UnreachableError(f"object_position {pos} is out of reach ({axis} = {v:g}); accepted, for this "
                                       f"body shape, in metres relative to the character (root at the origin, "
                                       f"facing +Z): {accepted}")
        return Placement(torch.tensor(pos, dtype=torch.float32)), accepted

    # ---- generation ---------------------------------------------------------------------------
    def warmup(self) -> None:
        """Run one small request through every stage (sessions, grasp, optimizer, body caches)."""
        self.generate(MotionRequest(intent=self.intents[0] if "lift" not in self.intents else "lift",
                                    object="mug" if "mug" in self.objects else self.objects[0], keyframes=3))

    def generate(self, req: MotionRequest, *, on_keyframe=None) -> GenerationResult:
        """on_keyframe(t, rotations, root, object_pose, holding), when given, is called with each
        keyframe as soon as it is final (streaming): t = 0, the grasp, before any network runs, then
        t = 1 .. keyframes-1; per sample, world frame, before in_place: local rotations relative to
        rest (B, J, 3, 3), root (B, 3), object pose (B, 4, 4), holding [left, right] (B, 2). The
        arrays are read-only views; an exception it raises stops the generation."""
        from service.body.shape import body_shape_vector

        timings: dict[str, float] = {}
        t_start = time.perf_counter()
        self.validate(req)
        emb, run_flags = self.intent_embedding(req.intent)
        obj = self._object(req.object)
        condition, known = self._condition(obj, req.intent)
        if not known:
            run_flags.append("unseen_intent_object_pair")
        shape = body_shape_vector(req.shape, self.body.shape_params)  # ShapeError names the accepted range
        hands = self.grasp_hands(req, obj)
        b, n = req.num_samples, req.keyframes

        t0 = time.perf_counter()
        with torch.no_grad():
            rest = self.body.rest(shape)
            placement, accepted = self.placement(req, rest, hands)
            g = self.cached_grasp(shape, rest, obj, placement, hands)
        if not g.reach_error <= REACH_TOLERANCE:
            raise UnreachableError(f"object_position {placement.position.tolist()} is out of reach for this body "
                                   f"shape (the hand misses by {100 * g.reach_error:.1f} cm); accepted: {accepted}")
        timings["grasp_ms"] = 1000 * (time.perf_counter() - t0)

        from service.grasp import finger_ids

        # Frame 0: the grasp. Arms and body from it, fingers from it (relaxed on a free hand), Root at rest.
        rot0 = g.rotations.detach().clone()
        for side in ("left", "right"):
            if side not in hands:
                ids = finger_ids(side)
                rot0[ids] = self.relaxed_fingers(shape, rest, side)
        rot0[0] = torch.eye(3)
        rot0 = rot0.numpy().astype(np.float32)
        root_w0 = g.root.detach().numpy().astype(np.float32)
        offset = np.array([root_w0[0], 0.0, root_w0[2]], np.float32)
        obj_w0 = g.object_pose.detach().numpy().astype(np.float32)
        holding0 = np.array(["left" in hands, "right" in hands])
        if on_keyframe is not None:
            on_keyframe(0, *(np.broadcast_to(a, (b, *a.shape)) for a in (rot0, root_w0, obj_w0, holding0)))

        pose0 = matrix_to_rot6d_np(rot0[self._pose_idx])
        obj0 = np.concatenate([obj_w0[:3, 3] - offset, matrix_to_rot6d_np(obj_w0[:3, :3])])
        t0 = time.perf_counter()
        onehot = np.repeat(condition[None], b, 0)
        phi = self.networks.encode(onehot, np.repeat(emb[None], b, 0), np.repeat(shape.numpy()[None], b, 0),
                                   np.repeat(holding0[None].astype(np.float32), b, 0))
        noise = sample_noise(req.seed, b, n - 1, self.networks.latent)
        timings["encode_ms"] = 1000 * (time.perf_counter() - t0)

        # Per frame state, world frame, torch for the body model and the optimizer.
        rotations = np.repeat(np.repeat(rot0[None, None], b, 0), n, 1)  # (B, F, J, 3, 3)
        root_w = np.zeros((b, n, 3), np.float32)
        root_w[:, 0] = root_w0
        obj_pose = np.repeat(np.repeat(obj_w0[None, None], b, 0), n, 1)  # (B, F, 4, 4)
        holding = np.zeros((b, n, 2), bool)
        holding[:, 0] = holding0
        flags: list[list[str]] = [list(run_flags) for _ in range(b)]
        tracker = self._tracker(obj)
        two_hand_grip = self._two_hand_grip(rest, g) if len(hands) == 2 else None
        # Per frame only the joints the optimizer (and the two-hand grip) read: the arms' chains.
        chain = self.body.chain_closure(list(tracker.world_joints) + self._arm_joints)
        rot0_t = torch.from_numpy(rot0)
        stage = {"networks": 0.0, "fk": 0.0, "optimizer": 0.0}
        with torch.no_grad():
            t0 = time.perf_counter()
            world0 = self.body.forward_kinematics(rest, rot0_t[None, None], torch.from_numpy(root_w0)[None, None])[0]
            state = tracker.start(rest, world0.expand(b, -1, -1, -1),
                                  rot0_t[self._finger_idx][None].expand(b, -1, -1, -1),
                                  torch.from_numpy(obj_w0)[None].expand(b, -1, -1),
                                  torch.from_numpy(holding0)[None].expand(b, -1))
            stage["optimizer"] += time.perf_counter() - t0
            clock = [time.perf_counter()]

            def object_fn(t, pose_t, root_t, logits_t):
                t1 = time.perf_counter()
                stage["networks"] += t1 - clock[0]
                rot = rotations[:, t]
                rot[:, self._finger_idx] = rotations[:, t - 1][:, self._finger_idx]
                rot[:, self._pose_idx] = rot6d_to_matrix_np(pose_t)
                root_w[:, t] = root_t + offset
                world = torch.from_numpy(self.body.forward_kinematics_chain(rest, rot, root_w[:, t], chain))
                t2 = time.perf_counter()
                res = tracker.step(state, world, torch.from_numpy(sigmoid(logits_t.astype(np.float64))))
                pose_now = res.object_pose.numpy()
                obj_pose[:, t] = pose_now
                rot[:, self._finger_idx] = res.fingers.numpy()
                holding[:, t] = res.holding.numpy()
                if two_hand_grip is not None:  # keep both hands on a two-handed object
                    rot[:] = two_hand_grip(world, res.object_pose, res.holding, rot)
                for i, fl in enumerate(res.flags):
                    for f in fl:
                        if f not in flags[i]:
                            flags[i].append(f)
                t3 = time.perf_counter()
                stage["fk"] += t2 - t1
                stage["optimizer"] += t3 - t2
                clock[0] = t3
                if on_keyframe is not None:  # keyframe t is final (the stream's time is in no stage)
                    on_keyframe(t, rot, root_w[:, t], obj_pose[:, t], holding[:, t])
                    clock[0] = time.perf_counter()
                return np.concatenate([pose_now[:, :3, 3] - offset, matrix_to_rot6d_np(pose_now[:, :3, :3])], -1)

            self.networks.rollout(phi, np.repeat(pose0[None], b, 0), np.repeat((root_w0 - offset)[None], b, 0),
                                  np.repeat(obj0[None], b, 0), noise, n, object_fn=object_fn,
                                  contact0=np.repeat(holding0[None].astype(np.float32), b, 0))
            stage["networks"] += time.perf_counter() - clock[0]
        for name, v in stage.items():
            timings[f"{name}_ms"] = 1000 * v

        t0 = time.perf_counter()
        quats, root_w, obj_t, obj_quat, code = motion_arrays(rotations, root_w, obj_pose, holding, req.in_place)
        keyframes, motions = [], []
        for i in range(b):
            m = Motion(fps=self.keyframe_fps, rotations=quats[i], root_translation=root_w[i].astype(np.float32),
                       object_name=obj.name, object_translation=obj_t[i].astype(np.float32),
                       object_rotation=obj_quat[i], holding=code[i], shape=shape.numpy().copy(), flags=flags[i])
            keyframes.append(m)
            motions.append(interpolate_motion(m, float(req.fps)))
        timings["interpolate_ms"] = 1000 * (time.perf_counter() - t0)
        timings["total_ms"] = 1000 * (time.perf_counter() - t_start)
        return GenerationResult(motions=motions, seed=req.seed, timings=timings, keyframe_fps=self.keyframe_fps,
                                keyframes=keyframes)
