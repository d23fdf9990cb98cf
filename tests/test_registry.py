"""Every registered task, from the one table (``tfp_bench.envs.registry.TASKS``): its row
matches what Gymnasium registered and what the env does, its docstring has the task
sections, the same seed replays the same episode, its expert acts, and no observation
carries a counter. A new row is picked up by all of these without touching this file."""

from __future__ import annotations

import inspect

import gymnasium as gym
import numpy as np
import pytest

import tfp_bench  # noqa: F401  (registers the envs)
from tfp_bench.envs import TASKS, TRACKS, TaskSpec, check_obs_mode, expert_rng, make_expert, task_spec, track_env_kwargs
from tfp_bench.envs.a1.base import A1TaskEnv
from tfp_bench.envs.registry import register_all

from .conftest import task_params

SECTIONS = ("Task Description", "Randomizations", "Success Conditions", "Memory Requirement")
# observation keys that would hand a memory task its answer (the integrity rule)
FORBIDDEN = ("step", "time", "elapsed", "stage", "count", "oracle", "success", "target")
SMALL = {"mujoco": {"image_size": (32, 32)}, "maniskill": {}, "libero": {"image_size": (32, 32)}}


def _make(env_id: str, obs_mode: str = "state") -> gym.Env:
    return gym.make(env_id, obs_mode=obs_mode, **SMALL[task_spec(env_id).simulator])


def _same(a, b) -> bool:
    if isinstance(a, str):
        return a == b
    return np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("env_id", task_params())
def test_every_registered_id_makes_its_own_documented_env(env_id):
    """``gym.make`` of each id gives an env of the row's class whose spec is that id, and
    the class says what the task needs memory for."""
    env = _make(env_id)
    try:
        assert env.spec.id == env_id
        assert type(env.unwrapped) is task_spec(env_id).env_class()
        assert "**Memory Requirement:**" in (inspect.getdoc(type(env.unwrapped)) or "")
    finally:
        env.close()


def test_the_table_is_what_gymnasium_registered():
    for spec in TASKS.values():
        reg = gym.spec(spec.id)
        assert reg.entry_point == spec.entry_point and reg.max_episode_steps == spec.max_episode_steps
    assert set(TRACKS) == {m for s in TASKS.values() for m in s.obs_modes}


def test_the_rgb_tracks_fix_the_camera_size_of_the_a1_tasks_only():
    for env_id in ("TFP/ObjectSwap-v1", "TFP/CountingPickPlace-v1", "TFP/OccludedIntercept-v0"):
        assert track_env_kwargs(env_id, "rgb") == track_env_kwargs(env_id, "state+rgb") == {"image_size": (64, 64)}
        assert track_env_kwargs(env_id, "state") == {}
    assert track_env_kwargs("TFP/ShellGameTouch-v0", "rgb") == {}  # ManiSkill's cameras keep their size
    with pytest.raises(ValueError, match=r"unknown track/obs_mode 'depth'"):
        track_env_kwargs("TFP/ObjectSwap-v1", "depth")


def test_unknown_ids_and_bad_rows_fail_loudly():
    with pytest.raises(ValueError, match=r"unknown env id 'TFP/Nope-v0'; valid ids: TFP/ObjectSwap-v0, "):
        task_spec("TFP/Nope-v0")
    with pytest.raises(ValueError, match=r"unknown env id 'TFP/Nope-v0'"):
        make_expert("TFP/Nope-v0", expert_rng(0))
    with pytest.raises(ValueError, match=r"unknown track/obs_mode 'depth' for TFP/ObjectSwap-v0; valid: state"):
        check_obs_mode("TFP/ObjectSwap-v0", "depth")
    with pytest.raises(ValueError, match=r"TaskSpec.action_kind: unknown 'torque'"):
        TaskSpec("TFP/X-v0", "m:C", 10, "torque", "m:E", "mujoco")
    with pytest.raises(ValueError, match=r"TaskSpec.simulator: unknown 'bullet'"):
        TaskSpec("TFP/X-v0", "m:C", 10, "delta", "m:E", "bullet")
    with pytest.raises(ValueError, match=r"TaskSpec.id must look like 'TFP/Name-vN', got 'X'"):
        TaskSpec("X", "m:C", 10, "delta", "m:E", "mujoco")


@pytest.mark.parametrize("env_id", task_params())
def test_docstring_has_the_task_sections(env_id):
    doc = inspect.getdoc(task_spec(env_id).env_class()) or ""
    for section in SECTIONS:
        assert section in doc, f"{env_id}: class docstring lacks {section!r}"


@pytest.mark.parametrize("env_id,obs_mode", task_params(modes=True))
def test_every_obs_mode_resets_into_its_space_without_counters(env_id, obs_mode):
    env = _make(env_id, obs_mode)
    obs, info = env.reset(seed=4)
    assert obs in env.observation_space and isinstance(obs["instruction"], str)
    for key in obs:
        assert not any(word in key for word in FORBIDDEN), f"{env_id} observes {key!r}"
    assert "success" in info
    if task_spec(env_id).action_kind == "delta":  # a relative action: zero is "stay"
        assert np.all(env.action_space.low < 0) and np.all(env.action_space.high > 0)
    env.close()


@pytest.mark.parametrize("env_id", task_params())
def test_the_instruction_has_a_token_form(env_id):
    """Every task's words are in the shared vocabulary (a new task appends its own)."""
    from tfp_bench.envs.spaces import decode_instruction

    env = gym.make(env_id, instruction="tokens", **SMALL[task_spec(env_id).simulator])
    text = gym.make(env_id, **SMALL[task_spec(env_id).simulator])
    tokens, _ = env.reset(seed=2)
    words, _ = text.reset(seed=2)
    assert tokens["instruction"] in env.observation_space["instruction"]
    assert decode_instruction(tokens["instruction"]) == " ".join(words["instruction"].lower().split())
    env.close()
    text.close()


@pytest.mark.parametrize("env_id", task_params())
def test_same_seed_replays_the_same_episode(env_id):
    def episode():
        env = _make(env_id)
        obs, _ = env.reset(seed=21)
        env.action_space.seed(3)
        out = [obs]
        for _ in range(8):
            out.append(env.step(env.action_space.sample())[0])
        env.close()
        return out

    a, b = episode(), episode()
    for t, (oa, ob) in enumerate(zip(a, b)):
        for k in oa:
            assert _same(oa[k], ob[k]), f"{env_id}: step {t} key {k} differs between two runs of seed 21"


@pytest.mark.parametrize("env_id", task_params())
def test_expert_acts_inside_the_action_space(env_id):
    env = _make(env_id)
    env.reset(seed=2)
    expert = make_expert(env_id, expert_rng(2))
    expert.reset(env)
    chunk = expert.predict_chunk(env, 10)
    assert chunk.shape == (10, env.action_space.shape[0])
    for _ in range(5):
        action = expert.act(env)
        assert env.action_space.contains(np.asarray(action, dtype=env.action_space.dtype))
        env.step(action)
    env.close()


class ReachMarkEnv(A1TaskEnv):
    """A task defined here: reach above a mark on the table (the new-task test's env).

    **Task Description:** one mark on the table; the arm's tool point must come within
    5 cm of a point 10 cm above it.

    **Randomizations:** the mark's xy within 3 cm of (0.35, 0).

    **Success Conditions:** the tool point within 5 cm of the point above the mark.

    **Memory Requirement:** none (the mark stays visible).
    """

    n_fixtures = 1

    def _task_xml(self) -> str:
        return """<body name="mark" mocap="true" pos="0.35 0 0.0005">
          <geom name="mark_geom" type="cylinder" size="0.02 0.0005" rgba="1 1 0 1" contype="0" conaffinity="0"/>
        </body>"""

    def _init_episode(self, rng, options):
        xy = np.array([0.35, 0.0]) + rng.uniform(-0.03, 0.03, size=2)
        self.data.mocap_pos[self.model.body_mocapid[self._bid("mark")]] = (xy[0], xy[1], 0.0005)
        self.mark = np.array([xy[0], xy[1], 0.0])
        return "reach above the mark"

    def _object_rows(self):
        return np.zeros((0, 8))

    def _fixture_rows(self):
        return np.array([[*self.mark, 0.0]])

    def _shift_layout(self, shift):
        self.shift_body("mark", shift)
        self.mark[:2] += shift

    def _task_info(self):
        ok = bool(np.linalg.norm(self.tcp_pose()[:3] - (self.mark + [0, 0, 0.1])) < 0.05)
        return {"success": ok, "stage": int(ok), "events": [], "failure_tag": None if ok else "Exec",
                "object_poses": {}}


def test_a_new_task_is_one_row(monkeypatch):
    """The claim CONTRIBUTING makes: a new env class (defined in this file) and a row are
    registered, listed and made with its obs modes and time limit, with no other edit."""
    from typer.testing import CliRunner

    from tfp_bench.cli import app, console

    row = TaskSpec("TFP/ReachMark-v0", f"{__name__}:ReachMarkEnv", 40, "joint_position",
                   "tfp_bench.envs.object_swap_expert:ObjectSwapExpert", "mujoco")
    monkeypatch.setitem(TASKS, row.id, row)
    try:
        register_all()
        env = gym.make(row.id, perturbation="layout:2")
        assert type(env.unwrapped) is ReachMarkEnv and env.spec.id == row.id
        obs, info = env.reset(seed=0)
        assert obs in env.observation_space and obs["instruction"] == "reach above the mark"
        assert info["perturbation"]["dim"] == "layout"   # the base env's hooks, for nothing but _shift_layout
        env.action_space.seed(0)
        steps = 0
        while not any(env.step(env.action_space.sample())[2:4]):
            steps += 1
        assert steps + 1 == 40  # the row's time limit
        env.close()
        monkeypatch.setattr(console, "width", 250)
        assert row.id in CliRunner().invoke(app, ["list"]).output
    finally:
        gym.registry.pop(row.id, None)
