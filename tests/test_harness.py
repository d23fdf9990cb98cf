"""The harness's episode loop against TorchRL's own rollout of the same env and agent."""

from __future__ import annotations

import pytest
import torch

from tfp_bench.core.seeds import EpisodeRng
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.harness.session import Session
from tfp_bench.harness.memory_trace import INTROSPECT_KEY
from tfp_bench.training.train import TrainConfig, train
from tfp_bench.training.dataset import collect


def _torchrl_rollout(session: Session, seed: int):
    td = session.env.reset(seed=seed)
    session.policy.episode_rng = EpisodeRng.of_episode(seed, privileged=session.agent.privileged)
    return session.env.rollout(10_000, policy=session.policy, auto_reset=False, tensordict=td,
                               break_when_any_done=True)


def _assert_same_entries(ours, ref):
    """Every entry of ours is in TorchRL's rollout with the same dtype, shape and values;
    TorchRL's extra entries are the next observations (the following query's root) and
    its defaults at the root."""
    assert ours.batch_size == ref.batch_size
    keys = set(ours.keys(True, True))
    assert keys <= set(ref.keys(True, True)), keys - set(ref.keys(True, True))
    for k in keys:
        a, b = ours.get(k), ref.get(k)
        assert a.dtype == b.dtype and a.shape == b.shape and torch.equal(a, b), k
    extra = set(ref.keys(True, True)) - keys
    assert all(isinstance(k, tuple) and k[0] == "next" or k in ("done", "terminated", "truncated", "executed", "planned")
               for k in extra), extra
    assert ours.get("instruction").tolist() == ref.get("instruction").tolist()


@pytest.mark.parametrize("env_id, track", [("TFP/ObjectSwap-v0", "state"), ("TFP/CountingPickPlace-v1", "rgb")])
def test_the_episode_loop_gives_torchrls_rollout(env_id, track):
    s = Session.build(env_id, track, "oracle", ExecutorConfig())
    rec, ours = s.run_episode(7)
    ref = _torchrl_rollout(s, 7)
    rec_again, _ = s.run_episode(7)
    s.close()
    _assert_same_entries(ours, ref)
    assert rec == rec_again and rec["success"]
    assert ours.get("is_init")[:, 0].tolist() == [True] + [False] * (ours.batch_size[0] - 1)
    assert ours.get(("next", "done"))[:, 0].tolist()[-1] and not ours.get(("next", "done"))[:-1].any()
    assert int(ours.get(("next", "executed")).sum()) == rec["steps"]


def test_the_episode_loop_carries_memory_and_introspection(tmp_path):
    collect("TFP/ObjectSwap-v0", 2, tmp_path / "demos")
    ck = train(tmp_path / "demos", "tfp", tmp_path / "tfp.pt", TrainConfig(steps=2, batch_episodes=2, unroll=2),
               policy_overrides={"d_h": 8, "d_x": 8, "enc_hidden": 8, "dec_width": 8, "dec_blocks": 1})
    s = Session.build("TFP/ObjectSwap-v0", "state", "tfp", ExecutorConfig(), {"checkpoint": str(ck)},
                      record_memory=True)
    _, ours = s.run_episode(1000001)
    ref = _torchrl_rollout(s, 1000001)
    s.close()
    _assert_same_entries(ours, ref)
    assert ours.get("memory").shape == (ours.batch_size[0], 8)
    assert {"tau", "k", "g", "x", "state"} <= set(ours.get(INTROSPECT_KEY).keys())


def test_the_code_version_is_dirty_for_code_and_not_for_rendered_results(tmp_path):
    import subprocess

    from tfp_bench.harness.results import code_version

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    for rel in ("README.md", "leaderboards/LEADERBOARD.md", "envs/task.py", "docs/x.md"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("v1\n")
    git("init", "-q")
    git("-c", "user.email=t@t", "-c", "user.name=t", "add", "-A")
    git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "x")
    assert code_version(tmp_path)["git_dirty"] is False
    (tmp_path / "README.md").write_text("table re-rendered\n")
    (tmp_path / "leaderboards/LEADERBOARD.md").write_text("table re-rendered\n")
    (tmp_path / "untracked.py").write_text("new\n")
    assert code_version(tmp_path)["git_dirty"] is False
    (tmp_path / "envs/task.py").write_text("v2\n")
    version = code_version(tmp_path)
    assert version["git_dirty"] is True and len(version["git_commit"]) == 40
