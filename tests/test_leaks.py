"""Start and end states share one distribution, tails included, so the scene cannot tell
"not started" from "done". On the held-out seeds of tests/test_experts.py (5000+), whose
expert episodes every test shares (``conftest.expert_runs``).

The check is a cross-validated classifier of start states against the expert's end states
on tail statistics (the largest block offset and the largest yaw), written with numpy: a
logistic regression on those and their squares, and a nearest-neighbour vote. On
``TFP/ObjectSwap-v1`` both stay near chance (<= 60%); the same classifier on v0 is
clearly above it (the leak v1 closes), so the check can fail.
"""

from __future__ import annotations

import numpy as np
import pytest

from tfp_bench.envs.a1.expert import wrap_quarter_turn, yaw_of_quat
from tfp_bench.envs.counting_pick_place import ROW_JITTER, ROW_PITCH, ROW_START, YAW_JITTER
from tfp_bench.envs.object_swap import PLACE_JITTER, BlockPlacement

from .conftest import EXPERT_SEEDS, OTHER_MODE_SEEDS


pytestmark = pytest.mark.mujoco

LEAK_SEEDS = EXPERT_SEEDS           # ObjectSwap: 100 episodes (the classifier's noise is ~3.5%)
SUPPORT_SEEDS = OTHER_MODE_SEEDS    # ObjectSwap-v1 in the non-default control mode
COUNT_SEEDS = EXPERT_SEEDS[:40]     # CountingPickPlace expert episodes
FRESH_SEEDS = range(6000, 6040)    # CountingPickPlace fresh rows (other seeds than the ends')
CHANCE_BOUND = 0.60


# ------------------------------------------------------------------------ classifiers
def _logistic_fit(f: np.ndarray, y: np.ndarray, lam: float = 1.0, iters: int = 25) -> np.ndarray:
    """Weights (d + 1,) of an L2-regularised logistic regression (Newton steps) on f (n, d)."""
    fb = np.c_[f, np.ones(len(f))]
    w = np.zeros(fb.shape[1])
    reg = lam * np.diag(np.r_[np.ones(len(w) - 1), 0.0])
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-fb @ w))
        w -= np.linalg.solve((fb.T * (p * (1 - p))) @ fb + reg + 1e-9 * np.eye(len(w)), fb.T @ (p - y) + reg @ w)
    return w


def _predict(method: str, z_train: np.ndarray, y_train: np.ndarray, z_test: np.ndarray) -> np.ndarray:
    """Labels (n_test,) from standardised features: ``logistic`` (on z and z**2) or ``knn``
    (majority of the 9 nearest)."""
    if method == "logistic":
        w = _logistic_fit(np.c_[z_train, z_train ** 2], y_train)
        return np.c_[z_test, z_test ** 2, np.ones(len(z_test))] @ w > 0
    d = ((z_test[:, None] - z_train[None]) ** 2).sum(-1)
    return y_train[np.argsort(d, axis=1)[:, :9]].mean(axis=1) > 0.5


def cv_accuracy(x: np.ndarray, y: np.ndarray, method: str, folds: int = 5, repeats: int = 3) -> float:
    """Mean 5-fold cross-validated accuracy over ``repeats`` seeded shuffles; features x (n, d)
    are standardised on each training fold; y (n,) in {0, 1}."""
    accs = []
    for r in range(repeats):
        idx = np.random.default_rng(r).permutation(len(x))
        correct = 0
        for fold in np.array_split(idx, folds):
            train = np.setdiff1d(idx, fold)
            mu, sd = x[train].mean(0), x[train].std(0) + 1e-12
            pred = _predict(method, (x[train] - mu) / sd, y[train], (x[fold] - mu) / sd)
            correct += int(np.sum(pred == y[fold]))
        accs.append(correct / len(x))
    return float(np.mean(accs))


def tail_features(states: np.ndarray) -> np.ndarray:
    """(n, 2): largest |offset| over blocks and axes, largest |yaw| over blocks, of states
    (n, n_blocks, 3) holding each block's (dx, dy, folded yaw)."""
    a = np.abs(states)
    return np.stack([a[:, :, :2].max(axis=(1, 2)), a[:, :, 2].max(axis=1)], axis=1)


def accuracies(start: np.ndarray, end: np.ndarray) -> dict[str, float]:
    """Cross-validated start-vs-end accuracy of both classifiers on tail features."""
    x = tail_features(np.concatenate([start, end]))
    y = np.r_[np.zeros(len(start)), np.ones(len(end))]
    return {m: cv_accuracy(x, y, m) for m in ("logistic", "knn")}


# ------------------------------------------------------------------ observations
def pad_relative(obs) -> np.ndarray:
    """(2, 3): per block, (dx, dy) from the nearest pad centre and its yaw folded into the
    cube's quarter-turn symmetry, read from a state observation."""
    pads = obs["fixtures"][:, :2].astype(np.float64)
    out = []
    for row in obs["objects"].astype(np.float64):
        d = row[:2] - pads
        out.append([*d[np.argmin(np.linalg.norm(d, axis=1))], wrap_quarter_turn(yaw_of_quat(row[3:7]))])
    return np.array(out)


def row_blocks(obs) -> np.ndarray:
    """(k, 3): per visible supply block, (dx, dy) from its row slot and its folded yaw (rows
    are sorted along x, so row i stands in slot i)."""
    rows = obs["objects"][obs["objects"][:, 7] > 0.5].astype(np.float64)
    slots = np.array(ROW_START) + np.outer(np.arange(len(rows)), [ROW_PITCH, 0.0])
    return np.c_[rows[:, :2] - slots, [wrap_quarter_turn(yaw_of_quat(r[3:7])) for r in rows]]


def _states(episodes) -> tuple[np.ndarray, np.ndarray]:
    return (np.stack([pad_relative(first) for first, _, _ in episodes]),
            np.stack([pad_relative(last) for _, last, _ in episodes]))


# -------------------------------------------------------- the classifiers themselves
def _draw(placement: BlockPlacement, rng: np.random.Generator, n: int) -> np.ndarray:
    return np.array([[[*o, y] for o, y in (placement.sample(rng) for _ in range(2))] for _ in range(n)])


def test_the_classifiers_are_at_chance_on_one_distribution():
    rng = np.random.default_rng(0)
    p = BlockPlacement()
    acc = accuracies(_draw(p, rng, 150), _draw(p, rng, 150))
    assert all(a <= 0.56 for a in acc.values()), acc


def test_the_classifiers_see_a_difference_in_the_tails_only():
    """Same centre and spread, different support: starts uniform in +-1 cm, ends uniform in
    +-1 cm plus 3 mm of placement noise (v0's kind of leak)."""
    rng = np.random.default_rng(1)
    start = _draw(BlockPlacement(offset=PLACE_JITTER, offset_blur=0.0, yaw=0.35, yaw_blur=0.0), rng, 150)
    end = _draw(BlockPlacement(offset=PLACE_JITTER, offset_blur=0.0, yaw=0.35, yaw_blur=0.0), rng, 150)
    end[:, :, :2] += rng.normal(0.0, 0.003, size=end[:, :, :2].shape)
    acc = accuracies(start, end)
    assert all(a > 0.62 for a in acc.values()), acc


# ------------------------------------------------------------------ ObjectSwap
@pytest.mark.slow
@pytest.mark.parametrize("control_mode,seeds", [(None, LEAK_SEEDS), ("joint_pos", SUPPORT_SEEDS)],
                         ids=["ee_delta", "joint_pos"])
def test_object_swap_v1_expert_ends_inside_the_start_support(control_mode, seeds, expert_runs):
    support = BlockPlacement()
    episodes = expert_runs("TFP/ObjectSwap-v1", control_mode, seeds)
    for seed, (first, last, info) in zip(seeds, episodes):
        for name, obs in (("start", first), ("end", last)):
            rel = pad_relative(obs)
            assert np.abs(rel[:, :2]).max() <= support.offset_support, (seed, name, rel)
            assert np.abs(rel[:, 2]).max() <= support.yaw_support, (seed, name, rel)
        assert info["success"] and all(info["in_support"].values()), (seed, info["failure_tag"])


@pytest.mark.slow
def test_object_swap_v1_start_and_end_states_cannot_be_told_apart(expert_runs):
    start, end = _states(expert_runs("TFP/ObjectSwap-v1", None, LEAK_SEEDS))
    acc = accuracies(start, end)
    assert all(a <= CHANCE_BOUND for a in acc.values()), f"ObjectSwap-v1 start vs end: {acc}"


@pytest.mark.slow
def test_the_same_classifier_catches_the_v0_leak(expert_runs):
    start, end = _states(expert_runs("TFP/ObjectSwap-v0", None, LEAK_SEEDS))
    outside = np.mean(np.abs(end[:, :, :2]).max(axis=(1, 2)) > PLACE_JITTER)
    assert np.abs(start[:, :, :2]).max() <= PLACE_JITTER and outside > 0.1
    acc = accuracies(start, end)
    assert acc["logistic"] > 0.62, f"ObjectSwap-v0 start vs end: {acc} (ends outside the start box: {outside:.2f})"


# ------------------------------------------------------------- CountingPickPlace
@pytest.mark.slow
@pytest.mark.parametrize("env_id,control_mode,seeds", [("TFP/CountingPickPlace-v0", None, COUNT_SEEDS),
                                                        ("TFP/CountingPickPlace-v0", "ee_delta", OTHER_MODE_SEEDS)],
                         ids=["v0-joint_pos", "v1-ee_delta"])
def test_counting_rows_left_at_the_end_are_fresh_rows(env_id, control_mode, seeds, expert_runs):
    """The rows the expert leaves are untouched fresh rows: every block inside a fresh row's
    jitter (+-3 mm along, +-1 cm across, +-0.3 rad), where it stood at the start, and a
    classifier cannot tell their blocks from those of fresh rows of other seeds. v1's
    episodes are v0's in ``ee_delta`` (tests/test_ee_control.py checks they are the same)."""
    import gymnasium as gym

    ends = []
    for seed, (first, last, info) in zip(seeds, expert_runs(env_id, control_mode, seeds)):
        assert info["success"], (seed, info["failure_tag"])
        end, start = row_blocks(last), row_blocks(first)
        assert len(end) == info["n_supply"] - info["n_target"]
        assert np.all(np.abs(end) <= np.array([ROW_JITTER[0], ROW_JITTER[1], YAW_JITTER])), (seed, end)
        np.testing.assert_allclose(end, start[: len(end)], rtol=0, atol=1e-6, err_msg=f"seed {seed}: a block moved")
        ends.append(end)
    env = gym.make(env_id)
    fresh = np.concatenate([row_blocks(env.reset(seed=s)[0]) for s in FRESH_SEEDS])
    env.close()
    end = np.concatenate(ends)
    fresh = fresh[np.random.default_rng(0).permutation(len(fresh))[: len(end)]]  # balanced classes
    x = np.abs(np.concatenate([fresh, end]))
    y = np.r_[np.zeros(len(fresh)), np.ones(len(end))]
    acc = {m: cv_accuracy(x, y, m) for m in ("logistic", "knn")}
    assert all(a <= CHANCE_BOUND for a in acc.values()), f"{env_id} fresh vs resting row blocks: {acc}"
