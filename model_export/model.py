"""The IMoS networks (Ghosh et al., Eurographics 2023): condition encoder, arm and body CVAEs.

    ConditionEncoder  [object one-hot 51, text embedding E, shape 6, holding hands 2] -> phi
    ArmCVAE           phi, past k arm rotations, past object pose -> arm joints (latent 32)
    BodyCVAE          phi, the past k frames' body joints refined by a joint self-attention, the arm pose,
                      past object pose, past root -> body joints, root translation, hand contact
                      (latent 100). With `decoupled=False` (the no-decoupling ablation) one BodyCVAE
                      predicts all 22 arm + body joints and there is no ArmCVAE.

Per-frame inference is split into export-friendly step modules with plain tensor inputs; the noise
z ~ N(0, 1) is an input and is scaled through the prior's mean and std inside the graph:

    ConditionEncoder(object_onehot (B,51), text_emb (B,E), shape (B,6), hands (B,2)) -> phi (B,P)
        hands: [left, right] holding at the grasp frame (1/0); absent in configs with hands_input=False
    ArmStep(phi, past_arm (B,k,6,6), past_obj (B,k,9), z (B,32), progress (B,1)) -> arm (B,6,6)
    BodyStep(phi, past_body (B,k,16,6), arm (B,6,6), past_obj (B,k,9), past_root (B,k,3), z (B,100),
             progress (B,1)) -> body (B,16,6), root (B,3), contact_logits (B,2)
    WholeStep(phi, past_pose (B,k,22,6), past_obj, past_root, z, progress) -> pose (B,22,6), root, contact_logits
        progress: where frame t sits in the intent, t / (T - 1) held at 1 past the last training
        keyframe (service.runtime.networks.keyframe_progress); absent in configs with phase_input=False

Translations (root, object) are in the canonical frame: the grasp frame's root at the horizontal
origin (x = z = 0), y up and absolute. Object pose = [translation 3, rotation 6D 6]. All rotations
are 6D (service.body.rotations), local to the parent, relative to rest; outputs are re-orthonormalised.

Normalisation is per sample (LayerNorm): a step computes the same function at every frame, in
training and in serving. (BatchNorm, the first version's, normalised each of the 14 training steps
by that frame's batch statistics but served one running average: frame 1 sat 0.64 running-std off.)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from service.runtime.networks import keyframe_progress

N_ARM, N_BODY = 6, 16
N_POSE = N_ARM + N_BODY  # pose order everywhere: [arm joints (ARM_IDX) | body joints (BODY_IDX)]
OBJ_DIM = 9


@dataclass
class ModelConfig:
    n_objects: int = 51
    text_dim: int = 384
    shape_dim: int = 6
    k: int = 4
    phi_dim: int = 400  # the paper's condition size
    cond_hidden: int = 256
    arm_hidden: int = 192
    arm_latent: int = 32
    arm_blocks: int = 2
    body_hidden: int = 256
    body_latent: int = 100
    body_blocks: int = 2
    att_dim: int = 32  # per-joint token width of the self-attention
    att_heads: int = 4
    attention: bool = True  # False: the no-attention ablation (past body joints flattened)
    # What the attention hands the body condition (JointAttention.read_out): "tokens", its
    # LayerNormed tokens alone (bundles before v6); "residual", the raw past joints plus a
    # zero-initialised projection of the tokens, so that a model starts as the no-attention
    # ablation and uses attention as far as training finds it helps. With "tokens" the
    # no-attention ablation beat the model on MPJPE, FID and accuracy; with the tokens beside the
    # raw joints too (README "Tried after v5, not bundled: v6").
    attention_out: str = "residual"
    decoupled: bool = True  # False: the no-decoupling ablation (one module for the whole body)
    # Joints predicted as a residual on the previous frame (arms: as the authors). Body joints too:
    # the authors predict them absolute, but residual body joints gave a 20-25% lower validation
    # rollout loss (body pose L1 0.054 / 0.051 vs 0.076 / 0.068, seeds 0 / 1) on a 400-sequence
    # prefix of the synthetic dataset; absolute arm joints were worse (0.150 vs 0.141).
    residual_arm: bool = True
    residual_body: bool = True
    norm: str = "layer"  # "layer" | "batch" (bundles before LayerNorm)
    hands_input: bool = True  # the holding hand(s) at the grasp are part of the condition
    zero_init_out: bool = True  # decoders' last layer starts at zero (residual steps start still)
    # The steps see where in the intent the frame is (keyframe_progress). Without it a step knows
    # the phase only from the past k frames, which cannot tell "arrived at the mouth, hold" from
    # "arrived, go back": the model averaged such branches into a blur the classifier did not recognise.
    phase_input: bool = True

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        """A stored config; fields it predates take the value they had then."""
        legacy = {"norm": "batch", "hands_input": False, "zero_init_out": False, "phase_input": False,
                  "attention_out": "tokens"}
        return cls(**{**legacy, **d})


PRESETS: dict[str, dict] = {
    "tiny": dict(phi_dim=16, cond_hidden=16, arm_hidden=16, arm_latent=4, arm_blocks=1, body_hidden=16,
                 body_latent=6, body_blocks=1, att_dim=8, att_heads=2),
    "small": dict(phi_dim=128, cond_hidden=128, arm_hidden=128, body_hidden=128, att_dim=16),
    "default": {},
    "large": dict(cond_hidden=512, arm_hidden=512, body_hidden=1024, att_dim=64, arm_blocks=3, body_blocks=3),
}


# ---- building blocks ---------------------------------------------------------------------------


def gram_schmidt_6d(x: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 6) with orthonormal columns (the first two of a rotation matrix)."""
    m = x.reshape(*x.shape[:-1], 3, 2)
    a, b = m[..., 0], m[..., 1]
    a = F.normalize(a, dim=-1, eps=1e-8)
    b = F.normalize(b - (a * b).sum(-1, keepdim=True) * a, dim=-1, eps=1e-8)
    return torch.stack([a, b], -1).reshape(x.shape)


def sinusoid_table(n: int, d: int) -> torch.Tensor:  # (n, d), Vaswani et al.
    pos = torch.arange(n, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, d, 2, dtype=torch.float32) * (-math.log(10000.0) / d))
    table = torch.zeros(n, d)
    table[:, 0::2] = torch.sin(pos * freq)
    table[:, 1::2] = torch.cos(pos * freq)[:, : d // 2]
    return table


N_PHASE = 7  # phase features of the progress p: p, sin(pi p 2^i), cos(pi p 2^i) for i = 0, 1, 2


def phase_features(progress: torch.Tensor) -> torch.Tensor:  # (B, 1) in [0, 1] -> (B, 7)
    angle = progress * torch.tensor([math.pi, 2 * math.pi, 4 * math.pi])
    return torch.cat([progress, torch.sin(angle), torch.cos(angle)], -1)


NORMS = {"layer": nn.LayerNorm, "batch": nn.BatchNorm1d}


class Block(nn.Sequential):
    """Linear -> LayerNorm (or BatchNorm) -> LeakyReLU."""

    def __init__(self, d_in: int, d_out: int, norm: str = "layer") -> None:
        super().__init__(nn.Linear(d_in, d_out), NORMS[norm](d_out), nn.LeakyReLU(0.2))


class SkipMLP(nn.Module):
    """x -> hidden, then `blocks` residual layers each seeing [h, x] (skip connections), -> out."""

    def __init__(self, d_in: int, d_hidden: int, d_out: int, blocks: int, norm: str = "layer",
                 zero_out: bool = False) -> None:
        super().__init__()
        self.inp = Block(d_in, d_hidden, norm)
        self.blocks = nn.ModuleList(Block(d_hidden + d_in, d_hidden, norm) for _ in range(blocks))
        self.out = nn.Linear(d_hidden, d_out)
        if zero_out:  # a residual decoder starts at "keep the last frame", not at a random step
            nn.init.zeros_(self.out.weight)
            nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, d_in) -> (B, d_out)
        h = self.inp(x)
        for block in self.blocks:
            h = h + block(torch.cat([h, x], -1))
        return self.out(h)


class Gaussian(nn.Module):
    """A diagonal Gaussian head: (B, d) -> mean (B, L), log-variance (B, L)."""

    def __init__(self, d_in: int, latent: int) -> None:
        super().__init__()
        self.proj = nn.Linear(d_in, 2 * latent)

    def forward(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu, logvar = self.proj(h).chunk(2, -1)
        return mu, logvar.clamp(-10.0, 6.0)


def sample(mu: torch.Tensor, logvar: torch.Tensor, unit: torch.Tensor) -> torch.Tensor:
    """z = mu + sigma * unit, unit ~ N(0, 1) (the reparameterisation)."""
    return mu + torch.exp(0.5 * logvar) * unit


def kl_normal(mu_q, logvar_q, mu_p, logvar_p) -> torch.Tensor:
    """KL(N(mu_q, var_q) || N(mu_p, var_p)) per latent dimension: (B, L) x 4 -> (B, L)."""
    var_ratio = torch.exp(logvar_q - logvar_p)
    mahal = (mu_q - mu_p) ** 2 * torch.exp(-logvar_p)
    return 0.5 * (var_ratio + mahal - 1.0 - (logvar_q - logvar_p))


def flat(x: torch.Tensor) -> torch.Tensor:  # (B, ...) -> (B, prod)
    return x.reshape(x.shape[0], -1)


# ---- condition encoder -------------------------------------------------------------------------


class ConditionEncoder(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.hands_input = cfg.hands_input
        d_in = cfg.n_objects + cfg.text_dim + cfg.shape_dim + (2 if cfg.hands_input else 0)
        self.net = nn.Sequential(Block(d_in, cfg.cond_hidden, cfg.norm), nn.Linear(cfg.cond_hidden, cfg.phi_dim))

    def forward(self, object_onehot, text_emb, shape, hands=None) -> torch.Tensor:
        """(B,51), (B,E), (B,6), hands (B,2) -> phi (B,P)."""
        parts = [object_onehot, text_emb, shape] + ([hands] if self.hands_input else [])
        return self.net(torch.cat(parts, -1))


# ---- arm synthesis -----------------------------------------------------------------------------


class ArmCVAE(nn.Module):
    """Conditional variational autoregressor over the 6 arm joints."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        k, h, lat = cfg.k, cfg.arm_hidden, cfg.arm_latent
        self.phase_input = cfg.phase_input
        self.cond = Block(cfg.phi_dim + k * N_ARM * 6 + k * OBJ_DIM + N_PHASE * cfg.phase_input, h, cfg.norm)
        self.prior = Gaussian(h, lat)
        self.posterior = nn.Sequential(Block(h + N_ARM * 6, h, cfg.norm), Gaussian(h, lat))
        self.decoder = SkipMLP(lat + h, h, N_ARM * 6, cfg.arm_blocks, cfg.norm, zero_out=cfg.zero_init_out)
        self.residual = cfg.residual_arm

    def condition(self, phi, past_arm, past_obj, progress=None) -> torch.Tensor:  # -> c (B, H)
        parts = [phi, flat(past_arm), flat(past_obj)]
        return self.cond(torch.cat(parts + ([phase_features(progress)] if self.phase_input else []), -1))

    def encode(self, c, target_arm) -> tuple[torch.Tensor, torch.Tensor]:  # posterior, training only
        return self.posterior(torch.cat([c, flat(target_arm)], -1))

    def decode(self, z, c, prev_arm) -> torch.Tensor:  # (B,L),(B,H),(B,6,6) -> (B,6,6)
        out = self.decoder(torch.cat([z, c], -1)).reshape(-1, N_ARM, 6)
        return gram_schmidt_6d(prev_arm + out if self.residual else out)


# ---- body synthesis ----------------------------------------------------------------------------


ATTENTION_OUTS = ("tokens", "residual")  # ModelConfig.attention_out


class JointAttention(nn.Module):
    """Sinusoidal joint-index encoding + multi-head self-attention over the joints of the past k frames.

    Each joint is a token carrying its k past 6D rotations, (B, k, J, 6) -> by `out` (ATTENTION_OUTS):
    "tokens" (B, J * d); "residual" (B, J * k * 6).
    """

    def __init__(self, n_joints: int, k: int, d: int, heads: int, out: str = "residual") -> None:
        super().__init__()
        assert d % heads == 0, "att_dim must divide by att_heads"
        if out not in ATTENTION_OUTS:
            raise ValueError(f"attention_out = {out!r}; accepted: {', '.join(ATTENTION_OUTS)}")
        self.heads, self.n_joints, self.mode = heads, n_joints, out
        self.embed = nn.Linear(k * 6, d)
        self.register_buffer("pos", sinusoid_table(n_joints, d), persistent=False)
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.norm = nn.LayerNorm(d)
        if out == "residual":  # starts at zero: the raw past, as without attention
            self.back = nn.Linear(d, k * 6)
            nn.init.zeros_(self.back.weight)
            nn.init.zeros_(self.back.bias)
        self.out_dim = n_joints * (k * 6 if out == "residual" else d)

    def forward(self, past: torch.Tensor) -> torch.Tensor:
        b, k, j, _ = past.shape
        joints = past.permute(0, 2, 1, 3).reshape(b, j, k * 6)  # (B, J, k*6) one token per joint
        x = self.embed(joints) + self.pos  # (B, J, d)
        d = x.shape[-1]
        q, kk, v = (t.reshape(b, j, self.heads, d // self.heads).transpose(1, 2)
                    for t in self.qkv(x).split(d, -1))  # (B, h, J, dh)
        att = torch.softmax(q @ kk.transpose(-1, -2) / math.sqrt(d // self.heads), -1)
        y = (att @ v).transpose(1, 2).reshape(b, j, d)
        return self.read_out(self.norm(x + self.proj(y)), joints)

    def read_out(self, h: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
        """h (B, J, d) attended tokens, joints (B, J, k*6) the raw past -> (B, out_dim)."""
        return flat(joints + self.back(h)) if self.mode == "residual" else flat(h)


class FlattenPast(nn.Module):
    """The no-attention ablation: the past k frames' joints, flattened: (B, k, J, 6) -> (B, k*J*6)."""

    def __init__(self, n_joints: int, k: int) -> None:
        super().__init__()
        self.out_dim = k * n_joints * 6

    def forward(self, past: torch.Tensor) -> torch.Tensor:
        return flat(past)


class BodyCVAE(nn.Module):
    """CVAE over the body joints (or all 22 joints when not decoupled), root translation and contact."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        k, h, lat = cfg.k, cfg.body_hidden, cfg.body_latent
        self.decoupled = cfg.decoupled
        self.n_joints = N_BODY if cfg.decoupled else N_POSE
        self.past = (JointAttention(self.n_joints, k, cfg.att_dim, cfg.att_heads, cfg.attention_out) if cfg.attention
                     else FlattenPast(self.n_joints, k))
        d_arm = N_ARM * 6 if cfg.decoupled else 0
        self.phase_input = cfg.phase_input
        d_in = cfg.phi_dim + self.past.out_dim + d_arm + k * OBJ_DIM + k * 3 + N_PHASE * cfg.phase_input
        self.cond = Block(d_in, h, cfg.norm)
        self.prior = Gaussian(h, lat)
        d_out = self.n_joints * 6 + 3 + 2
        self.posterior = nn.Sequential(Block(h + d_out, h, cfg.norm), Gaussian(h, lat))
        self.decoder = SkipMLP(lat + h, h, d_out, cfg.body_blocks, cfg.norm, zero_out=cfg.zero_init_out)
        residual = ([] if cfg.decoupled else [cfg.residual_arm] * N_ARM) + [cfg.residual_body] * N_BODY
        self.register_buffer("residual", torch.tensor(residual)[:, None])  # (J, 1) bool
        # Root steps are predicted in units of the training data's per-frame std (set before training).
        self.register_buffer("root_scale", torch.full((3,), 0.02))

    def condition(self, phi, past_pose, arm, past_obj, past_root, progress=None) -> torch.Tensor:  # -> c (B, H)
        parts = [phi, self.past(past_pose)] + ([flat(arm)] if self.decoupled else [])
        parts += [flat(past_obj), flat(past_root)] + ([phase_features(progress)] if self.phase_input else [])
        return self.cond(torch.cat(parts, -1))

    def target(self, pose, root, contact, last_root) -> torch.Tensor:  # the posterior's view of frame t
        return torch.cat([flat(pose), (root - last_root) / self.root_scale, contact], -1)

    def encode(self, c, target) -> tuple[torch.Tensor, torch.Tensor]:
        return self.posterior(torch.cat([c, target], -1))

    def decode(self, z, c, prev_pose, last_root):
        """-> pose (B, J, 6), root (B, 3), contact logits (B, 2)."""
        out = self.decoder(torch.cat([z, c], -1))
        n = self.n_joints * 6
        delta = out[:, :n].reshape(-1, self.n_joints, 6)
        pose = gram_schmidt_6d(torch.where(self.residual, prev_pose + delta, delta))
        root = last_root + out[:, n:n + 3] * self.root_scale
        return pose, root, out[:, n + 3:]


# ---- the whole model and its per-frame steps ---------------------------------------------------


class IMoS(nn.Module):
    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = ConditionEncoder(cfg)
        self.arm = ArmCVAE(cfg) if cfg.decoupled else None
        self.body = BodyCVAE(cfg)

    def steps(self) -> dict[str, nn.Module]:
        """The export-friendly per-frame graphs, for inference: this puts the model in eval mode
        (which matters only to legacy BatchNorm configs) and returns the steps in eval mode too, so
        that an exporter restoring their mode leaves the shared layers in eval."""
        self.eval()
        if self.cfg.decoupled:
            steps = {"condition_encoder": self.encoder, "arm_step": ArmStep(self), "body_step": BodyStep(self)}
        else:
            steps = {"condition_encoder": self.encoder, "whole_step": WholeStep(self)}
        return {name: step.eval() for name, step in steps.items()}

    def parameter_counts(self) -> dict[str, int]:
        counts = {name: sum(p.numel() for p in m.parameters())
                  for name, m in (("condition_encoder", self.encoder), ("arm", self.arm), ("body", self.body))
                  if m is not None}
        counts["total"] = sum(p.numel() for p in self.parameters())
        return counts

    def step(self, phi, past_pose, past_obj, past_root, target=None, unit=None, progress=None):
        """One frame. past_pose (B,k,22,6); progress (B,1) (phase_input configs); target (pose (B,22,6), root (B,3), contact (B,2)) selects
        the posterior (training), else z comes from the prior; `unit` (B, L_arm + L_body) is the unit
        noise (zeros if None). Returns pose (B,22,6), root (B,3), contact logits (B,2) and the KL per
        latent dimension (B, L_arm + L_body) (zeros from the prior)."""
        lat_a = self.cfg.arm_latent if self.arm is not None else 0
        if unit is None:
            unit = phi.new_zeros(phi.shape[0], lat_a + self.cfg.body_latent)
        last_pose, last_root = past_pose[:, -1], past_root[:, -1]
        kls = []
        if self.arm is not None:  # the arm first, then the body given the arm
            c = self.arm.condition(phi, past_pose[:, :, :N_ARM], past_obj, progress)
            tgt = None if target is None else target[0][:, :N_ARM]
            z, kl_a = _latent(self.arm, c, tgt, unit[:, :lat_a])
            kls.append(kl_a)
            arm = self.arm.decode(z, c, last_pose[:, :N_ARM])
            c = self.body.condition(phi, past_pose[:, :, N_ARM:], arm, past_obj, past_root, progress)
            prev = last_pose[:, N_ARM:]
        else:
            c = self.body.condition(phi, past_pose, None, past_obj, past_root, progress)
            prev = last_pose
        tgt = None
        if target is not None:
            pose_t, root_t, contact_t = target
            tgt = self.body.target(pose_t[:, N_POSE - self.body.n_joints:], root_t, contact_t, last_root)
        z, kl_b = _latent(self.body, c, tgt, unit[:, lat_a:])
        kls.append(kl_b)
        pose, root, contact = self.body.decode(z, c, prev, last_root)
        if self.arm is not None:
            pose = torch.cat([arm, pose], 1)
        return pose, root, contact, torch.cat(kls, -1)


def _latent(cvae, c, target, unit):
    """z from the posterior given the target (training, with its KL to the prior per dimension),
    else from the prior (KL zeros)."""
    mu_p, lv_p = cvae.prior(c)
    if target is None:
        return sample(mu_p, lv_p, unit), torch.zeros_like(mu_p)
    mu_q, lv_q = cvae.encode(c, target)
    return sample(mu_q, lv_q, unit), kl_normal(mu_q, lv_q, mu_p, lv_p)


def past_index(t: int, k: int) -> list[int]:
    """Frames t-k .. t-1, the grasp frame 0 standing in for frames before it."""
    return [max(i, 0) for i in range(t - k, t)]


def unroll(model: IMoS, phi, pose, root, obj, contact=None, p_own: float = 1.0, posterior: bool = False,
           noise=None, generator=None, carry=None):
    """Generate frames 1..T-1 from the grasp frame 0, autoregressively.

    phi (B,P); pose (B,T,22,6), root (B,T,3), obj (B,T,9) [the object's given path], contact (B,T,2).
    Only frame 0 of pose/root is read unless posterior=True (training): then frame t is the posterior's
    target and, per sample and frame, the fed-back past is the ground truth with probability 1 - p_own
    (scheduled sampling), the model's own (detached) prediction otherwise. With `carry`
    (t, pose_t (B,22,6), root_t (B,3)) -> object (B,9), the object fed back with the model's own
    past is the one its predicted hands carry (closed loop, as served), else the given path.
    noise (B,T-1,L) is the unit noise (zeros: the prior mean; training draws it from `generator`).
    Returns pose (B,T-1,22,6), root (B,T-1,3), contact logits (B,T-1,2), prev pose/root fed before
    each frame (B,T-1,...), kl per latent dimension (B,T-1,L).
    """
    b, n_frames = pose.shape[:2]
    k = model.cfg.k
    lat = (model.cfg.arm_latent if model.arm is not None else 0) + model.cfg.body_latent
    fed_pose, fed_root, fed_obj = [pose[:, 0]], [root[:, 0]], [obj[:, 0]]
    outs = []
    for t in range(1, n_frames):
        idx = past_index(t, k)
        past_pose = torch.stack([fed_pose[i] for i in idx], 1)
        past_root = torch.stack([fed_root[i] for i in idx], 1)
        past_obj = torch.stack([fed_obj[i] for i in idx], 1)
        progress = phi.new_full((b, 1), keyframe_progress(t, n_frames))
        if posterior:
            unit = torch.randn(b, lat, generator=generator) if noise is None else noise[:, t - 1]
            out = model.step(phi, past_pose, past_obj, past_root, (pose[:, t], root[:, t], contact[:, t]), unit,
                             progress)
        else:
            out = model.step(phi, past_pose, past_obj, past_root, None, None if noise is None else noise[:, t - 1],
                             progress)
        outs.append(out + (fed_pose[-1], fed_root[-1]))
        p_pose, p_root = out[0].detach(), out[1].detach()
        p_obj = carry(t, p_pose, p_root) if carry is not None else obj[:, t]
        if posterior and p_own < 1.0:
            own = torch.rand(b, generator=generator) < p_own
            p_pose = torch.where(own[:, None, None], p_pose, pose[:, t])
            p_root = torch.where(own[:, None], p_root, root[:, t])
            p_obj = torch.where(own[:, None], p_obj, obj[:, t])
        elif not posterior:
            p_pose, p_root = out[0], out[1]
        fed_pose.append(p_pose)
        fed_root.append(p_root)
        fed_obj.append(p_obj)
    pose_o, root_o, contact_o, kl, prev_pose, prev_root = (torch.stack(x, 1) for x in zip(*outs))
    return {"pose": pose_o, "root": root_o, "contact": contact_o, "kl": kl,
            "prev_pose": prev_pose, "prev_root": prev_root}


class ArmStep(nn.Module):
    """phi (B,P), past_arm (B,k,6,6), past_obj (B,k,9), z (B,32) unit noise, progress (B,1) -> arm (B,6,6)."""

    def __init__(self, model: IMoS) -> None:
        super().__init__()
        self.arm = model.arm

    def forward(self, phi, past_arm, past_obj, z, progress=None):
        c = self.arm.condition(phi, past_arm, past_obj, progress)
        mu, logvar = self.arm.prior(c)
        return self.arm.decode(sample(mu, logvar, z), c, past_arm[:, -1])


class BodyStep(nn.Module):
    """phi, past_body (B,k,16,6), arm (B,6,6), past_obj (B,k,9), past_root (B,k,3), z (B,100), progress
    (B,1) -> body (B,16,6), root (B,3), contact_logits (B,2)."""

    def __init__(self, model: IMoS) -> None:
        super().__init__()
        self.body = model.body

    def forward(self, phi, past_body, arm, past_obj, past_root, z, progress=None):
        c = self.body.condition(phi, past_body, arm, past_obj, past_root, progress)
        mu, logvar = self.body.prior(c)
        return self.body.decode(sample(mu, logvar, z), c, past_body[:, -1], past_root[:, -1])


class WholeStep(nn.Module):
    """The no-decoupling ablation: phi, past_pose (B,k,22,6), past_obj, past_root, z (B,100)
    -> pose (B,22,6), root (B,3), contact_logits (B,2)."""

    def __init__(self, model: IMoS) -> None:
        super().__init__()
        self.body = model.body

    def forward(self, phi, past_pose, past_obj, past_root, z, progress=None):
        c = self.body.condition(phi, past_pose, None, past_obj, past_root, progress)
        mu, logvar = self.body.prior(c)
        return self.body.decode(sample(mu, logvar, z), c, past_pose[:, -1], past_root[:, -1])


def build_model(size: str = "default", ablation: str | None = None, text_dim: int = 384, **overrides) -> IMoS:
    """A model of a preset size, with an ablation applied ('no-attention', 'no-decoupling'; the
    'random-text' ablation changes the text embeddings, not the networks)."""
    if size not in PRESETS:
        raise ValueError(f"unknown model size {size!r}; accepted: {', '.join(PRESETS)}")
    params = dict(PRESETS[size], text_dim=text_dim, **overrides)
    if ablation == "no-attention":
        params["attention"] = False
    elif ablation == "no-decoupling":
        params["decoupled"] = False
    elif ablation not in (None, "none", "random-text"):
        raise ValueError(f"unknown ablation {ablation!r}; accepted: {', '.join(ABLATIONS)}")
    return IMoS(ModelConfig(**params))


ABLATIONS = ("none", "random-text", "no-attention", "no-decoupling")
