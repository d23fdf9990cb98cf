"""Memory introspection (--record-memory), the write-gain event alignment, the hidden-state
intervention and the rollout videos: on real simulator episodes with tiny trained
agents, and on synthetic gain traces with known spikes."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from typer.testing import CliRunner

from tfp_bench.agents.memory import GRUMemory, LTCMemory, S4DMemory, build_memory
from tfp_bench.agents.model import MemoryPolicy
from tfp_bench.agents.checkpoint import load_checkpoint
from tfp_bench.cli import app
from tfp_bench.training.dataset import collect
from tfp_bench.harness.evaluation import EvalConfig, evaluate
from tfp_bench.harness.executor import ChunkExecutor, ExecutorConfig
from tfp_bench.analysis.gains import GainConfig, analyze_gains, gain_changes
from tfp_bench.analysis.intervention import InterventionConfig, analyze_intervention, decode_with
from tfp_bench.harness.memory_trace import Trace, load_traces, read_trace
from tfp_bench.core.seeds import test_seeds as eval_seeds
from tfp_bench.training.train import TrainConfig, train
from tfp_bench.harness.video import annotate, outcome_text

TINY = {"d_h": 16, "d_x": 16, "enc_hidden": 16, "dec_width": 16, "dec_blocks": 1}
ENV = "TFP/ObjectSwap-v1"
INTERCEPT = "TFP/OccludedIntercept-v0"


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("analysis")
    collect(ENV, 2, root / "demos")
    cfg = TrainConfig(steps=4, batch_episodes=2, unroll=4)
    out = {a: train(root / "demos", a, root / f"{a}.pt", cfg, policy_overrides=TINY | ({"d_h": 0} if a == "reactive"
                                                                                        else {}))
           for a in ("tfp", "gru", "reactive")}
    # OccludedIntercept's events (the puck vanishing, passing) happen whatever the agent does
    collect(INTERCEPT, 2, root / "intercept")
    out["intercept"] = train(root / "intercept", "tfp", root / "intercept.pt", cfg, policy_overrides=TINY)
    return out


def _eval(agent, ck, out, episodes=1, **kw):
    cfg = EvalConfig(env_id=ENV, agent=agent, episodes=episodes, agent_options={"checkpoint": str(ck)}, **kw)
    return evaluate(cfg, out)


# ------------------------------------------------------------------ memory gates
def test_ltc_gates_are_the_update_it_makes():
    torch.manual_seed(0)
    m = LTCMemory(5, 4)
    x, h, dt = torch.randn(3, 5), torch.randn(3, 4), torch.tensor([[0.1], [0.5], [2.0]])
    g = m.gates(x, h, dt)
    h_new = m.step(x, h, dt)
    assert torch.allclose(h_new, g["k"] * h + g["g"] * m.candidate(x, h), atol=1e-6)
    assert torch.allclose(g["k"], torch.exp(-dt / g["tau"]))
    assert torch.allclose(m.write_gain(x, h, dt), g["g"])
    no_dt = LTCMemory(5, 4, constant_dt=0.5)
    no_dt.load_state_dict(m.state_dict())
    assert torch.allclose(no_dt.gates(x, h, dt)["g"], no_dt.gates(x, h, torch.full_like(dt, 0.5))["g"])


def test_gru_gate_is_the_update_gate():
    torch.manual_seed(1)
    m = GRUMemory(5, 4)
    x, h = torch.randn(3, 5), torch.randn(3, 4)
    k = m.gates(x, h, torch.ones(3, 1))["k"]
    # with the candidate n of the cell, h' = (1 - z) n + z h: recover n from two states
    c = m.cell
    gi = torch.nn.functional.linear(x, c.weight_ih, c.bias_ih).chunk(3, -1)
    gh = torch.nn.functional.linear(h, c.weight_hh, c.bias_hh).chunk(3, -1)
    n = torch.tanh(gi[2] + torch.sigmoid(gi[0] + gh[0]) * gh[2])
    assert torch.allclose(m.step(x, h, None), (1 - k) * n + k * h, atol=1e-6)


def test_s4d_gate_is_the_mode_retention():
    torch.manual_seed(2)
    for use_dt in (False, True):
        m = S4DMemory(5, 8, use_dt=use_dt)
        with torch.no_grad():
            m.inp.bias.zero_()
        h = torch.randn(1, 8)
        dt = torch.tensor([[0.3]])
        k = m.gates(torch.zeros(1, 5), h, dt)["k"]
        s_new = m.step(torch.zeros(1, 5), h, dt)  # no input: s' = abar s, so |s'| / |s| = |abar|
        mag = lambda v: torch.sqrt(v[:, :4] ** 2 + v[:, 4:] ** 2)  # noqa: E731
        assert torch.allclose(mag(s_new) / mag(h), k[:, :4], atol=1e-5)
    fixed = S4DMemory(5, 8)
    a = fixed.gates(torch.randn(1, 5), torch.randn(1, 8), torch.tensor([[0.1]]))["g"]
    b = fixed.gates(torch.randn(1, 5), torch.randn(1, 8), torch.tensor([[0.9]]))["g"]
    assert torch.equal(a, b)  # the fixed step's gate depends on nothing


def test_a_memory_without_a_gate_gives_none():
    assert not hasattr(build_memory("reactive", 4, 0, 0.5), "gates")


# ------------------------------------------------------------------ recording
def test_recorded_gains_are_the_memorys_own_and_change_no_episode(checkpoints, tmp_path):
    plain = _eval("tfp", checkpoints["tfp"], tmp_path / "plain")
    doc = _eval("tfp", checkpoints["tfp"], tmp_path / "rec", record_memory=True)
    assert plain["episodes"] == doc["episodes"]
    (tr,) = load_traces(tmp_path / "rec")
    t = tr.queries
    assert t == doc["episodes"][0]["queries"]
    policy = MemoryPolicy.from_checkpoint(load_checkpoint(checkpoints["tfp"]))
    h, x, dt = (torch.as_tensor(tr.get(k)) for k in ("h", "x", "dt"))
    h_prev = torch.cat([torch.zeros(1, h.shape[1]), h[:-1]])
    expect = policy.memory.write_gain(x, h_prev, dt[:, None])
    assert np.allclose(tr.get("g"), expect.detach().numpy(), atol=1e-6)
    assert np.allclose(tr.get("k"), 1 - tr.get("g"), atol=1e-6)
    assert tr.get("tau").shape == (t, 16) and tr.get("state").ndim == 2
    # the belief recorded is the one the agent carried
    assert np.allclose(policy.step_memory(x[1:2], h[0:1], dt[1:2, None], torch.tensor([[False]])).detach().numpy(),
                       tr.get("h")[1], atol=1e-6)
    assert len(tr.names) == len(tr.get("event_step")) == len(tr.get("event_chunk"))
    assert tr.meta["checkpoint"] == str(checkpoints["tfp"])


def test_the_trace_holds_the_envs_events_inside_their_chunks(tmp_path):
    doc = evaluate(EvalConfig(env_id=ENV, agent="oracle", episodes=1, record_memory=True), tmp_path / "o")
    (tr,) = load_traces(tmp_path / "o")
    assert doc["episodes"][0]["success"] and tr.get("h") is None  # the scripted oracle has no memory
    kinds = {n.split(":")[0] for n in tr.names}
    assert {"grasp", "release", "place"} <= kinds
    starts = np.append(tr.get("query_step"), doc["episodes"][0]["steps"])
    for q, step in zip(tr.get("event_chunk"), tr.get("event_step")):
        assert starts[q] <= step < starts[q + 1]  # each event inside the chunk it is filed under
    assert np.all(np.diff(tr.get("query_step")) > 0) and tr.get("query_step")[0] == 0


def test_a_finished_run_gains_its_traces_when_recorded_again(checkpoints, tmp_path):
    out = tmp_path / "run"
    first = _eval("gru", checkpoints["gru"], out, episodes=2)
    with pytest.raises(ValueError, match="--record-memory"):
        load_traces(out)
    again = _eval("gru", checkpoints["gru"], out, episodes=2, record_memory=True)
    assert again["episodes"] == first["episodes"]
    traces = load_traces(out)
    assert [t.seed for t in traces] == eval_seeds(2)
    g = traces[0].get("g")  # the GRU's update gate, complemented
    assert g.shape[1] == 16 and np.all((g > 0) & (g < 1))


def test_the_reactive_agent_records_no_gate(checkpoints, tmp_path):
    _eval("reactive", checkpoints["reactive"], tmp_path / "r", record_memory=True)
    (tr,) = load_traces(tmp_path / "r")
    assert tr.get("g") is None and tr.get("h") is None
    with pytest.raises(ValueError, match="no 'g' entry"):
        analyze_gains([tr])


def test_an_env_without_events_gets_its_stage_changes(expert_runs):
    class NoEvents(gym.Wrapper):
        def step(self, action):
            obs, r, term, trunc, info = self.env.step(action)
            return obs, r, term, trunc, {k: v for k, v in info.items() if k != "events"}

    from tfp_bench.agents.base import AgentContext
    from tfp_bench.agents.registry import make_agent
    from tfp_bench.core.seeds import EpisodeRng

    env = ChunkExecutor(NoEvents(gym.make(ENV)), ExecutorConfig())
    ctx = AgentContext(ENV, "state", 10, tuple(env.env.action_space.low), tuple(env.env.action_space.high), 0.05)
    agent = make_agent("oracle", ctx)
    agent.bind_env(env)
    obs, info = env.reset(seed=3)
    agent.reset(EpisodeRng.of_episode(3, privileged=True))
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(agent.act(obs, float(obs["dt"][0]), obs["instruction"]))
        done = term or trunc
    stages = [name for _, _, name in env.episode_events]
    assert stages == [f"stage {k}" for k in range(1, int(info["stage"]) + 1)]


# ------------------------------------------------------------------ gain alignment (synthetic)
def _synthetic(seed, t, events, lead, jump, slope=0.01, dh=3):
    """A gate trace with D = slope everywhere but D = slope + jump at events - lead."""
    g = np.tile((0.2 + slope * np.arange(t))[:, None], (1, dh))
    for e in events:
        g[e - lead:] += jump
    data = TensorDict({"dt": torch.full((t,), 0.5), "g": torch.as_tensor(g, dtype=torch.float32),
                       "event_chunk": torch.as_tensor([e - 1 for e in events]),
                       "event_step": torch.as_tensor([10 * e for e in events])}, batch_size=[])
    return Trace(seed, data, tuple("grasp:x" for _ in events), True, {"agent": "synthetic"})


def test_the_alignment_recovers_a_known_ratio_and_lead():
    traces = [_synthetic(0, 70, [20, 45], lead=2, jump=0.1), _synthetic(1, 70, [30], lead=2, jump=0.1)]
    res = analyze_gains(traces, GainConfig(bootstrap=200))
    assert res["events"] == 3 and res["rollouts"] == 2
    assert res["ratio"] == pytest.approx(0.11 / 0.01, rel=1e-3)
    assert res["matched_ratio"] == pytest.approx(11.0, rel=1e-3)
    assert res["lag_mean"] == -2 and res["lag_median"] == -2  # the peak leads the label by 2 queries
    assert res["ratio_ci95"][0] <= res["ratio"] <= res["ratio_ci95"][1]
    assert res["event_kinds"] == {"grasp": 3}
    curve = dict(zip(res["curve"]["offsets"], res["curve"]["mean"]))
    assert curve[-2] == pytest.approx(0.11, rel=1e-3) and curve[5] == pytest.approx(0.01, rel=1e-3)


def test_the_interval_widens_with_unequal_rollouts_and_a_lag_after_the_event():
    traces = [_synthetic(0, 70, [25], lead=-3, jump=0.05), _synthetic(1, 70, [25], lead=-3, jump=0.2)]
    res = analyze_gains(traces, GainConfig(bootstrap=500))
    assert res["lag_mean"] == 3
    assert res["ratio"] == pytest.approx((0.06 + 0.21) / 2 / 0.01, rel=1e-3)
    lo, hi = res["ratio_ci95"]
    assert lo == pytest.approx(6.0, rel=1e-2) and hi == pytest.approx(21.0, rel=1e-2)


def test_the_shuffled_label_control_tells_events_from_activity():
    # spikes only at the events: real labels beat labels shuffled over the same span
    res = analyze_gains([_synthetic(0, 120, [20, 50, 80, 100], lead=0, jump=0.1)], GainConfig(bootstrap=20))
    assert res["event_vs_shuffled"] > 1.5 and res["shuffled_p"] < 0.05
    # the same spikes at queries the labels do not mark: the far baseline still sees a
    # busy-against-idle ratio, the shuffled control sees nothing special at the labels
    busy = _synthetic(0, 120, [20, 50, 80, 100], lead=0, jump=0.0)
    g = busy.data["g"].clone()
    for q in range(24, 100, 3):  # activity all over the span, not at the labels
        g[q:] += 0.05
    moved = Trace(0, busy.data.clone().update({"g": g}), busy.names, True, {})
    res = analyze_gains([moved], GainConfig(bootstrap=20))
    assert res["ratio"] > 2 and res["event_vs_shuffled"] < 1.2 and res["shuffled_p"] > 0.05


def test_a_constant_gate_has_no_ratio():
    tr = _synthetic(0, 40, [20], lead=0, jump=0.0, slope=0.0)
    res = analyze_gains([tr], GainConfig(bootstrap=10))
    assert res["ratio"] is None and res["gate_constant"]


def test_gain_changes_and_bad_input():
    assert np.allclose(gain_changes(np.array([[0.0, 0.0], [0.2, -0.4], [0.2, -0.4]]))[1:], [0.3, 0.0])
    with pytest.raises(ValueError, match=r"\(T, Dh\)"):
        gain_changes(np.zeros(5))
    with pytest.raises(ValueError, match="window must be >= 0"):
        GainConfig(window=-1)
    with pytest.raises(ValueError, match="no rollouts"):
        analyze_gains([])
    with pytest.raises(ValueError, match="no event"):
        analyze_gains([_synthetic(0, 30, [], lead=0, jump=0.0)])


# ------------------------------------------------------------------ intervention
def test_the_intervention_is_zero_for_the_same_state_and_counts_the_pairs(checkpoints, tmp_path):
    _eval("tfp", checkpoints["tfp"], tmp_path / "rec", record_memory=True)
    (tr,) = load_traces(tmp_path / "rec")
    policy = MemoryPolicy.from_checkpoint(load_checkpoint(checkpoints["tfp"])).eval()
    x, state, h = (torch.as_tensor(tr.get(k)[5]) for k in ("x", "state", "h"))
    same = decode_with(policy, x, state, torch.stack([h, h]), InterventionConfig())
    assert torch.equal(same[0], same[1])
    res = analyze_intervention(policy, tr, InterventionConfig(timesteps=25))
    assert res["pairs"]["n"] == 300 and res["adjacent_pairs"]["n"] == 24
    m = np.asarray(res["matrix"])
    assert m.shape == (25, 25) and np.all(np.diag(m) == 0) and np.allclose(m, m.T)
    assert res["pairs"]["max"] > 0  # a tfp decoder reads its belief
    assert res["start"] == (tr.queries - 25) // 2 and res["fixed"] == res["start"] + 12
    with pytest.raises(ValueError, match="fewer than"):
        analyze_intervention(policy, tr, InterventionConfig(timesteps=tr.queries + 1))


# ------------------------------------------------------------------ videos
def test_videos_are_filmed_for_the_first_seeds_with_their_overlays(tmp_path):
    import imageio.v2 as imageio

    doc = evaluate(EvalConfig(env_id=ENV, agent="oracle", episodes=2, video=1), tmp_path / "v")
    plain = evaluate(EvalConfig(env_id=ENV, agent="oracle", episodes=2), tmp_path / "plain")
    assert doc["episodes"] == plain["episodes"]  # filming changes no episode
    seed = eval_seeds(1)[0]
    files = sorted(p.name for p in (tmp_path / "v" / "videos").iterdir())
    assert files == [f"{seed}.mp4"]
    frames = [f for f in imageio.get_reader(str(tmp_path / "v" / "videos" / f"{seed}.mp4"), "ffmpeg")]  # no len()
    steps = doc["episodes"][0]["steps"]
    assert len(frames) == steps + 1 + 20  # the start, one per control step, a second of outcome
    first = frames[0].astype(int)
    assert np.abs(first[1, :, :] - np.array([255, 210, 0])).mean() < 40  # the query border
    assert np.abs(frames[-1][-4, 100:200].astype(int) - np.array([40, 170, 60])).mean() < 40  # success band
    assert outcome_text({"success": False, "failure_tag": "Exec"}) == "failure: Exec"
    with pytest.raises(ValueError, match="not filmed"):
        annotate([], [], {"success": True})
    with pytest.raises(ValueError, match="video must be an integer"):
        EvalConfig(env_id=ENV, agent="oracle", video=-1)


# ------------------------------------------------------------------ the commands
def test_the_analyze_commands_write_results_and_figures(checkpoints, tmp_path):
    evaluate(EvalConfig(env_id=INTERCEPT, agent="tfp", episodes=2, record_memory=True,
                        agent_options={"checkpoint": str(checkpoints["intercept"])}), tmp_path / "rec")
    r = CliRunner().invoke(app, ["analyze", "gains", str(tmp_path / "rec"), "--all-episodes", "--bootstrap", "50",
                                 "--out", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    res = json.loads((tmp_path / "a" / "gains.json").read_text())
    assert res["rollouts"] == 2 and res["events"] > 0 and (tmp_path / "a" / "gains.png").stat().st_size > 5000
    assert set(res["event_kinds"]) <= {"vanish", "pass", "tap"} and res["label"] == f"tfp on {INTERCEPT}"
    r = CliRunner().invoke(app, ["analyze", "intervention", str(tmp_path / "rec"), "--timesteps", "5",
                                 "--out", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "a" / "intervention.json").read_text())["pairs"]["n"] == 10
    _eval("tfp", checkpoints["tfp"], tmp_path / "plain")
    r = CliRunner().invoke(app, ["analyze", "gains", str(tmp_path / "plain")])
    assert r.exit_code == 2 and "--record-memory" in r.output
    r = CliRunner().invoke(app, ["analyze", "gains", str(tmp_path / "nowhere")])
    assert r.exit_code == 2 and "not a run folder" in r.output
    assert read_trace(tmp_path / "rec", eval_seeds(1)[0], True).queries > 0


def test_eval_takes_the_recording_flags(tmp_path):
    out = tmp_path / "e"
    r = CliRunner().invoke(app, ["eval", "--agent", "oracle", "--env", ENV, "--episodes", "1", "--record-memory",
                                 "--video", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    seed = eval_seeds(1)[0]
    assert (out / "videos" / f"{seed}.mp4").stat().st_size > 10_000
    assert read_trace(out, seed, True).names
    r = CliRunner().invoke(app, ["eval", "--agent", "oracle", "--env", ENV, "--video", "-1", "--out", str(out)])
    assert r.exit_code == 2 and "--video" in r.output and "greater than or equal to 0" in r.output
