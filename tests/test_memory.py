"""The memory modules, against the properties stated in the paper's appendix."""

from __future__ import annotations

import math

import pytest
import torch

from tfp_bench.agents.configs import config_for
from tfp_bench.agents.memory import MEMORIES, LTCMemory, ltc_update, memory_spec
from tfp_bench.agents.model import MemoryPolicy

D_X, D_H = 12, 16


def _gen(seed=0):
    return torch.Generator().manual_seed(seed)


def test_ltc_update_is_the_exact_ode_solution():
    g = _gen()
    h0 = torch.randn(4, D_H, generator=g)
    h_hat = torch.tanh(torch.randn(4, D_H, generator=g))
    tau = torch.rand(4, D_H, generator=g) * 2 + 0.05
    dt = torch.tensor([[0.15], [0.3], [0.5], [1.7]])
    # integrate dh/du = -(h - h^) / tau with many small RK4 steps
    n = 2000
    h = h0.double().clone()
    du = dt.double() / n
    f = lambda y: -(y - h_hat.double()) / tau.double()  # noqa: E731
    for _ in range(n):
        k1 = f(h); k2 = f(h + du / 2 * k1); k3 = f(h + du / 2 * k2); k4 = f(h + du * k3)  # noqa: E702
        h = h + du / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    torch.testing.assert_close(ltc_update(h0, h_hat, tau, dt).double(), h, atol=1e-6, rtol=1e-6)


def test_retention_composes():
    g = _gen(1)
    h = torch.randn(3, D_H, generator=g)
    h_hat = torch.randn(3, D_H, generator=g)
    tau = torch.rand(3, D_H, generator=g) + 0.1
    d1, d2 = torch.tensor([[0.2]]), torch.tensor([[0.35]])
    two = ltc_update(ltc_update(h, h_hat, tau, d1), h_hat, tau, d2)
    torch.testing.assert_close(two, ltc_update(h, h_hat, tau, d1 + d2))
    torch.testing.assert_close(torch.exp(-(d1 + d2) / tau), torch.exp(-d1 / tau) * torch.exp(-d2 / tau))


@pytest.mark.parametrize("k", [0.3, 0.8, 0.95])
def test_stationary_variance(k):
    s = 0.7
    g = _gen(2)
    tau = torch.full((1, 2000), 1.0)
    dt = torch.tensor([[-math.log(k)]])  # so that exp(-dt / tau) = k
    h = torch.zeros(1, 2000)
    samples = []
    for t in range(3000):
        h = ltc_update(h, s * torch.randn(1, 2000, generator=g), tau, dt)
        if t >= 500:
            samples.append(h)
    var = torch.cat(samples).var().item()
    expected = s * s * (1 - k) / (1 + k)
    assert var == pytest.approx(expected, rel=0.05)


def test_module_step_uses_candidate_and_time_constants():
    torch.manual_seed(0)
    m = LTCMemory(D_X, D_H)
    x, h, dt = torch.randn(5, D_X), torch.randn(5, D_H), torch.rand(5, 1)
    expected = ltc_update(h, m.candidate(x, h), m.time_constants(x, h), dt)
    torch.testing.assert_close(m.step(x, h, dt), expected)
    assert (m.time_constants(x, h) > 0).all()


def test_tfp_and_tfp_no_dt_differ_only_in_dt():
    torch.manual_seed(0)
    tfp = LTCMemory(D_X, D_H)
    no_dt = LTCMemory(D_X, D_H, constant_dt=0.5)
    no_dt.load_state_dict(tfp.state_dict())
    x, h = torch.randn(3, D_X), torch.randn(3, D_H)
    half = torch.full((3, 1), 0.5)
    torch.testing.assert_close(tfp.step(x, h, half), no_dt.step(x, h, half))
    other = torch.tensor([[0.15], [0.3], [0.45]])
    torch.testing.assert_close(no_dt.step(x, h, other), no_dt.step(x, h, half))
    assert not torch.allclose(tfp.step(x, h, other), tfp.step(x, h, half))


def test_fixed_decay_tau_ignores_the_input():
    m = LTCMemory(D_X, D_H, fixed_tau=True)
    a = m.time_constants(torch.randn(2, D_X), torch.randn(2, D_H))
    b = m.time_constants(torch.randn(2, D_X), torch.randn(2, D_H))
    torch.testing.assert_close(a, b)


STATEFUL = [name for name, spec in MEMORIES.items() if spec.stateful]


def _policy(agent: str, obs_dim: int = 5, vocab: int = 4) -> MemoryPolicy:
    torch.manual_seed(0)
    return MemoryPolicy(config_for(agent, d_h=D_H if memory_spec(agent).stateful else 0, d_x=D_X), obs_dim, vocab)


@pytest.mark.parametrize("agent", list(MEMORIES))
def test_reset_at_episode_boundaries(agent):
    p = _policy(agent)
    x = torch.randn(2, D_X)
    h = torch.randn(2, p.cfg.d_h)
    dt = torch.full((2, 1), 0.5)
    init = torch.tensor([[True], [False]])
    out = p.step_memory(x, h, dt, init)
    fresh = p.step_memory(x, torch.zeros_like(h), dt, torch.tensor([[False], [False]]))
    torch.testing.assert_close(out[0], fresh[0])
    if memory_spec(agent).stateful:
        assert not torch.allclose(out[1], fresh[1])


@pytest.mark.parametrize("agent", list(MEMORIES))
def test_the_table_says_which_memories_read_dt(agent):
    """``MemorySpec.uses_dt`` is behaviour: the belief changes with dt exactly when it says so."""
    p = _policy(agent)
    x, h = torch.randn(3, D_X), torch.randn(3, p.cfg.d_h)
    no_init = torch.zeros(3, 1, dtype=torch.bool)
    short = p.step_memory(x, h, torch.full((3, 1), 0.15), no_init)
    long = p.step_memory(x, h, torch.full((3, 1), 0.5), no_init)
    assert (not torch.allclose(short, long)) == memory_spec(agent).uses_dt
    assert memory_spec(agent).stateful == (p.cfg.d_h > 0)


def test_unknown_memory_lists_the_table():
    with pytest.raises(ValueError, match=r"unknown memory 'lstm'; valid: tfp, tfp-no-dt, gru, s4d, s4d-dt"):
        memory_spec("lstm")


@pytest.mark.parametrize("agent", STATEFUL)
def test_step_mode_equals_sequence_mode(agent):
    p = _policy(agent)
    g = _gen(3)
    x = torch.randn(2, 5, D_X, generator=g)
    dt = torch.rand(2, 5, 1, generator=g) * 0.5 + 0.15
    is_init = torch.zeros(2, 5, 1, dtype=torch.bool)
    is_init[1, 2] = True  # an episode boundary inside the sequence
    valid = torch.ones(2, 5, dtype=torch.bool)
    valid[0, 4] = False
    h0 = torch.randn(2, D_H, generator=g)
    hs, h_final = p.unroll(x, h0, dt, is_init, valid)
    h = h0
    for j in range(5):
        h_new = p.step_memory(x[:, j], h, dt[:, j], is_init[:, j])
        h = torch.where(valid[:, j:j + 1], h_new, h)
        torch.testing.assert_close(hs[:, j], h)
    torch.testing.assert_close(h_final, h)
    torch.testing.assert_close(hs[0, 4], hs[0, 3])  # held on padding


@pytest.mark.parametrize("agent", STATEFUL)
def test_step_by_step_equals_the_batched_training_unroll(agent):
    from tfp_bench.training.train import _unroll

    p = _policy(agent, 6, 5)

    class FakeDemos:  # the tensors _unroll reads, laid out as a dataset would be
        obs = torch.randn(20, 6)
        tokens = torch.randint(1, 5, (20, 3))
        dt = torch.rand(20, 1) * 0.5 + 0.15
        is_init = torch.zeros(20, 1, dtype=torch.bool)
        images: list = []
    FakeDemos.is_init[[0, 9]] = True
    idx = torch.tensor([[0, 1, 2, 3], [9, 10, 11, 12]])
    valid = torch.tensor([[True, True, True, True], [True, True, False, False]])
    x, hs, h_final = _unroll(p, FakeDemos, idx, valid, torch.zeros(2, D_H))
    for b in range(2):
        h = torch.zeros(1, D_H)
        for j in range(4):
            if not valid[b, j]:
                torch.testing.assert_close(hs[b, j], hs[b, j - 1])
                continue
            i = idx[b, j]
            xi = p.encode(FakeDemos.obs[i][None], FakeDemos.tokens[i][None])
            h = p.step_memory(xi, h, FakeDemos.dt[i][None], FakeDemos.is_init[i][None])
            torch.testing.assert_close(hs[b, j], h[0], atol=1e-6, rtol=1e-5)
        torch.testing.assert_close(h_final[b], hs[b, -1])
