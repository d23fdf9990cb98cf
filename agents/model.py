"""The shared policy network: observation encoder, swappable memory, and a flow-matching
action-chunk decoder whose blocks are AdaLN-modulated by c = z_tau + W_m h.

Shapes: B batch, T queries, H horizon, Da action dim, Do flat observation dim,
Dx observation summary, Dh belief, L instruction tokens.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from .configs import IMAGE_ENCODERS, PolicyConfig
from .memory import build_memory


class ObsEncoder(nn.Module):
    """x = MLP([phi_state(s); phi_lang(tokens)]) (B, Dx).

    State: the flattened, normalised state observation (B, Do). Language: a learned
    embedding of the instruction's tokens, mean-pooled over non-padding tokens (a
    pretrained text encoder can replace ``embed`` behind the same interface).
    Optional RGB: a small CNN per camera, features concatenated; ``cfg.image_encoder``
    picks it (:func:`image_cnn`).
    """

    def __init__(self, cfg: PolicyConfig, obs_dim: int, vocab_size: int, n_cameras: int = 0) -> None:
        super().__init__()
        self.embed = nn.Embedding(vocab_size, cfg.instr_dim, padding_idx=0)
        self.cnns = nn.ModuleList([image_cnn(cfg.image_encoder, 64) for _ in range(n_cameras)])
        self.mlp = nn.Sequential(
            nn.Linear(obs_dim + cfg.instr_dim + 64 * n_cameras, cfg.enc_hidden), nn.SiLU(),
            nn.Linear(cfg.enc_hidden, cfg.enc_hidden), nn.SiLU(),
            nn.Linear(cfg.enc_hidden, cfg.d_x))

    def forward(self, obs: torch.Tensor, tokens: torch.Tensor, images: list[torch.Tensor] | None = None) -> torch.Tensor:
        mask = (tokens > 0).float().unsqueeze(-1)
        lang = (self.embed(tokens) * mask).sum(1) / mask.sum(1).clamp(min=1.0)
        feats = [obs, lang]
        for cnn, img in zip(self.cnns, images or []):
            feats.append(cnn(img))
        return self.mlp(torch.cat(feats, -1))


def image_cnn(kind: str, out: int) -> nn.Module:
    """A camera's encoder, (B, 3, H, W) images scaled to [0, 1], any size -> (B, out).

    ``pool``: three stride-2 convolutions, average-pooled to 4 x 4 (the first rgb agents').
    ``keypoints``: two stride-2 convolutions and a 1 x 1 one at 1/4 resolution, then a
    spatial softmax (robomimic's and Diffusion Policy's image head): each of 32 channels
    becomes the expected (x, y) of its activation, in [-1, 1], so where things are
    survives pooling; a linear layer maps the 64 coordinates to ``out``. About the cost
    of ``pool``.
    """
    if kind == "pool":
        return nn.Sequential(
            nn.Conv2d(3, 16, 5, stride=2, padding=2), nn.SiLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.SiLU(),
            nn.Conv2d(32, 32, 3, stride=2, padding=1), nn.SiLU(),
            nn.AdaptiveAvgPool2d(4), nn.Flatten(), nn.Linear(32 * 16, out))
    if kind == "keypoints":
        return nn.Sequential(
            nn.Conv2d(3, 16, 5, stride=2, padding=2), nn.SiLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.SiLU(),
            nn.Conv2d(32, 32, 1),
            SpatialSoftmax(), nn.Linear(2 * 32, out))
    raise ValueError(f"unknown image encoder {kind!r}; valid: {', '.join(IMAGE_ENCODERS)}")


class SpatialSoftmax(nn.Module):
    """(B, C, H, W) feature maps -> (B, 2C): per channel the softmax-weighted mean pixel
    position (x then y, in [-1, 1]), with a learned temperature."""

    def __init__(self) -> None:
        super().__init__()
        self.log_temp = nn.Parameter(torch.zeros(()))

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        b, c, h, w = f.shape
        att = torch.softmax(f.flatten(2) / self.log_temp.exp(), -1).view(b, c, h, w)
        xs = torch.linspace(-1.0, 1.0, w, device=f.device)
        ys = torch.linspace(-1.0, 1.0, h, device=f.device)
        return torch.cat([(att.sum(2) * xs).sum(-1), (att.sum(3) * ys).sum(-1)], -1)


def timestep_embedding(tau: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal PE of flow time tau (B,) in [0, 1] -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(1000.0) * torch.arange(half, dtype=torch.float32, device=tau.device) / half)
    ang = 100.0 * tau[:, None] * freqs[None]  # tau scaled to [0, 100] before the sinusoids
    return torch.cat([torch.sin(ang), torch.cos(ang)], -1)


class AdaLNBlock(nn.Module):
    """z + gate * MLP(LN(z) * (1 + scale) + shift), with (shift, scale, gate) = W c."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(width, elementwise_affine=False)
        self.mlp = nn.Sequential(nn.Linear(width, 2 * width), nn.SiLU(), nn.Linear(2 * width, width))
        self.mod = nn.Linear(width, 3 * width)
        nn.init.zeros_(self.mod.weight)
        nn.init.zeros_(self.mod.bias)

    def forward(self, z: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift, scale, gate = self.mod(F.silu(c)).chunk(3, -1)
        return z + (1 + gate) * self.mlp(self.norm(z) * (1 + scale) + shift)


class FlowDecoder(nn.Module):
    """Velocity v(a_tau, tau | x, h) (B, H * Da); every block AdaLN-modulated by
    c = z_tau + m, m = W_m h + b_m (m = 0 without memory), z_tau = MLP(PE(tau)) with swish."""

    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        w = cfg.dec_width
        self.cfg = cfg
        self.inp = nn.Linear(cfg.horizon * cfg.action_dim + cfg.d_x, w)
        self.time = nn.Sequential(nn.Linear(w, w), nn.SiLU(), nn.Linear(w, w))
        self.belief = nn.Linear(cfg.d_h, w) if cfg.d_h > 0 else None
        self.blocks = nn.ModuleList([AdaLNBlock(w) for _ in range(cfg.dec_blocks)])
        self.out = nn.Sequential(nn.LayerNorm(w), nn.Linear(w, cfg.horizon * cfg.action_dim))

    def belief_term(self, h: torch.Tensor) -> torch.Tensor | None:
        """m = W_m h + b_m (B, width), or None without memory."""
        return None if self.belief is None else self.belief(h)

    def conditioning(self, tau: torch.Tensor, m: torch.Tensor | None) -> torch.Tensor:
        """c = z_tau + m (B, width), ``m`` from :meth:`belief_term`."""
        c = self.time(timestep_embedding(tau, self.cfg.dec_width))
        return c if m is None else c + m

    def forward(self, a_tau: torch.Tensor, tau: torch.Tensor, x: torch.Tensor, m: torch.Tensor | None) -> torch.Tensor:
        """Velocity for noisy chunks a_tau (B, H * Da) at flow times tau (B,), given x (B, Dx)
        and the belief term m = :meth:`belief_term` (h) (computed once per query by callers)."""
        c = self.conditioning(tau, m)
        z = self.inp(torch.cat([a_tau, x], -1))
        for blk in self.blocks:
            z = blk(z, c)
        return self.out(z)


class MemoryPolicy(nn.Module):
    """Encoder + memory + flow decoder, with observation/action normalisation buffers.

    Two modes of the memory, as TorchRL keeps them in one module: :meth:`step_memory`
    (one query, what an agent runs) and :meth:`unroll` (T consecutive queries, what
    training runs); a test checks that they agree.
    """

    def __init__(self, cfg: PolicyConfig, obs_dim: int, vocab_size: int, n_cameras: int = 0) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = ObsEncoder(cfg, obs_dim, vocab_size, n_cameras)
        self.memory = build_memory(cfg.memory, cfg.d_x, cfg.d_h, cfg.nominal_dt)
        self.decoder = FlowDecoder(cfg)
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        self.register_buffer("act_mean", torch.zeros(cfg.action_dim))
        self.register_buffer("act_std", torch.ones(cfg.action_dim))

    def initial_state(self, batch: int) -> torch.Tensor:
        """Zero belief (B, Dh)."""
        return torch.zeros(batch, self.cfg.d_h)

    def encode(self, obs: torch.Tensor, tokens: torch.Tensor, images=None) -> torch.Tensor:
        return self.encoder((obs - self.obs_mean) / self.obs_std, tokens, images)

    def action_reference(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, 1, Da) offset the chunk is predicted relative to: the current arm joints
        (raw, unnormalised state) when ``relative_actions``, else zero."""
        ref = torch.zeros(obs.shape[0], 1, self.cfg.action_dim, device=obs.device)
        if self.cfg.relative_actions:
            ref[:, 0, : self.cfg.arm_dims] = obs[:, : self.cfg.arm_dims]
        return ref

    def step_memory(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor, is_init: torch.Tensor) -> torch.Tensor:
        """New belief (B, Dh); rows with ``is_init`` (B, 1) start from zero."""
        h = torch.where(is_init, torch.zeros_like(h), h)
        return self.memory.step(x, h, dt)

    def memory_gates(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor,
                     is_init: torch.Tensor) -> dict[str, torch.Tensor]:
        """The memory's gates (``tau``, ``k``, ``g``, each (B, Dh)) for the update
        :meth:`step_memory` makes from the same arguments; {} for a memory without one."""
        gates = getattr(self.memory, "gates", None)
        if gates is None or self.cfg.d_h == 0:
            return {}
        return gates(x, torch.where(is_init, torch.zeros_like(h), h), dt)

    def unroll(self, x: torch.Tensor, h0: torch.Tensor, dt: torch.Tensor, is_init: torch.Tensor,
               valid: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Sequence mode: the belief over T queries.

        Args:
            x: encoded observations (B, T, Dx).
            h0: belief before the first query (B, Dh).
            dt: seconds since each query's previous one (B, T, 1).
            is_init: (B, T, 1) True at an episode's first query (the belief restarts there).
            valid: (B, T) False on padding past an episode's end: the belief is held there.

        Returns:
            hs (B, T, Dh), the belief after each query, and the final belief (B, Dh).
        """
        h, hs = h0, []
        for j in range(x.shape[1]):
            h_new = self.step_memory(x[:, j], h, dt[:, j], is_init[:, j])
            h = h_new if valid is None else torch.where(valid[:, j:j + 1], h_new, h)
            hs.append(h)
        return torch.stack(hs, 1), h

    @classmethod
    def from_checkpoint(cls, ck: dict[str, Any]) -> MemoryPolicy:
        """The policy of a loaded checkpoint (``tfp_bench.agents.checkpoint.load_checkpoint``), in
        eval mode."""
        policy = cls(PolicyConfig(**{"image_encoder": "pool", **ck["policy_config"]}), ck["obs_dim"],
                     len(ck["vocab"]), len(ck["camera_keys"]))  # checkpoints before the field had ``pool``
        policy.load_state_dict(ck["state_dict"])
        return policy.eval()

    def flow_loss(self, x: torch.Tensor, h: torch.Tensor, chunk: torch.Tensor, generator: torch.Generator,
                  weight: torch.Tensor | None = None, ref: torch.Tensor | None = None) -> torch.Tensor:
        """Mean flow-matching loss over chunks (B, H, Da) given x (B, Dx), h (B, Dh) and the
        action reference (B, 1, Da) from :meth:`action_reference`. Noise and flow times are
        drawn on the CPU ``generator`` whatever the model's device, so a seed gives the same
        random streams on CPU and GPU."""
        if ref is not None:
            chunk = chunk - ref
        a1 = ((chunk - self.act_mean) / self.act_std).flatten(1)
        a0 = torch.randn(a1.shape, generator=generator).to(a1.device)
        tau = torch.rand(a1.shape[0], generator=generator).to(a1.device)
        a_tau = (1 - tau[:, None]) * a0 + tau[:, None] * a1
        err = ((self.decoder(a_tau, tau, x, self.decoder.belief_term(h)) - (a1 - a0)) ** 2).mean(-1)
        if weight is None:
            return err.mean()
        return (err * weight).sum() / weight.sum().clamp(min=1.0)

    @torch.no_grad()
    def sample(self, x: torch.Tensor, h: torch.Tensor, generator: torch.Generator,
               ref: torch.Tensor | None = None, noise_scale: float = 1.0) -> torch.Tensor:
        """Chunks (B, H, Da) by Euler integration of the flow from Gaussian noise (scaled by
        ``noise_scale``; 0 integrates from the noise mean, a deterministic chunk), plus the
        action reference (B, 1, Da) when given."""
        cfg = self.cfg
        a = noise_scale * torch.randn(x.shape[0], cfg.horizon * cfg.action_dim, generator=generator).to(x.device)
        n = cfg.euler_steps
        m = self.decoder.belief_term(h)  # the belief's projection is the same at every Euler step
        for i in range(n):
            tau = torch.full((x.shape[0],), i / n, device=x.device)
            a = a + self.decoder(a, tau, x, m) / n
        out = a.view(-1, cfg.horizon, cfg.action_dim) * self.act_std + self.act_mean
        return out if ref is None else out + ref
