"""Memory modules: each maps (x_t, h_{t-1}, dt_t) to the new belief h_t.

Shapes: x (B, Dx), h (B, Dh), dt (B, 1) seconds since the previous query. ``step``
returns the new state (B, Dh). Adding a memory means adding one small module here and
registering it in ``MEMORIES``.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

EPS_TAU = 1e-2  # eps in tau = softplus(.) + eps (seconds)


def ltc_update(h: torch.Tensor, h_hat: torch.Tensor, tau: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
    """The exact LTC step: h(dt) of dh/du = -(h - h^) / tau with h^, tau held fixed.

    h, h_hat, tau (B, Dh); dt (B, 1) or broadcastable. Returns k h + (1 - k) h^ with
    k = exp(-dt / tau).
    """
    k = torch.exp(-dt / tau)
    return k * h + (1 - k) * h_hat


class LTCMemory(nn.Module):
    """Liquid Time-Constant belief (the paper's equations):

    h^ = tanh(W_h [x; h] + b_h),  tau = softplus(W_tau [x; h] + b_tau) + eps,
    k = exp(-dt / tau),  h = k * h + (1 - k) * h^.

    ``constant_dt`` replaces the measured dt by a constant step ("TFP w/o dt");
    ``fixed_tau`` makes tau a learned constant vector (the appendix's fixed-decay case).
    """

    def __init__(self, d_x: int, d_h: int, constant_dt: float | None = None, fixed_tau: bool = False,
                 tau_init: float = 2.0) -> None:
        super().__init__()
        self.d_h = d_h
        self.constant_dt = constant_dt
        self.fixed_tau = fixed_tau
        self.cand = nn.Linear(d_x + d_h, d_h)
        # softplus^-1(tau_init): a start that neither forgets nor freezes
        bias = math.log(math.expm1(tau_init))
        if fixed_tau:
            self.tau_param = nn.Parameter(torch.full((d_h,), bias))
        else:
            self.tau = nn.Linear(d_x + d_h, d_h)
            nn.init.constant_(self.tau.bias, bias)

    def time_constants(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        if self.fixed_tau:
            return (F.softplus(self.tau_param) + EPS_TAU).expand(x.shape[0], -1)
        return F.softplus(self.tau(torch.cat([x, h], -1))) + EPS_TAU

    def candidate(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.cand(torch.cat([x, h], -1)))

    def step(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        if self.constant_dt is not None:
            dt = torch.full_like(dt, self.constant_dt)
        return ltc_update(h, self.candidate(x, h), self.time_constants(x, h), dt)

    def write_gain(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        """g = 1 - k (B, Dh), for the event-alignment analysis."""
        if self.constant_dt is not None:
            dt = torch.full_like(dt, self.constant_dt)
        return 1 - torch.exp(-dt / self.time_constants(x, h))


class GRUMemory(nn.Module):
    """A step-indexed GRU cell: dt is ignored."""

    def __init__(self, d_x: int, d_h: int) -> None:
        super().__init__()
        self.d_h = d_h
        self.cell = nn.GRUCell(d_x, d_h)

    def step(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        return self.cell(x, h)


class S4DMemory(nn.Module):
    """Diagonal state-space memory in recurrent form with zero-order-hold discretisation.

    Dh / 2 complex modes s_j with A_j = -exp(a_j) + i w_j, input u = W_in x (Dh / 2,),
    step size Delta_j = exp(log_delta_j) * r where r = 1 (fixed step, the default, as in
    the paper's ablation) or r = dt / nominal_dt (``use_dt=True``):
    s_j <- exp(A_j Delta_j) s_j + (exp(A_j Delta_j) - 1) / A_j * B_j u_j; the state is
    h = [Re s; Im s] (Dh,).
    """

    def __init__(self, d_x: int, d_h: int, use_dt: bool = False, nominal_dt: float = 0.5) -> None:
        super().__init__()
        if d_h % 2:
            raise ValueError(f"S4DMemory needs an even d_h, got {d_h}")
        n = d_h // 2
        self.d_h, self.n, self.use_dt, self.nominal_dt = d_h, n, use_dt, nominal_dt
        self.inp = nn.Linear(d_x, n)
        self.log_a = nn.Parameter(torch.log(torch.linspace(0.02, 2.0, n)))
        self.w = nn.Parameter(math.pi * torch.arange(n, dtype=torch.float32) / n)
        self.log_delta = nn.Parameter(torch.zeros(n))
        self.b_re = nn.Parameter(torch.ones(n))
        self.b_im = nn.Parameter(torch.zeros(n))

    def step(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        s = torch.complex(h[:, : self.n], h[:, self.n:])
        a = torch.complex(-torch.exp(self.log_a), self.w)
        delta = torch.exp(self.log_delta)
        if self.use_dt:
            delta = delta * (dt / self.nominal_dt)
        else:
            delta = delta.expand(x.shape[0], -1)
        abar = torch.exp(a * delta)
        bbar = (abar - 1) / a * torch.complex(self.b_re, self.b_im)
        s = abar * s + bbar * self.inp(x)
        return torch.cat([s.real, s.imag], -1)


class NoMemory(nn.Module):
    """Reactive: no belief (a zero-width state)."""

    d_h = 0

    def step(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        return h


def build_memory(kind: str, d_x: int, d_h: int, nominal_dt: float) -> nn.Module:
    """The memory module of an agent kind (see ``agents/configs.py``)."""
    if kind == "tfp":
        return LTCMemory(d_x, d_h)
    if kind == "tfp-no-dt":
        return LTCMemory(d_x, d_h, constant_dt=nominal_dt)
    if kind == "fixed-decay":
        return LTCMemory(d_x, d_h, fixed_tau=True)
    if kind == "gru":
        return GRUMemory(d_x, d_h)
    if kind == "s4d":
        return S4DMemory(d_x, d_h, nominal_dt=nominal_dt)
    if kind == "s4d-dt":
        return S4DMemory(d_x, d_h, use_dt=True, nominal_dt=nominal_dt)
    if kind == "reactive":
        return NoMemory()
    raise ValueError(f"unknown memory {kind!r}; valid: {', '.join(MEMORIES)}")


MEMORIES: tuple[str, ...] = ("tfp", "tfp-no-dt", "gru", "s4d", "s4d-dt", "fixed-decay", "reactive")
