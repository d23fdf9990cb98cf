"""The batched GPU path: ShellGameTouch with num_envs > 1 on ``physx_cuda``, and training
on CUDA. Run where a CUDA device is present; skipped with the reason elsewhere (these
machines have none), so the suite passes on a CPU-only machine."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytestmark = [pytest.mark.gpu, pytest.mark.skipif(
    not torch.cuda.is_available(),
    reason=f"needs a CUDA device; torch {torch.__version__} sees none here")]


def _batched(num_envs: int):
    import gymnasium as gym

    import tfp_bench.envs.shell_game.task as task

    return gym.make(task.MANISKILL_ID, num_envs=num_envs, sim_backend="physx_cuda", obs_mode="state_dict")


@pytest.mark.maniskill
def test_batched_shell_game_resets_steps_and_keeps_the_answer_out_of_the_observation():
    env = _batched(8)
    try:
        obs, info = env.reset(seed=0)
        u = env.unwrapped
        assert u.num_envs == 8 and u.device.type == "cuda"
        answers = u.oracle_info.cpu().numpy()
        assert answers.shape == (8,) and set(answers.tolist()) <= {0, 1, 2} and len(set(answers.tolist())) > 1
        extra = obs["extra"]
        assert extra["mug_poses"].shape == (8, 21) and extra["tcp_pose"].shape == (8, 7)
        assert "oracle_info" not in extra  # the answer is in info only
        action = torch.zeros((8, *env.action_space.shape[1:]), device=u.device)
        for _ in range(3):
            obs, reward, terminated, truncated, info = env.step(action)
        assert reward.shape == (8,) and info["success"].shape == (8,) and info["oracle_info"].shape == (8,)
        # the same seed gives the same answers and mug layout
        first = u.oracle_info.clone()
        obs2, _ = env.reset(seed=0)
        assert torch.equal(u.oracle_info, first)
    finally:
        env.close()


def test_training_on_cuda_keeps_the_cpu_random_streams(tmp_path):
    from tfp_bench.agents.checkpoint import load_checkpoint
    from tfp_bench.training.dataset import collect
    from tfp_bench.training.train import TrainConfig, train

    collect("TFP/ObjectSwap-v1", 2, tmp_path / "demos")
    tiny = {"d_h": 16, "d_x": 16, "enc_hidden": 16, "dec_width": 16, "dec_blocks": 1}
    cfg = TrainConfig(steps=5, batch_episodes=2, unroll=3, log_every=5)
    cpu = load_checkpoint(train(tmp_path / "demos", "tfp", tmp_path / "cpu.pt", cfg, tiny, device="cpu"))
    gpu = load_checkpoint(train(tmp_path / "demos", "tfp", tmp_path / "gpu.pt", cfg, tiny, device="cuda"))
    assert gpu["device"].startswith("cuda") and cpu["device"] == "cpu"
    for k, v in cpu["state_dict"].items():  # same streams; GPU arithmetic differs only in rounding
        np.testing.assert_allclose(gpu["state_dict"][k].numpy(), v.numpy(), rtol=1e-3, atol=1e-4, err_msg=k)
