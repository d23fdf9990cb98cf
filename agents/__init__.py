"""Policies for tfp-bench (installed as ``tfp_bench.agents``).

``scripted.py`` holds the reference agents (the scripted-expert ``oracle`` and
``random``); the learned memory agents are one per row of ``memory.MEMORIES``
(``learned.py``), all sharing ``model.MemoryPolicy``. The scripted experts themselves live
beside their tasks in ``envs/``.
"""
