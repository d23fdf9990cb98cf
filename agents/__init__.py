"""Policies for tfp-bench (installed as ``tfp_bench.agents``).

The memory agents (TFP, TFP w/o dt, GRU, S4D, fixed-decay, reactive) arrive with the
memory-agents issue; the scripted experts live beside their tasks in ``envs/``.
"""
