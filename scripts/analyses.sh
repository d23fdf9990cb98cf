#!/usr/bin/env bash
# The paper's mechanistic analyses, reproduced: tfp and fixed-decay (the contrast) on
# ShellGameTouch (`quick` budget), CountingPickPlace-v1 and ObjectSwap-v1 (`standard`,
# `--noise-scale 0`, as their leaderboard entries), each trained if its checkpoint is
# missing, evaluated on the 100 test seeds with --record-memory, then
#   tfp-bench analyze gains        -> leaderboards/analyses/<env>/<agent>/gains.{json,png}
#   tfp-bench analyze intervention -> leaderboards/analyses/<env>/tfp/intervention.{json,png}
#     (CountingPickPlace-v1 and ObjectSwap-v1)
#   bash scripts/analyses.sh
# An evaluation whose run folder holds all its episodes and traces is read back, not re-run.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
T=.venv/bin/tfp-bench
declare -A BUDGET=([TFP/ShellGameTouch-v0]=quick [TFP/CountingPickPlace-v1]=standard [TFP/ObjectSwap-v1]=standard)
declare -A NOISE=([TFP/ShellGameTouch-v0]="" [TFP/CountingPickPlace-v1]="--noise-scale 0" [TFP/ObjectSwap-v1]="--noise-scale 0")
for env in TFP/ShellGameTouch-v0 TFP/CountingPickPlace-v1 TFP/ObjectSwap-v1; do
  slug="${env//\//_}"
  for agent in tfp fixed-decay; do
    run="runs/analysis/${agent}__${slug}"
    [ -f "checkpoints/${slug}__state__${agent}__${BUDGET[$env]}__seed0.pt" ] ||
      $T train --agent "$agent" --env "$env" --budget "${BUDGET[$env]}"
    # shellcheck disable=SC2086
    $T eval --agent "$agent" --env "$env" --budget "${BUDGET[$env]}" ${NOISE[$env]} --workers 1 --record-memory \
      --out "$run"
    $T analyze gains "$run" --out "leaderboards/analyses/$slug/$agent"
  done
  # ShellGameTouch's episodes (4-18 queries) are shorter than the intervention's 25 timesteps
  [ "$env" = TFP/ShellGameTouch-v0 ] ||
    $T analyze intervention "runs/analysis/tfp__${slug}" --out "leaderboards/analyses/$slug/tfp"
done
$T leaderboard
