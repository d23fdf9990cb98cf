"""An OpenGL context does not survive fork(): a child forked after its parent rendered
refuses to make one with a clear error (instead of hanging in the driver), a state-mode A1
env still works there, and numeric info values carry a NumPy dtype (TorchRL's info reader
needs one; Gymnasium's vector envs still stack them into typed arrays)."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

pytestmark = pytest.mark.mujoco

_CHILD = """
import os, gymnasium as gym, tfp_bench
env = gym.make("TFP/ObjectSwap-v2", obs_mode="rgb"); env.reset(seed=0)
r, w = os.pipe()
pid = os.fork()
if pid == 0:
    os.close(r)
    msg = ""
    try:
        state = gym.make("TFP/ObjectSwap-v2"); state.reset(seed=1); state.step(state.action_space.sample())
        msg = "state ok;"
        gym.make("TFP/ObjectSwap-v2", obs_mode="rgb").reset(seed=1)
        msg += "rgb made a context"
    except RuntimeError as exc:
        msg += "refused: " + str(exc)
    os.write(w, msg.encode()); os._exit(0)
os.close(w)
print(os.read(r, 1 << 16).decode()); os.waitpid(pid, 0)
"""


def test_a_child_forked_after_a_render_refuses_a_context_and_says_to_spawn():
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, timeout=300, check=True)
    said = out.stdout.strip().splitlines()[-1]
    assert said.startswith("state ok;refused: this process was forked after its parent made an OpenGL context"), said
    assert "'context': 'spawn'" in said and "tfp_bench:TFP/" in said


def test_numeric_info_values_are_numpy():
    env = gym.make("TFP/CountingPickPlace-v2", info="numeric")
    _, info = env.reset(seed=3)
    _, _, _, _, info = env.step(np.zeros(5))
    for key, value in info.items():
        assert isinstance(value, np.ndarray | np.bool_ | np.number), (key, type(value))
    assert info["success"].dtype == bool and info["success"].shape == () and isinstance(info["elapsed_steps"], np.integer)
    env.close()
    from torchrl.envs import GymEnv
    from torchrl.envs.libs.gym import default_info_dict_reader

    trl = GymEnv("TFP/ObjectSwap-v2", instruction="tokens", info="numeric")
    trl.set_info_dict_reader(default_info_dict_reader(["success", "stage", "elapsed_steps"]))
    td = trl.rollout(3)
    assert td["success"].dtype == torch.bool and td["elapsed_steps"].shape[0] == 3
    trl.close()


_ASYNC = """
import gymnasium as gym, numpy as np, tfp_bench
env = gym.make("TFP/ObjectSwap-v2", obs_mode="rgb"); env.reset(seed=0)
try:
    gym.make_vec("TFP/ObjectSwap-v2", num_envs=2, vectorization_mode="async", obs_mode="rgb").reset(seed=0)
    print("forked workers made contexts")
except RuntimeError as exc:
    print("fork refused:", "vector_kwargs={'context': 'spawn'}" in str(exc))
v = gym.make_vec("tfp_bench:TFP/ObjectSwap-v2", num_envs=2, vectorization_mode="async",
                 vector_kwargs={"context": "spawn"}, obs_mode="rgb")
obs, _ = v.reset(seed=0)
print("spawn ok:", obs["front_rgb"].shape[0] == 2 and obs["front_rgb"].dtype == np.uint8)
v.close()
"""


@pytest.mark.slow
def test_gymnasium_async_workers_refuse_a_fork_in_the_parent_and_work_when_spawned():
    """What a Gymnasium user sees: the forked workers' refusal reaches the parent as a
    RuntimeError (no hang), and the spawn form the message gives works."""
    out = subprocess.run([sys.executable, "-c", _ASYNC], capture_output=True, text=True, timeout=300, check=True)
    lines = out.stdout.strip().splitlines()
    assert "fork refused: True" in lines and "spawn ok: True" in lines, out.stdout + out.stderr[-2000:]
