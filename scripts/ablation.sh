#!/usr/bin/env bash
# The memory ablation of leaderboards/ablations.md: every learned agent trained on the same
# demos with the same budget and seed, evaluated on the protocol's 100 test seeds under
# the adaptive executor, results added to leaderboards/. A sweep (tfp-bench sweep): two
# jobs side by side, resumable; the committed specs in sweeps/ name the same jobs.
#   bash scripts/ablation.sh [BUDGET] [ENV ...]
# BUDGET: quick | standard | full | large (see `tfp-bench train --help`); ENVs default to
# the v0 A1 tasks and ShellGameTouch.
set -euo pipefail
cd "$(dirname "$0")/.."
BUDGET="${1:-quick}"
shift || true
ENVS=("$@")
[ ${#ENVS[@]} -gt 0 ] || ENVS=(TFP/ObjectSwap-v0 TFP/CountingPickPlace-v0 TFP/ShellGameTouch-v0)
spec="$(mktemp --suffix .toml)"
trap 'rm -f "$spec"' EXIT
{
  echo 'agents = ["tfp", "tfp-no-dt", "gru", "s4d", "fixed-decay", "reactive"]'
  printf 'envs = [%s]\n' "$(printf '"%s", ' "${ENVS[@]}" | sed 's/, $//')"
  echo "budget = \"$BUDGET\""
} > "$spec"
.venv/bin/tfp-bench sweep "$spec" --jobs 2
