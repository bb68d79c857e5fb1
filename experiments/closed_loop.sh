#!/usr/bin/env bash
# The closed-loop table: TTC and every shipped agent (results/agents/) on the first LIMIT test scenarios
# of a layout, in replay and in reactive traffic (junction eval --set env.traffic=...).
# Usage: experiments/closed_loop.sh LAYOUT SCENARIOS_DIR OUT_DIR [LIMIT=50 | all]   (all: the whole test split)
# Then: python experiments/closed_loop_table.py OUT_DIR
set -eu
layout=$1 scenarios=$2 out=$3 limit=${4:-50}
root=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$out"
limit_args=(--limit "$limit")
[ "$limit" = all ] && limit_args=()
for pol in ttc none:0 c1:0 c2:0 none:1 c1:1 c2:1 none:2 c1:2 c2:2; do
  for traffic in replay reactive; do
    if [ "$pol" = ttc ]; then
      name=ttc src=(--policy ttc)
    else
      m=${pol%:*} s=${pol#*:} name=${pol%:*}_seed${pol#*:}
      src=("$root/results/agents/${layout}_${m}_seed${s}")
    fi
    report=$out/$layout-$name-$traffic.json
    [ -f "$report" ] && continue  # done before: rerun by deleting it
    junction eval "${src[@]}" --scenarios "$scenarios" ${limit_args[@]+"${limit_args[@]}"} --out "$report" --set env.traffic=$traffic
  done
done
