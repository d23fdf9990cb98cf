"""Memory modules: each maps (x_t, h_{t-1}, dt_t) to the new belief h_t.

Shapes: x (B, Dx), h (B, Dh), dt (B, 1) seconds since the previous query. ``step``
returns the new state (B, Dh). ``gates(x, h, dt)`` (optional) returns, for the update
``step`` would make, the memory's own gate as tensors (B, Dh): ``k`` the retention (the
share of the previous belief kept), ``g = 1 - k`` the write gain, and ``tau`` the time
constant in seconds where the memory has one; the event-alignment analysis
(``tfp_bench.analysis``) reads them. A memory without a gate has no ``gates``.

``MEMORIES`` is the one table of memories: each row is a built-in learned agent of the
same name (its config, its agent class, its CLI name and its tests derive from the row).
Adding a memory is one small module here and one row. A memory from another package
plugs in without touching this one: an entry point in the group ``tfp_bench.memories``
names its class (the agent is then called by the entry point's name), or the agent is
called by the class's ``package.module:Class`` target (``--memory`` on the CLI);
``memory_spec`` resolves all three.
"""

from __future__ import annotations

import functools
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import torch
from torch import nn
from torch.nn import functional as F

from tfp_bench.core.targets import load_target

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
        return self.gates(x, h, dt)["g"]

    def gates(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> dict[str, torch.Tensor]:
        """tau, k = exp(-dt / tau) and g = 1 - k (B, Dh) of the update ``step`` makes."""
        if self.constant_dt is not None:
            dt = torch.full_like(dt, self.constant_dt)
        tau = self.time_constants(x, h)
        k = torch.exp(-dt / tau)
        return {"tau": tau, "k": k, "g": 1 - k}


class GRUMemory(nn.Module):
    """A step-indexed GRU cell: dt is ignored."""

    def __init__(self, d_x: int, d_h: int) -> None:
        super().__init__()
        self.d_h = d_h
        self.cell = nn.GRUCell(d_x, d_h)

    def step(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        return self.cell(x, h)

    def gates(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> dict[str, torch.Tensor]:
        """The update gate z of ``h' = (1 - z) n + z h`` as the retention k = z, and
        g = 1 - z (B, Dh); a GRU has no time constant."""
        c = self.cell
        gi = F.linear(x, c.weight_ih, c.bias_ih).chunk(3, -1)
        gh = F.linear(h, c.weight_hh, c.bias_hh).chunk(3, -1)
        z = torch.sigmoid(gi[1] + gh[1])
        return {"k": z, "g": 1 - z}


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

    def gates(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per mode the retention k = |exp(A Delta)| (repeated for the real and imaginary
        halves of h), g = 1 - k and tau = nominal_dt / (Re(-A) Delta_0) in seconds (a step counted as
        ``nominal_dt``), all (B, Dh). With the fixed step they do not depend on x, h or dt."""
        delta0 = torch.exp(self.log_delta)
        delta = delta0 * (dt / self.nominal_dt) if self.use_dt else delta0.expand(x.shape[0], -1)
        rate = torch.exp(self.log_a)  # -Re(A)
        k = torch.exp(-rate * delta)
        tau = (self.nominal_dt / (rate * delta0)).expand_as(k)
        k, tau = torch.cat([k, k], -1), torch.cat([tau, tau], -1)
        return {"tau": tau, "k": k, "g": 1 - k}


class NoMemory(nn.Module):
    """Reactive: no belief (a zero-width state)."""

    d_h = 0

    def step(self, x: torch.Tensor, h: torch.Tensor, dt: torch.Tensor) -> torch.Tensor:
        return h


@dataclass(frozen=True)
class MemorySpec:
    """One row of ``MEMORIES``.

    Attributes:
        build: ``build(d_x, d_h, nominal_dt) -> module`` with ``step(x, h, dt) -> h``.
        uses_dt: whether the belief update reads the measured dt (a test checks that
            the others ignore it).
        stateful: False for a memoryless agent (d_h = 0).
        summary: one line for ``tfp-bench list`` and the docs.
    """

    build: Callable[[int, int, float], nn.Module]
    uses_dt: bool
    summary: str
    stateful: bool = True


MEMORIES: dict[str, MemorySpec] = {
    "tfp": MemorySpec(lambda d_x, d_h, dt0: LTCMemory(d_x, d_h), True,
                      "LTC belief updated with the measured dt (the paper's TFP)"),
    "tfp-no-dt": MemorySpec(lambda d_x, d_h, dt0: LTCMemory(d_x, d_h, constant_dt=dt0), False,
                            "LTC belief with dt replaced by the constant nominal_dt"),
    "gru": MemorySpec(lambda d_x, d_h, dt0: GRUMemory(d_x, d_h), False, "step-indexed GRU cell"),
    "s4d": MemorySpec(lambda d_x, d_h, dt0: S4DMemory(d_x, d_h, nominal_dt=dt0), False,
                      "diagonal state-space memory, fixed step"),
    "s4d-dt": MemorySpec(lambda d_x, d_h, dt0: S4DMemory(d_x, d_h, use_dt=True, nominal_dt=dt0), True,
                         "diagonal state-space memory, step scaled by the measured dt"),
    "fixed-decay": MemorySpec(lambda d_x, d_h, dt0: LTCMemory(d_x, d_h, fixed_tau=True), True,
                              "LTC with learned constant time constants, measured dt"),
    "reactive": MemorySpec(lambda d_x, d_h, dt0: NoMemory(), False, "no memory", stateful=False),
}


#: the entry-point group through which another package adds a memory:
#: ``[project.entry-points."tfp_bench.memories"] leaky = "mypkg.memory:LeakyMemory"``
ENTRY_POINT_GROUP = "tfp_bench.memories"


def _path_state() -> tuple[tuple[str, int], ...]:
    """sys.path with each folder's modification time: installing a package changes it."""
    out = []
    for entry in sys.path:
        try:
            out.append((entry, os.stat(entry or ".").st_mtime_ns))
        except OSError:
            out.append((entry, -1))
    return tuple(out)


@functools.lru_cache(maxsize=4)
def _scan_plugins(state: tuple[tuple[str, int], ...]) -> tuple[tuple[str, str], ...]:
    from importlib.metadata import entry_points

    return tuple((ep.name, ep.value) for ep in entry_points(group=ENTRY_POINT_GROUP))


def plugin_memories() -> dict[str, str]:
    """Memory name -> ``module:Class`` of the installed entry points (a built-in name wins).
    The scan of installed packages (about 80 ms) is kept until sys.path or one of its
    folders changes, which installing a package does."""
    return {name: value for name, value in _scan_plugins(_path_state()) if name not in MEMORIES}


def memory_names() -> tuple[str, ...]:
    """The built-in memories, then the installed plugins'."""
    return (*MEMORIES, *sorted(plugin_memories()))


def is_memory_target(obj: object) -> bool:
    """Whether ``obj`` (what a ``module:Class`` target names) is a memory: a
    :class:`MemorySpec`, or an ``nn.Module`` subclass with a ``step`` method."""
    return isinstance(obj, MemorySpec) or (isinstance(obj, type) and issubclass(obj, nn.Module)
                                           and callable(getattr(obj, "step", None)))


@cache
def spec_from_target(target: str) -> MemorySpec:
    """The row of a memory named by ``package.module:Class``: a :class:`MemorySpec` object
    as it is, or an ``nn.Module`` class built as ``Class(d_x, d_h)`` whose ``step(x, h, dt)``
    gives the new belief (class attributes ``uses_dt`` (default True) and ``stateful``
    (default True) fill the row). ValueError says what could not be loaded."""

    obj = load_target(target, "memory")
    if isinstance(obj, MemorySpec):
        return obj
    if not is_memory_target(obj):
        raise ValueError(f"{target!r} names {getattr(obj, '__name__', type(obj).__name__)}, which is neither a "
                         "MemorySpec nor an nn.Module class with step(x, h, dt) -> h")
    cls = obj
    summary = ((cls.__doc__ or "").strip().splitlines() or [f"memory {target}"])[0]
    return MemorySpec(lambda d_x, d_h, dt0: cls(d_x, d_h), bool(getattr(cls, "uses_dt", True)), summary,
                      stateful=bool(getattr(cls, "stateful", True)))


def memory_spec(kind: str) -> MemorySpec:
    """The row of a memory: a built-in name, an installed plugin's name (entry-point group
    ``tfp_bench.memories``) or a ``package.module:Class`` target; ValueError listing the
    valid names otherwise."""
    if kind in MEMORIES:
        return MEMORIES[kind]
    plugins = plugin_memories()
    if kind in plugins:
        return spec_from_target(plugins[kind])
    if ":" in kind:
        return spec_from_target(kind)
    raise ValueError(f"unknown memory {kind!r}; valid: {', '.join((*MEMORIES, *sorted(plugins)))} "
                     "(or 'package.module:Class')")


def build_memory(kind: str, d_x: int, d_h: int, nominal_dt: float) -> nn.Module:
    """The memory module of a kind (a key of ``MEMORIES``)."""
    return memory_spec(kind).build(d_x, d_h, nominal_dt)
