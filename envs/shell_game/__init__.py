"""TFP/ShellGameTouch-v0: MIKASA-Robo's ShellGameTouch protocol on ManiSkill3.

- ``task.py``: the ManiSkill task (``BaseEnv`` subclass, batched, CPU or GPU sim),
  registered with ManiSkill as ``TFP-ShellGameTouch-v0``;
- ``env.py``: the single-env Gymnasium env with numpy observations that tfp-bench
  registers as ``TFP/ShellGameTouch-v0``;
- ``mug.py``: the mug, built from primitives (nothing is downloaded);
- ``expert.py``: the privileged scripted expert;
- ``vulkan.py``: the check for a Vulkan device that SAPIEN needs.

Nothing here imports ManiSkill until an env is made, so ``import tfp_bench`` stays light.
"""
