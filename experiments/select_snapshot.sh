#!/usr/bin/env bash
# Round 35 (issue 12): CommonRoad-RL's best_model on `val`, measured on held-out scenarios.
# For each run (trained on `fit` with --set snapshot_every=N): every snapshot of its last fifth on `val`
# (the selection) and on the train split of another scenario set (the measure: scenarios no choice saw),
# then the table of experiments/select_snapshot.py.
# Usage: experiments/select_snapshot.sh SCENARIOS HELDOUT_SET RUN...
set -euo pipefail
SCEN=${1:?scenario set}; HELD=${2:?held-out scenario set}; shift 2
for run in "$@"; do
  junction select "$run" --scenarios "$SCEN" --split val --workers 2
  junction select "$run" --scenarios "$HELD" --split train --workers 2 --out "$run/select-heldout"
done
python experiments/select_snapshot.py "$@"
