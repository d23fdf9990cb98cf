"""LIBERO's four suites (Spatial, Object, Goal, Long) as tfp-bench envs, on LIBERO's own
code, scenes and stored init states (the ``libero`` extra). ``suites.py`` reads LIBERO's
task files, ``env.py`` is the Gymnasium env, ``expert.py`` the scripted expert,
``premise.py`` the check that a stored init state starts the task LIBERO describes."""
