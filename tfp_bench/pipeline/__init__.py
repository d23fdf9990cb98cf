"""The pipeline a user runs: one typed run spec (agent, env, track, schedule, budget,
training seed, perturbation) resolved once, the collect -> train -> evaluate -> submit steps
as library functions, the outputs layout, and sweeps over many run specs."""
