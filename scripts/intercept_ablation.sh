#!/usr/bin/env bash
# The dt ablation on TFP/OccludedIntercept-v0: every learned agent (the six plus s4d-dt)
# trained on the same mixed-schedule demos at the `standard` budget with training seeds
# 0, 1 and 2, each checkpoint evaluated on the protocol's 100 test seeds under `full`
# (the control), `jitter` and `random`; results added to leaderboards/.
#   bash scripts/intercept_ablation.sh [LANES] [AGENT:SEED ...]
# LANES: jobs run side by side (default 2, one thread each). Jobs default to every agent
# and seed, ordered so that tfp, tfp-no-dt and gru (the ablation's target) finish first.
# A job whose checkpoint exists is not retrained; an evaluation whose run folder holds all its
# episodes is read back, and an entry already on the leaderboard is left as it is.
set -euo pipefail
cd "$(dirname "$0")/.."
LANES="${1:-2}"
shift || true
JOBS=("$@")
if [ ${#JOBS[@]} -eq 0 ]; then
  for seed in 0 1 2; do
    for agent in tfp tfp-no-dt gru; do JOBS+=("$agent:$seed"); done
  done
  for seed in 0 1 2; do
    for agent in s4d s4d-dt fixed-decay reactive; do JOBS+=("$agent:$seed"); done
  done
fi
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
job() {
  local agent="${1%%:*}" seed="${1##*:}"
  for schedule in full jitter random; do
    .venv/bin/tfp-bench run --agent "$agent" --env TFP/OccludedIntercept-v0 --budget standard \
      --train-seed "$seed" --schedule "$schedule" --episodes 100 --workers 1
  done
}
export -f job
printf '%s\n' "${JOBS[@]}" | xargs -P "$LANES" -I{} bash -c 'job "$@"' _ {}
.venv/bin/tfp-bench leaderboard
