#!/usr/bin/env bash
# Issue 12, round 19: CommonRoad-RL's ppo2.yml minibatch (nminibatches: 1, the whole 16384-sample batch; 10
# gradient steps an iteration) against release 0.2's 2048 (80 steps), paired with two table runs that lost a
# direction at the paper's budget: four-way PPO seed 1 (right turn never learned) and four-way curriculum 1
# seed 0 (left turn lost by iteration 330). Same scenario set, split (the whole train split), seed, budget and
# torch threads as `junction reproduce`, whose runs equal `junction train --seed S --threads 1` (README,
# "Determinism"); only ppo.batch_size differs. The decision reads train success per goal direction
# (progress.csv) and `val` (a part of the train split: whether a turn was learned, not generalisation); the
# test split is not used.
# Usage: experiments/fullbatch_pairs.sh [SCENARIOS] [OUT] [JOBS]
#   then: python experiments/plot_directions.py reproduce-minibatch2048/runs/four-way_none_seed1 OUT/fb_none_s1 \
#           OUT/fb_c1_s0 --out docs/directions-round19.png
set -euo pipefail
SCEN=${1:-scenarios/four-way}; OUT=${2:-/work/data/fullbatch}; JOBS=${3:-2}
mkdir -p "$OUT"
one() {
  local cur=$1 seed=$2 name="fb_$1_s$2"
  local run="$OUT/$name"
  if [ ! -f "$run/COMPLETE" ]; then
    if [ -f "$run/checkpoint/state.json" ]; then
      junction train --resume "$run" --threads 1 --no-progress > "$OUT/$name.log" 2>&1
    else
      rm -rf "$run"
      junction train --scenarios "$SCEN" --curriculum "$cur" --seed "$seed" --threads 1 --no-progress \
        --set ppo.batch_size=16384 --out "$OUT" --name "$name" > "$OUT/$name.log" 2>&1
    fi
  fi
  [ -f "$OUT/$name-val.json" ] || junction eval "$run" --scenarios "$SCEN" --split val --out "$OUT/$name-val.json" \
    >> "$OUT/$name.log" 2>&1
  echo "done $name"
}
export -f one; export SCEN OUT
printf '%s\n' "none 1" "c1 0" | xargs -P "$JOBS" -L 1 bash -c 'one "$@"' _
