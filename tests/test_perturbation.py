"""The perturbation layer on the A1 tasks: seeded parameters in physical units, each
dimension changing only what it should, nominal values restored on every reset, and the
evaluation path recording it."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import tfp_bench  # noqa: F401  (registers the ids)
from tfp_bench.envs.perturbation import DIMENSIONS, LAYOUT_KINDS, LEVELS, Perturbation, draw, parse_perturbation
from tfp_bench.envs.perturbation.language import paraphrase
from tfp_bench.envs.perturbation.noise import corrupt
from tfp_bench.envs.perturbation.spec import NOISE_KINDS

pytestmark = pytest.mark.mujoco

SWAP, COUNT, INTERCEPT = "TFP/ObjectSwap-v1", "TFP/CountingPickPlace-v1", "TFP/OccludedIntercept-v0"
SEED = 1_000_003
IMAGE_DIMS = ("camera", "light", "background", "noise")


def _make(env_id=SWAP, perturbation=None, obs_mode="state+rgb"):
    return gym.make(env_id, obs_mode=obs_mode, image_size=(48, 48), perturbation=perturbation)


def _clean(env_id=SWAP, seed=SEED):
    env = _make(env_id)
    obs, info = env.reset(seed=seed)
    env.close()
    return obs, info


# ------------------------------------------------------------------ the spec
@pytest.mark.parametrize("bad, says", [("noise", "DIM:LEVEL"), ("noise:6", "1-5"), ("fog:2", "camera, robot"),
                                       ("noise:x", "integer"), (3, "DIM:LEVEL"), ("noise:0", "1-5")])
def test_a_bad_perturbation_is_refused_saying_what_is_expected(bad, says):
    with pytest.raises(ValueError, match=says):
        parse_perturbation(bad)
    with pytest.raises(ValueError, match=says):
        gym.make(SWAP, perturbation=bad)


@pytest.mark.parametrize("dim", DIMENSIONS)
def test_recorded_magnitudes_grow_with_the_level_for_every_seed(dim):
    for seed in range(20):
        mags = [draw(Perturbation(dim, L), Perturbation(dim, L).rng(seed), n_joints=6)["magnitude"] for L in LEVELS]
        if dim == "noise":   # the kind is drawn too: compare within one kind
            kinds = {draw(Perturbation(dim, L), Perturbation(dim, L).rng(seed))["kind"] for L in LEVELS}
            assert len(kinds) == 1
        assert all(a < b for a, b in zip(mags, mags[1:])), (dim, seed, mags)


def test_a_layout_with_distractors_draws_the_kind_after_the_shift_and_counts_objects_by_level():
    kinds = set()
    for seed in range(40):
        per_level = []
        for L in LEVELS:
            p = Perturbation("layout", L)
            one, both = draw(p, p.rng(seed)), draw(p, p.rng(seed), layout_kinds=LAYOUT_KINDS)
            assert "kind" not in one and one["unit"] == "m (layout shift)"   # an env with one kind: as before
            if both["kind"] == "shift":
                assert both["shift"] == one["shift"] and both["magnitude"] == one["magnitude"]
            else:
                assert (both["magnitude"], both["unit"]) == (L, "distractor objects") and "shift" not in both
            per_level.append(both["kind"])
        assert len(set(per_level)) == 1   # one seed draws one kind at every level
        kinds.add(per_level[0])
    assert kinds == set(LAYOUT_KINDS)
    p = Perturbation("layout", 2)
    for bad in ((), ("shift", "clutter")):
        with pytest.raises(ValueError, match="layout kinds must be"):
            draw(p, p.rng(0), layout_kinds=bad)


def test_the_same_seed_draws_the_same_parameters_and_another_seed_others():
    p = Perturbation("camera", 3)
    assert draw(p, p.rng(5)) == draw(p, p.rng(5))
    assert draw(p, p.rng(5)) != draw(p, p.rng(6))
    # each dimension has its own stream: two dimensions at one seed are independent
    assert p.rng(5).random() != Perturbation("light", 3).rng(5).random()


def test_paraphrases_keep_counts_colours_and_objects_and_are_deterministic():
    text = "put 3 blocks into the bin"
    for seed in range(30):
        a = paraphrase(text, 5, np.random.default_rng(seed))
        assert a == paraphrase(text, 5, np.random.default_rng(seed))
        out, edits = a
        assert len(edits) == 5 and ("3" in out.split() or "three" in out.split())
        assert any(w in out for w in ("block", "cube", "brick")) and any(w in out for w in ("bin", "box", "container"))
    out, _ = paraphrase("swap the red block and the blue block", 5, np.random.default_rng(0))
    assert "red" in out and "blue" in out
    # one synonym per phrase: the two blocks stay the same kind of thing
    names = [w for w in out.split() if w in ("block", "cube", "brick")]
    assert len(set(names)) == 1


@pytest.mark.parametrize("shape", [(37, 53, 3), (2, 64, 64, 3), (256, 256, 3)])
@pytest.mark.parametrize("kind", NOISE_KINDS)
def test_noise_works_on_any_image_size_and_batch_and_grows_with_magnitude(shape, kind):
    img = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    diffs = []
    for m in {"gaussian_noise": (0.05, 0.1), "zoom_blur": (0.06, 0.24), "fog": (0.1, 0.5)}.get(kind, (1.0, 3.0)):
        out = corrupt(img, kind, m, 30.0, np.random.default_rng(1))
        assert out.shape == img.shape and out.dtype == np.uint8
        diffs.append(np.abs(out.astype(int) - img).mean())
    assert 0 < diffs[0] < diffs[1]
    with pytest.raises(ValueError, match="uint8"):
        corrupt(img.astype(np.float32), kind, 1.0)


# ------------------------------------------------------------------ on the env
@pytest.mark.parametrize("dim", IMAGE_DIMS + ("language", "robot", "layout"))
def test_the_same_seed_gives_the_same_parameters_and_first_image(dim):
    a, b = _make(perturbation=f"{dim}:3"), _make(perturbation=f"{dim}:3")
    (oa, ia), (ob, ib) = a.reset(seed=SEED), b.reset(seed=SEED)
    assert ia["perturbation"] == ib["perturbation"]
    assert ia["perturbation"]["dim"] == dim and ia["perturbation"]["level"] == 3
    assert np.array_equal(oa["front_rgb"], ob["front_rgb"]) and np.array_equal(oa["proprio"], ob["proprio"])
    _, ic = a.reset(seed=SEED + 1)
    assert ic["perturbation"] != ia["perturbation"]
    a.close(), b.close()


@pytest.mark.parametrize("dim", IMAGE_DIMS)
def test_image_dimensions_change_the_pictures_and_nothing_the_state_sees(dim):
    clean, _ = _clean()
    env = _make(perturbation=f"{dim}:5")
    obs, _ = env.reset(seed=SEED)
    assert not np.array_equal(obs["front_rgb"], clean["front_rgb"])
    for key in ("proprio", "objects", "fixtures"):
        assert np.array_equal(obs[key], clean[key]), key
    assert obs["instruction"] == clean["instruction"]
    if dim in ("camera", "noise"):   # the static camera only: the wrist camera sees what it saw
        assert np.array_equal(obs["wrist_rgb"], clean["wrist_rgb"])
    env.close()


def test_noise_is_drawn_anew_for_every_frame_but_the_same_per_seed():
    env = _make(perturbation="noise:4")
    frames = []
    for _ in range(2):
        obs, info = env.reset(seed=SEED)
        while info["perturbation"]["kind"] != "gaussian_noise":   # find a seed whose kind is per-frame random
            obs, info = env.reset(seed=info["perturbation"]["frame_seed"] % 1000 + SEED)
        nxt, *_ = env.step(env.action_space.sample() * 0)
        frames.append((obs["front_rgb"], nxt["front_rgb"]))
    assert np.array_equal(frames[0][0], frames[1][0]) and np.array_equal(frames[0][1], frames[1][1])
    env.close()


def test_only_the_language_dimension_changes_the_instruction():
    clean, _ = _clean()
    for dim in DIMENSIONS:
        env = _make(perturbation=f"{dim}:2")
        obs, info = env.reset(seed=SEED)
        if dim == "language":
            assert obs["instruction"] != clean["instruction"] and info["perturbation"]["instruction"] == obs["instruction"]
            assert np.array_equal(obs["front_rgb"], clean["front_rgb"])
        else:
            assert obs["instruction"] == clean["instruction"], dim
        env.close()


def test_a_reset_after_a_perturbed_one_is_the_clean_episode():
    clean, _ = _clean()
    env = _make(perturbation="camera:5")
    for dim in DIMENSIONS:   # every edit of the model is undone by the next reset
        env.reset(seed=SEED, options={"perturbation": f"{dim}:5"})
        env.step(env.action_space.sample())
    obs, info = env.reset(seed=SEED, options={"perturbation": None})
    assert "perturbation" not in info
    for key in clean:
        assert np.array_equal(np.asarray(obs[key]), np.asarray(clean[key])), key
    obs, info = env.reset(seed=SEED)   # the constructor's perturbation again
    assert info["perturbation"]["dim"] == "camera"
    env.close()


def test_the_robot_dimension_moves_the_start_joints_by_the_recorded_radius():
    """In joint mode the start joints are offset by the recorded radius. In ``ee_delta``
    mode the start takes the offset joints' TCP position and yaw but keeps the home draw's
    tilt (the controller keeps the start's tilt all episode, and home must stay reachable):
    the joints still move, the gripper's axis does not."""
    from tfp_bench.envs.a1.ee_control import tcp_yaw
    from tfp_bench.envs.a1.ik import down_rotation

    clean, _ = _clean("TFP/CountingPickPlace-v0")
    env = _make("TFP/CountingPickPlace-v0", perturbation="robot:4")
    obs, info = env.reset(seed=SEED)
    p = info["perturbation"]
    assert 0.3 < p["magnitude"] <= 0.4 and 0 < p["applied_rad"] <= p["magnitude"] + 1e-9
    moved = np.linalg.norm(obs["proprio"][:6] - clean["proprio"][:6])
    assert moved == pytest.approx(p["applied_rad"], abs=0.03)   # the settle steps move the joints a little
    env.close()

    def tilt(env):
        u = env.unwrapped
        rot = u.data.site_xmat[u._tcp_site].reshape(3, 3)
        return down_rotation(tcp_yaw(rot)).T @ rot

    base = _make(COUNT)
    clean, _ = base.reset(seed=SEED)
    env = _make(COUNT, perturbation="robot:4")
    obs, info = env.reset(seed=SEED)
    assert np.linalg.norm(obs["proprio"][:6] - clean["proprio"][:6]) > 0.1
    assert np.linalg.norm(obs["tcp_pose"][:3] - clean["tcp_pose"][:3]) > 0.02
    np.testing.assert_allclose(tilt(env), tilt(base), atol=2e-3)
    env.close(), base.close()


@pytest.mark.parametrize("env_id", [SWAP, COUNT])
def test_the_layout_dimension_shifts_objects_and_fixtures_together(env_id):
    clean, _ = _clean(env_id)
    env = _make(env_id, perturbation="layout:5")
    obs, info = env.reset(seed=SEED)
    shift = np.asarray(info["perturbation"]["shift"])
    assert 0.04 < np.linalg.norm(shift) <= 0.05
    assert np.allclose(obs["fixtures"][:, :2] - clean["fixtures"][:, :2], shift, atol=1e-6)
    visible = clean["objects"][:, 7] > 0
    assert np.allclose(obs["objects"][visible, :2] - clean["objects"][visible, :2], shift, atol=2e-3)
    env.close()


def test_a_task_whose_layout_is_its_timing_refuses_the_layout_dimension():
    with pytest.raises(ValueError, match="layout"):
        gym.make(INTERCEPT, perturbation="layout:1")
    env = gym.make(INTERCEPT, perturbation="light:1")
    with pytest.raises(ValueError, match="layout"):
        env.reset(seed=SEED, options={"perturbation": "layout:2"})
    env.close()


def test_numeric_info_carries_the_perturbation_as_numbers():
    env = gym.make(SWAP, info="numeric", perturbation="background:2")
    _, info = env.reset(seed=SEED)
    p = info["perturbation"]
    assert p.dtype == np.float64 and p[0] == DIMENSIONS.index("background") and p[1] == 2 and 0.1 < p[2] <= 0.2
    env.close()


# ------------------------------------------------------------------ evaluation
def test_an_evaluation_under_a_perturbation_records_it_per_episode(tmp_path):
    from tfp_bench.harness.evaluation import EvalConfig, evaluate
    from tfp_bench.board.leaderboard import entry_path
    from tfp_bench.board.schema import validate_results

    cfg = EvalConfig(env_id=SWAP, agent="oracle", episodes=2, perturbation="language:2")
    doc = evaluate(cfg, tmp_path / "run")
    assert doc["perturbation"] == "language:2"
    assert [e["perturbation"]["dim"] for e in doc["episodes"]] == ["language", "language"]
    assert doc["episodes"][0]["perturbation"] != doc["episodes"][1]["perturbation"]
    assert validate_results(doc, min_episodes=2) == []
    assert "perturbed" in entry_path(doc, tmp_path).parts
    # the same folder refuses to continue as another condition
    with pytest.raises(ValueError, match="perturbation"):
        evaluate(EvalConfig(env_id=SWAP, agent="oracle", episodes=2, perturbation="language:3"), tmp_path / "run")
    # verify re-runs the entry under its perturbation and finds the same episodes
    from tfp_bench.board.replay import verify

    assert verify(doc, [doc["seeds"][1]]).mismatches == {}
    broken = json.loads(json.dumps(doc))
    broken["episodes"][1]["perturbation"]["level"] = 4
    assert any("perturbation" in p for p in validate_results(broken, min_episodes=2))
