"""The per-frame synthesiser: a request -> motions, with onnxruntime for the networks.

    request -> intent embedding (bundle), object one-hot, body shape -> condition encoder -> phi
            -> frame 0: the grasp initialiser (placement.py; the k past frames are it repeated)
            -> roll-out (rollout.py), for t = 1 .. keyframes-1, one call per graph for all samples:
                 arm step -> body step (+ root and contact heads) (networks.py) -> forward
                 kinematics (torch) -> object tracker (tracking.py): object pose and fingers at t
            -> to motions: a public-frame Motion per sample -> interpolation to the requested fps
               (two-handed: the frames between keyframes gripped as well, grip.py)

The networks work in the canonical frame of training (`manifest['canonical_frame']`): the grasp
frame's root at the horizontal origin, y absolute. The service works in the character frame of the
request (the rest body's root at the origin, facing +Z, +Y up;
docs/ARCHITECTURE.md, "Coordinate frames and rotations") and moves
between the two by the grasp root's horizontal offset. Noise: networks.py.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from service.body.rotations import matrix_to_quat_np
from service.motion import HOLD_LEFT, HOLD_RIGHT, Motion
from service.runtime.bundle import check_body, load_bundle
from service.runtime.errors import (  # noqa: F401 (re-exported: the synthesiser's errors)
    RequestError,
    UnknownIntentError,
    UnknownNameError,
    UnknownObjectError,
    UnknownUploadError,
    UnreachableError,
)
from service.runtime.grip import TwoHandGrip, grips
from service.runtime.interpolate import interpolate_motion
from service.runtime.networks import Networks, sample_noise
from service.runtime.placement import REACH_TOLERANCE, GraspStage
from service.runtime.request import GenerationResult, MotionRequest, check_request
from service.runtime.rollout import Frame, roll_out
from service.runtime.stream import FrameAssembler, FrameBatch
from service.runtime.tracking import RigidCarry, make_object_tracker  # noqa: F401 (re-exported)
from service.vocabulary import is_known_pair


@dataclass
class Condition:
    """What a request's networks are conditioned on, and the flags it starts with."""

    obj: object  # the object's spec (service.objects.library.ObjectSpec)
    emb: np.ndarray  # (E,) the intent's embedding
    onehot: np.ndarray  # (51,) the object one-hot (an upload's: a blend)
    shape: torch.Tensor  # the body shape vector
    hands: tuple[str, ...]  # the hands that grasp at frame 0
    flags: list[str]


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


def to_motions(keys: Frame, keyframe_fps: float, req: MotionRequest, object_name: str, shape: np.ndarray,
               flags: list[list[str]], body=None, rest=None) -> tuple[list[Motion], list[Motion]]:
    """Keyframes (B, F, ...) -> a Motion per sample at the keyframe rate, and each at req.fps.
    A motion that grasps with both hands (body and rest given) is resampled by the stream's frame
    assembler, which grips the frames between two-handed keyframes: the stored motion is then the
    streamed one by construction."""
    quats, root_w, obj_t, obj_quat, code = motion_arrays(keys.rot, keys.root, keys.obj, keys.holding, req.in_place)
    keyframes, motions = [], []
    for i in range(quats.shape[0]):
        keyframes.append(Motion(fps=keyframe_fps, rotations=quats[i], root_translation=root_w[i].astype(np.float32),
                                object_name=object_name, object_translation=obj_t[i].astype(np.float32),
                                object_rotation=obj_quat[i], holding=code[i], shape=shape.copy(), flags=flags[i]))
    if body is None or not grips(keys.holding[:, 0]):
        return keyframes, [interpolate_motion(m, float(req.fps)) for m in keyframes]
    frames = FrameAssembler(quats.shape[1], keyframe_fps, float(req.fps), req.in_place, body=body, rest=rest)
    batches = [frames.add(t, keys.rot[:, t], keys.root[:, t], keys.obj[:, t], keys.holding[:, t])
               for t in range(quats.shape[1])]
    out = FrameBatch.concatenate([b for b in batches if b is not None])
    motions = [replace(k, fps=float(req.fps), rotations=out.rotations[i], root_translation=out.root[i],
                       object_translation=out.object_translation[i], object_rotation=out.object_rotation[i],
                       holding=out.holding[i]) for i, k in enumerate(keyframes)]
    return keyframes, motions


class Synthesizer(GraspStage):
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
        from service.grasp import GraspInitialiser

        self._pose_idx = np.array(ARM_IDX + BODY_IDX)
        self._finger_idx = np.array(FINGER_IDX)
        self._arm_joints = [JOINT_INDEX[f"{n}_{s}"] for n in ("upperarm", "lowerarm", "hand") for s in "lr"]
        self._hand_joint = {"left": JOINT_INDEX["hand_l"], "right": JOINT_INDEX["hand_r"]}
        self.grasp = GraspInitialiser(body, landmarks)
        self._grasps: OrderedDict = OrderedDict()  # GraspStage's caches
        self._relaxed: OrderedDict = OrderedDict()
        self._trackers: dict[str, object] = {}
        self._lock = threading.Lock()

    # ---- vocabulary and condition -------------------------------------------------------------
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
        from service.objects.ids import is_upload_id

        if not is_upload_id(name):
            return None
        from service.objects.store import uploaded_object

        uploaded = uploaded_object(name)
        if uploaded is None:
            raise UnknownUploadError.missing(name, self.objects)
        return uploaded

    def _onehot(self, obj, intent: str) -> tuple[np.ndarray, bool]:
        """The object's one-hot (51,) and whether the (intent, object) pair was seen. An uploaded
        object's is a blend of the library objects it resembles (service.objects.resemblance)."""
        uploaded = self._uploaded(obj.name)
        if uploaded is None:
            onehot = np.zeros(len(self.objects), np.float32)
            onehot[self.objects.index(obj.name)] = 1.0
            return onehot, is_known_pair(intent, obj.name)
        from service.objects.resemblance import onehot as blended

        return blended(uploaded.library_distances, intent, self.objects), intent in uploaded.intents

    def condition(self, req: MotionRequest) -> Condition:
        """The request's intent, object, body shape and grasping hands (RequestError if unknown)."""
        from service.body.shape import body_shape_vector

        emb, flags = self.intent_embedding(req.intent)
        obj = self._object(req.object)
        onehot, known = self._onehot(obj, req.intent)
        if not known:
            flags.append("unseen_intent_object_pair")
        shape = body_shape_vector(req.shape, self.body.shape_params)  # ShapeError names the accepted range
        return Condition(obj, emb, onehot, shape, self.grasp_hands(req, obj), flags)

    def encode(self, cond: Condition, holding: np.ndarray) -> np.ndarray:
        """phi (B, P) for holding (B, 2) [left, right] at frame 0."""
        b = holding.shape[0]
        return self.networks.encode(np.repeat(cond.onehot[None], b, 0), np.repeat(cond.emb[None], b, 0),
                                    np.repeat(cond.shape.numpy()[None], b, 0), holding.astype(np.float32))

    def _tracker(self, obj):
        with self._lock:
            if obj.name not in self._trackers:
                self._trackers[obj.name] = make_object_tracker(self.body, self.landmarks, obj,
                                                               **self.optimizer_options)
            return self._trackers[obj.name]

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
        t_start = time.perf_counter()
        check_request(req, self.networks.T)
        cond = self.condition(req)
        b, n = req.num_samples, req.keyframes

        # Frame 0: the grasp.
        t0 = time.perf_counter()
        with torch.no_grad():
            rest = self.body.rest(cond.shape)
            placement, accepted = self.placement(req, rest, cond.hands)
            g = self.cached_grasp(cond.shape, rest, cond.obj, placement, cond.hands)
        if not g.reach_error <= REACH_TOLERANCE:
            raise UnreachableError(f"object_position {placement.position.tolist()} is out of reach for this body "
                                   f"shape (the hand misses by {100 * g.reach_error:.1f} cm); accepted: {accepted}")
        rot0, root0, obj0 = self.grasp_frame(g, cond.hands, cond.shape, rest)
        holding0 = np.array(["left" in cond.hands, "right" in cond.hands])
        frame0 = Frame(*(np.broadcast_to(a, (b, *a.shape)) for a in (rot0, root0, obj0, holding0)))
        timings = {"grasp_ms": 1000 * (time.perf_counter() - t0)}
        if on_keyframe is not None:
            on_keyframe(0, frame0.rot, frame0.root, frame0.obj, frame0.holding)

        # Roll-out: keyframes 1 .. n-1.
        t0 = time.perf_counter()
        phi = self.encode(cond, frame0.holding)
        noise = sample_noise(req.seed, b, n - 1, self.networks.latent)
        timings["encode_ms"] = 1000 * (time.perf_counter() - t0)
        tracker = self._tracker(cond.obj)
        grip = TwoHandGrip(self.body, rest, rot0, root0, obj0) if len(cond.hands) == 2 else None
        flags = [list(cond.flags) for _ in range(b)]
        with torch.no_grad():
            t0 = time.perf_counter()
            rot0_t = torch.from_numpy(rot0)
            world0 = self.body.forward_kinematics(rest, rot0_t[None, None], torch.from_numpy(root0)[None, None])[0]
            state = tracker.start(rest, world0.expand(b, -1, -1, -1),
                                  rot0_t[self._finger_idx][None].expand(b, -1, -1, -1),
                                  torch.from_numpy(obj0)[None].expand(b, -1, -1),
                                  torch.from_numpy(holding0)[None].expand(b, -1))
            start_ms = 1000 * (time.perf_counter() - t0)
            keys, stages = roll_out(self, rest, tracker, state, grip, phi, noise, frame0, flags, emit=on_keyframe)
        timings.update(stages)
        timings["optimizer_ms"] += start_ms

        # To motions.
        t0 = time.perf_counter()
        keyframes, motions = to_motions(keys, self.keyframe_fps, req, cond.obj.name, cond.shape.numpy(), flags,
                                        self.body, rest)
        timings["interpolate_ms"] = 1000 * (time.perf_counter() - t0)
        timings["total_ms"] = 1000 * (time.perf_counter() - t_start)
        return GenerationResult(motions=motions, seed=req.seed, timings=timings, keyframe_fps=self.keyframe_fps,
                                keyframes=keyframes)
