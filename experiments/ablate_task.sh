#!/usr/bin/env bash
# Issue 12, ablations at reduced cost: which change of the faithful task removes the lost-direction mode?
# Four-way set (junction generate --layout four-way, seed 0), trained on the `fit` part of the train split,
# evaluated on `val` (every 5th train scenario): the test split is never used here.
# Each line: NAME CURRICULUM SEED [--set KEY=VALUE ...]; runs JOBS at once, 1 torch thread each.
# SPLIT=train trains on the whole train split instead (as `junction reproduce` does; round 19's pairs with the table).
# Usage: [SPLIT=train] experiments/ablate_task.sh SCENARIOS OUT [ITERATIONS] [JOBS] < experiments/ablate_task.txt
set -euo pipefail
SCEN=${1:?scenario set}; OUT=${2:?output dir}; ITERS=${3:-100}; JOBS=${4:-2}; SPLIT=${SPLIT:-fit}
mkdir -p "$OUT"
one() {
  local name=$1 cur=$2 seed=$3; shift 3
  local run="$OUT/$name"
  if [ ! -f "$run/COMPLETE" ]; then
    if [ -f "$run/checkpoint/state.json" ]; then
      junction train --resume "$run" --threads 1 --no-progress > "$OUT/$name.log" 2>&1
    else
      rm -rf "$run"
      junction train --scenarios "$SCEN" --split "$SPLIT" --curriculum "$cur" --seed "$seed" --iterations "$ITERS" \
        --out "$OUT" --name "$name" --threads 1 --no-progress "$@" > "$OUT/$name.log" 2>&1
    fi
  fi
  [ -f "$OUT/$name-val.json" ] || junction eval "$run" --scenarios "$SCEN" --split val --out "$OUT/$name-val.json" \
    >> "$OUT/$name.log" 2>&1
  echo "done $name"
}
export -f one; export SCEN OUT ITERS SPLIT
grep -vE '^\s*(#|$)' | xargs -P "$JOBS" -L 1 bash -c 'one "$@"' _
