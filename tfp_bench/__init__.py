"""tfp-bench: memory-dependent manipulation tasks and a harness for memory policies.

``import tfp_bench`` registers the ``TFP/*`` Gymnasium environments (Gymnasium 1.x has
no plugin entry points), so ``gym.make("TFP/ObjectSwap-v0")`` works after it;
``gym.register_envs(tfp_bench)`` does the same for linters that flag unused imports.
"""

from __future__ import annotations

from tfp_bench import envs  # noqa: F401  (registers the environments)
from tfp_bench.envs import ENV_IDS

__version__ = "0.1.0"
__all__ = ["ENV_IDS", "__version__"]
