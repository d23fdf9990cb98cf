"""The envs with the clients people use: Gymnasium's vector envs, flattening wrappers,
TorchRL's ``GymEnv`` and ManiSkill's own id. The make arguments ``instruction`` and
``info`` are documented in ``envs/spaces.py`` and docs/tasks.md."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from gymnasium.vector.utils import create_shared_memory, read_from_shared_memory, write_to_shared_memory
from gymnasium.wrappers import FlattenObservation

import tfp_bench  # noqa: F401  (registers the envs)
from tfp_bench.envs.object_swap import ObjectSwapEnv
from tfp_bench.envs.spaces import (INSTRUCTION_TOKENS, INSTRUCTION_VOCAB, NO_FAILURE, InstructionText,
                                   check_numeric_info, decode_events, decode_instruction, encode_instruction,
                                   failure_tag_name, instruction_space)
from tfp_bench.harness.results import FAILURE_TAGS

SWAP, COUNT, SHELL = "TFP/ObjectSwap-v0", "TFP/CountingPickPlace-v0", "TFP/ShellGameTouch-v0"
SWAP_TEXT = "swap the red block and the blue block"
A1 = {"image_size": (32, 32)}


def _count_seeds_with_different_n() -> tuple[list[int], tuple[str, str]]:
    """Two seeds of CountingPickPlace whose instructions differ (so a batch shows per-env strings)."""
    env = gym.make(COUNT, **A1)
    seen: dict[str, int] = {}
    for seed in range(20):
        text = env.reset(seed=seed)[0]["instruction"]
        seen.setdefault(text, seed)
        if len(seen) == 2:
            break
    env.close()
    (t0, s0), (t1, s1) = seen.items()
    return [s0, s1], (t0, t1)


# ------------------------------------------------------------------ vector envs
@pytest.mark.parametrize("mode, vector_kwargs", [("async", {}), ("async", {"shared_memory": False}), ("sync", {})],
                         ids=["async-shared", "async-no-shared", "sync"])
def test_vector_envs_carry_the_real_instructions(mode, vector_kwargs):
    seeds, texts = _count_seeds_with_different_n()
    venv = gym.make_vec(COUNT, num_envs=2, vectorization_mode=mode, vector_kwargs=vector_kwargs, **A1)
    try:
        obs, _ = venv.reset(seed=seeds)
        assert tuple(obs["instruction"]) == texts
        obs, *_ = venv.step(venv.action_space.sample())
        assert tuple(obs["instruction"]) == texts
        assert obs in venv.observation_space
    finally:
        venv.close()


def test_shared_text_batch_follows_the_buffer_and_copies_are_tuples():
    space = instruction_space()
    assert isinstance(space, InstructionText) and isinstance(space, spaces.Text)
    buffer = create_shared_memory(space, n=2)
    batch = read_from_shared_memory(space, buffer, n=2)        # read once, as AsyncVectorEnv does
    write_to_shared_memory(space, 0, "put one block into the bin", buffer)
    write_to_shared_memory(space, 1, SWAP_TEXT, buffer)
    assert tuple(batch) == ("put one block into the bin", SWAP_TEXT) and len(batch) == 2
    frozen = copy.deepcopy(batch)
    write_to_shared_memory(space, 0, "put two blocks into the bin", buffer)
    assert frozen == ("put one block into the bin", SWAP_TEXT) and isinstance(frozen, tuple)
    assert batch[0] == "put two blocks into the bin"


# ------------------------------------------------------------ instruction forms
def test_default_instruction_is_still_a_text_entry():
    env = gym.make(SWAP, **A1)
    assert type(env.observation_space["instruction"]) is InstructionText
    obs, _ = env.reset(seed=0)
    assert obs["instruction"] == SWAP_TEXT
    env.close()


@pytest.mark.parametrize("env_id", [SWAP, COUNT])
@pytest.mark.parametrize("form", ["none", "tokens"])
def test_flatten_observation_works_without_text(env_id, form):
    env = gym.make(env_id, instruction=form, **A1)
    check_env(env.unwrapped, skip_render_check=True)
    flat = FlattenObservation(env)
    obs, _ = flat.reset(seed=1)
    assert obs in flat.observation_space and obs.ndim == 1
    raw, _ = env.reset(seed=1)
    if form == "none":
        assert "instruction" not in raw and "instruction" not in env.observation_space.spaces
    else:
        space = env.observation_space["instruction"]
        assert space.shape == (INSTRUCTION_TOKENS,) and space.dtype == np.int64
        assert decode_instruction(raw["instruction"]) == env.unwrapped.instruction
        first = raw["instruction"].copy()
        for _ in range(3):   # fixed for the episode: the token form carries no progress
            raw, *_ = env.step(env.action_space.sample())
            np.testing.assert_array_equal(raw["instruction"], first)
    flat.close()


def test_every_a1_instruction_is_in_the_vocabulary():
    env = gym.make(COUNT, instruction="tokens", **A1)
    for n in (1, 2, 3):
        obs, _ = env.reset(seed=0, options={"n_target": n})
        assert decode_instruction(obs["instruction"]) == env.unwrapped.instruction
    env.close()
    assert encode_instruction(SWAP_TEXT)[:8].tolist() == [INSTRUCTION_VOCAB.index(w) + 1 for w in SWAP_TEXT.split()]


def test_bad_instruction_and_info_forms_are_clear_errors():
    with pytest.raises(ValueError, match=r"unknown instruction 'onehot'; valid: 'text', 'tokens', 'none'"):
        gym.make(SWAP, instruction="onehot")
    with pytest.raises(ValueError, match=r"unknown info 'json'; valid: 'readable', 'numeric'"):
        gym.make(COUNT, info="json")
    with pytest.raises(ValueError, match=r"\['juggle'\] that are not in INSTRUCTION_VOCAB"):
        encode_instruction("juggle the red block")
    with pytest.raises(ValueError, match="failure code"):
        failure_tag_name(7)


# ----------------------------------------------------------------- numeric info
@pytest.mark.parametrize("env_id", [SWAP, COUNT])
def test_numeric_info_means_what_the_readable_info_says(env_id):
    readable, numeric = gym.make(env_id, **A1), gym.make(env_id, info="numeric", **A1)
    names = numeric.unwrapped.event_names
    # CountingPickPlace with blocks already in the bin: its reset reports place and subgoal events
    options = {"n_target": 1, "n_supply": 3, "blocks_in_bin": 2} if env_id == COUNT else None
    (_, a), (_, b) = readable.reset(seed=3, options=options), numeric.reset(seed=3, options=options)
    assert env_id == SWAP or a["events"] == ["place:block_3:bin", "place:block_4:bin", "subgoal:2"]
    pairs = [(a, b)]
    readable.action_space.seed(0)
    for _ in range(4):
        act = readable.action_space.sample()
        pairs.append((readable.step(act)[-1], numeric.step(act)[-1]))
    for a, b in pairs:
        check_numeric_info(b, env_id)
        assert set(a) == set(b)
        assert decode_events(b["events"], names) == [n for n in names if n in a["events"]]
        assert set(a["events"]) <= set(names)
        assert failure_tag_name(b["failure_tag"]) == a["failure_tag"]
        assert (b["failure_tag"] == NO_FAILURE) == a["success"]
        for key in ("success", "stage", "elapsed_steps", "arm_at_home", "physics_unstable"):
            assert a[key] == b[key], key
        for i, block in enumerate(a["object_poses"] if env_id == SWAP else numeric.unwrapped.blocks):
            if block in a["object_poses"]:
                np.testing.assert_array_equal(b["object_poses"][i], a["object_poses"][block])
            else:
                assert not b["object_poses"][i].any()
    if env_id == SWAP:
        pads = ("pad_a", "pad_b", "pad_buffer")
        assert [pads[i] for i in b["start_pads"]] == [a["start_pads"]["red_block"], a["start_pads"]["blue_block"]]
    assert FAILURE_TAGS == ("Stage", "Repeat", "Target", "Exec")
    readable.close()
    numeric.close()


def test_numeric_info_stacks_in_a_vector_env():
    venv = gym.make_vec(SWAP, num_envs=2, vectorization_mode="sync", info="numeric", **A1)
    _, info = venv.reset(seed=[0, 1])
    _, *_, info = venv.step(venv.action_space.sample())
    for key in ("success", "stage", "events", "failure_tag", "object_poses", "start_pads"):
        assert info[key].dtype != object and info[key].shape[0] == 2, key
    assert info["events"].shape == (2, len(ObjectSwapEnv.event_names)) and info["events"].dtype == bool
    venv.close()


def test_torchrl_batched_gym_env_resets_and_steps():
    from torchrl.envs import GymEnv

    # "tfp_bench:" makes each worker import the package (TorchRL spawns them), which registers the ids
    env = GymEnv(f"tfp_bench:{SWAP}", num_envs=2, instruction="tokens", info="numeric", **A1)
    try:
        # the env's observation is only these; TorchRL lists the info entries beside them
        observed = {"proprio", "objects", "fixtures", "instruction"}
        assert set(env._env.single_observation_space.spaces) == observed
        assert {"success", "stage", "events", "failure_tag"} <= set(env.observation_spec.keys()) - observed
        td = env.reset()
        assert td.batch_size == (2,)
        rollout = env.rollout(3)                          # random actions
        assert rollout.batch_size == (2, 3)
        nxt = rollout["next"]
        assert nxt["events"].shape == (2, 3, len(ObjectSwapEnv.event_names))
        assert nxt["failure_tag"].shape == (2, 3) and nxt["stage"].shape == (2, 3)
        assert decode_instruction(nxt["instruction"][0, -1]) == SWAP_TEXT
    finally:
        env.close()


# ------------------------------------------------------------------- ManiSkill
@pytest.mark.maniskill
def test_maniskill_id_defaults_to_the_ee_controller_and_reports_fail():
    import torch

    import tfp_bench.envs.shell_game.task as task
    from tfp_bench.envs.shell_game.env import DEFAULT_CONTROL_MODE, ShellGameConfig

    assert ShellGameConfig().control_mode == DEFAULT_CONTROL_MODE == "pd_ee_target_delta_pos"
    e = gym.make(task.MANISKILL_ID, obs_mode="state")
    try:
        assert e.unwrapped.control_mode == DEFAULT_CONTROL_MODE
        assert e.unwrapped.single_action_space.shape == (4,)
        _, info = e.reset(seed=0)
        _, _, term, _, info = e.step(torch.zeros(1, 4))
        assert info["fail"].dtype == torch.bool and info["success"].dtype == torch.bool
        assert not bool(info["fail"][0]) and not bool(term[0])
    finally:
        e.close()


@pytest.mark.maniskill
def test_shell_game_fail_is_ending_at_a_wrong_mug_and_the_forms_work():
    from tfp_bench.envs import expert_rng, make_expert
    from tfp_bench.envs.shell_game.task import INSTRUCTION

    env = gym.make(SHELL, instruction="tokens", info="numeric")
    try:
        assert decode_instruction(env.reset(seed=2)[0]["instruction"]) == INSTRUCTION
        assert FlattenObservation(env).observation_space.shape[0] > INSTRUCTION_TOKENS

        def drive(wrong: bool):
            _, info = env.reset(seed=2)
            expert, task = make_expert(SHELL, expert_rng(2)), env.unwrapped.task
            true = task.oracle_info.clone()
            if wrong:    # the expert plans for the next mug over
                task.oracle_info[:] = (true + 1) % 3
            expert.reset(env)
            task.oracle_info[:] = true
            hist = [(info, False)]
            for _ in range(90):
                _, _, term, trunc, info = env.step(expert.act(env))
                hist.append((check_numeric_info(info, SHELL), term))
                if term or trunc:
                    break
            return hist

        wrong = drive(True)
        assert len(wrong) == 91 and [t for t, (i, _) in enumerate(wrong) if i["fail"]] == [90]
        assert wrong[-1][1] and failure_tag_name(wrong[-1][0]["failure_tag"]) == "Target"
        right = drive(False)
        assert right[-1][0]["success"] and not any(i["fail"] for i, _ in right)
    finally:
        env.close()
    none = FlattenObservation(gym.make(SHELL, instruction="none"))
    assert "instruction" not in none.env.observation_space.spaces
    obs, info = none.reset(seed=0)
    assert obs in none.observation_space and info["failure_tag"] == "Exec" and info["fail"] is False
    none.close()
