#!/usr/bin/env bash
# TFP/OccludedIntercept-v0 without learning: the privileged expert and the three scripted
# references, each on the protocol's 100 test seeds under every executor schedule,
# results added to leaderboards/ (one entry per agent and schedule).
#   bash scripts/intercept_references.sh [EPISODES]
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES="${1:-100}"
for schedule in full adaptive random jitter; do
  for agent in oracle intercept-ref intercept-ref-nodt intercept-memoryless; do
    .venv/bin/tfp-bench run --agent "$agent" --env TFP/OccludedIntercept-v0 --schedule "$schedule" \
      --episodes "$EPISODES" --workers 2
  done
done
.venv/bin/tfp-bench leaderboard
