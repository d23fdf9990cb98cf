"""Nothing to read but memory: a memoryless reader cannot tell a task's start states from
its end states (``tfp_bench.analysis.tells``: a threshold on one feature, a logistic
regression on a pair with its difference, and two readers of the whole state vector, each
scored on episodes it was not chosen on).

On the expert's episodes of ``conftest.expert_runs`` (held-out seeds, shared with the
expert tests): the readers must catch the v1 tasks' known tell (the tracking residual
``tcp_command - tcp_pose`` that joint friction leaves after any motion), so the suite can
fail.
"""

from __future__ import annotations

import numpy as np
import pytest

from tfp_bench.analysis.tells import find_tells, state_vector

pytestmark = pytest.mark.mujoco

CHANCE_BOUND = 0.60


def _start_end(episodes) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The start and end states of the successful episodes, row i of each from episode i
    (``find_tells(..., paired=True)``), and the feature names."""
    done = [(state_vector(first), state_vector(last)) for first, last, info in episodes if info["success"]]
    return np.stack([s for (s, _), _ in done]), np.stack([e for _, (e, _) in done]), done[0][0][1]


def test_the_readers_are_at_chance_on_one_distribution_and_find_a_residual():
    rng = np.random.default_rng(3)
    names = [f"f{i}" for i in range(12)]
    same = find_tells(rng.normal(size=(100, 12)), rng.normal(size=(100, 12)), names)
    assert same.best[1] <= CHANCE_BOUND, same.describe()
    start, end = rng.normal(size=(100, 12)), rng.normal(size=(100, 12))
    start[:, 7] = start[:, 4] + rng.normal(0, 1e-5, 100)          # command = pose at the start
    end[:, 7] = end[:, 4] - 4e-4 + rng.normal(0, 1e-5, 100)       # a static error at the end
    leak = find_tells(start, end, names)
    assert leak.accuracy["pair"] > 0.95 and leak.found["pair"] == "f4 - f7", leak.describe()
    shifted = end.copy()
    shifted[:, 2] += 1.5
    assert find_tells(start, shifted, names).accuracy["single"] > 0.7


def test_paired_rows_are_split_together_so_an_episodes_own_features_do_not_bias_the_score():
    """Start and end of one episode share its layout (12 features drawn per episode, a
    little noise per row) and nothing else: split apart, the whole-vector readers learn
    episodes, not starts, and score below chance; split together they score at chance."""
    rng = np.random.default_rng(4)
    names = [f"f{i}" for i in range(12)]
    episode = rng.normal(size=(100, 12))
    start, end = episode + rng.normal(0, 0.05, (100, 12)), episode + rng.normal(0, 0.05, (100, 12))
    apart = find_tells(start, end, names)
    together = find_tells(start, end, names, paired=True)
    assert apart.accuracy["knn"] < 0.45 and apart.best[1] < 0.45, apart.describe()
    assert abs(together.accuracy["knn"] - 0.5) < 0.1 and together.best[1] <= CHANCE_BOUND, together.describe()
    with pytest.raises(ValueError, match="as many rows"):
        find_tells(start, end[:50], names, paired=True)


def _first_last_grasp(episodes) -> tuple[np.ndarray, np.ndarray]:
    """The states at the first and the last grasp of each successful episode with two or
    more: the same phase of the task, before any drop and after one or more."""
    pairs = [(info["grasp_states"][0], info["grasp_states"][-1]) for _, _, info in episodes
             if info["success"] and len(info["grasp_states"]) >= 2]
    return np.array([a for a, _ in pairs]), np.array([b for _, b in pairs])


@pytest.mark.slow
def test_the_readers_catch_the_v1_tracking_residual(expert_runs):
    """ObjectSwap-v1 stays registered for its entries and is documented as leaking: "not
    started" and "done" differ by joint friction's tracking residual (CountingPickPlace-v1
    leaks the same way; its expert episodes would cost this suite 6 CPU-minutes more)."""
    start, end, names = _start_end(expert_runs("TFP/ObjectSwap-v1"))
    report = find_tells(start, end, names, paired=True)
    assert report.accuracy["pair"] > 0.9 and "tcp_command" in report.found["pair"], report.describe()


@pytest.mark.slow
def test_object_swap_v2_start_and_end_cannot_be_told_apart(expert_runs):
    start, end, names = _start_end(expert_runs("TFP/ObjectSwap-v2"))
    assert "tcp_command[0]" not in names and len(end) >= 98
    report = find_tells(start, end, names, paired=True)
    assert report.best[1] <= CHANCE_BOUND, report.describe()


@pytest.mark.slow
def test_counting_v2_start_and_end_cannot_be_told_apart(expert_runs):
    runs = expert_runs("TFP/CountingPickPlace-v2")
    start, end, names = _start_end(runs)
    assert "tcp_command[0]" not in names and len(end) >= 98
    report = find_tells(start, end, names, paired=True)
    assert report.best[1] <= CHANCE_BOUND, report.describe()
    rows = [(first["objects"][:, 7].sum(), last["objects"][:, 7].sum()) for first, last, _ in runs]
    assert all(a == b for a, b in rows), rows   # the feeder keeps the row at its start length


@pytest.mark.slow
def test_mid_episode_counting_reads_nothing_on_v2_and_the_row_count_on_v0(expert_runs):
    """Before the first drop and after one or more, at the same phase (the grasp): on v0
    the row is one block shorter per drop, which the readers find; v2's feeder leaves them
    at chance."""
    _, _, names = _start_end(expert_runs("TFP/CountingPickPlace-v2"))
    first, last = _first_last_grasp(expert_runs("TFP/CountingPickPlace-v2"))
    assert len(first) >= 40
    report = find_tells(first, last, names, paired=True)
    assert report.best[1] <= CHANCE_BOUND, report.describe()
    v0 = expert_runs("TFP/CountingPickPlace-v0")
    _, _, v0_names = _start_end(v0)
    first, last = _first_last_grasp(v0)
    leak = find_tells(first, last, v0_names, paired=True)
    assert leak.best[1] > 0.65, leak.describe()


def _settled(env, action, steps: int = 40):
    """Step ``action`` once, then hold still (zero deltas, the same gripper) for ``steps``."""
    env.step(action)
    hold = np.zeros(5)
    hold[4] = action[4]
    for _ in range(steps):
        obs, *_ = env.step(hold)
    return obs


@pytest.mark.slow
@pytest.mark.parametrize("env_id,writes_memory", [("TFP/ObjectSwap-v1", True), ("TFP/ObjectSwap-v2", False),
                                                  ("TFP/CountingPickPlace-v1", True),
                                                  ("TFP/CountingPickPlace-v2", False)])
def test_a_note_in_the_robots_pose_is_not_a_memory_on_v2(env_id, writes_memory):
    """Two ways a memoryless policy could leave itself a note that it has finished, read off
    one observation: the gripper left 15% closed, or the arm parked 2.5 cm further out.
    On v1 both count as "home, gripper open" and no start looks like them; on v2 the arm
    note fails the success condition and the gripper note is a pose a quarter of starts
    take (it reads "done" at the start of those episodes)."""
    import gymnasium as gym

    env = gym.make(env_id)
    travel = 0.03
    openings = np.array([env.reset(seed=s)[0]["proprio"][6] for s in range(7000, 7120)])
    false_alarms = float(np.mean(openings <= travel * (1 - 0.15) + 1e-4))
    env.reset(seed=7000)
    noted = _settled(env, np.array([0.0, 0.0, 0.0, 0.0, 2 * 0.15 - 1]))   # gripper 15% closed
    assert abs(noted["proprio"][6] - travel * 0.85) < 1e-3
    grip_home = env.unwrapped.arm_at_home()
    env.reset(seed=7001)
    _settled(env, np.array([1.25, 0.0, 0.0, 0.0, -1.0]))                   # 2.5 cm further out
    parked_home = env.unwrapped.arm_at_home()
    env.close()
    if writes_memory:
        assert false_alarms == 0.0 and grip_home and parked_home
    else:
        assert false_alarms >= 0.15, false_alarms
        assert grip_home and not parked_home
