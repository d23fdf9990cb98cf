#!/usr/bin/env bash
# The memory ablation of leaderboards/README.md: every learned agent trained on the same
# demos with the same budget and seed, evaluated on the protocol's 100 test seeds under
# the adaptive executor, results added to leaderboards/.
#   bash scripts/ablation.sh [BUDGET] [ENV ...]
# BUDGET: quick | full | large (see `tfp-bench train --help`); ENVs default to all three tasks.
set -euo pipefail
cd "$(dirname "$0")/.."
BUDGET="${1:-quick}"
shift || true
ENVS=("$@")
[ ${#ENVS[@]} -gt 0 ] || ENVS=(TFP/ObjectSwap-v0 TFP/CountingPickPlace-v0 TFP/ShellGameTouch-v0)
AGENTS=(tfp tfp-no-dt gru s4d fixed-decay reactive)
for env in "${ENVS[@]}"; do
  for agent in "${AGENTS[@]}"; do
    .venv/bin/tfp-bench run --agent "$agent" --env "$env" --budget "$BUDGET" --episodes 100 --workers 2
  done
done
.venv/bin/tfp-bench leaderboard
