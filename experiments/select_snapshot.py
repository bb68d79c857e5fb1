"""Round 35's table: per run, the snapshot ``junction select`` chose on ``val`` against the last one, measured on
held-out scenarios (``RUN/select-heldout``, the other set's train split), with the best snapshot there (an oracle
no one can choose without the held-out set) and the spread over the candidates.

Usage: python experiments/select_snapshot.py RUN... (after experiments/select_snapshot.sh)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from statistics import mean


def load(run: Path, name: str) -> dict:
    path = run / name / "select.json"
    if not path.exists():
        sys.exit(f"{path} is missing: run experiments/select_snapshot.sh first")
    return json.loads(path.read_text())


def main(runs: list[Path]) -> None:
    print("| run | chosen on val (val %) | held out: chosen | last | oracle (it.) | candidates min-max (mean) |")
    print("|---|---|---|---|---|---|")
    chosen_all, last_all = [], []
    for run in runs:
        val, held = load(run, "select-val"), load(run, "select-heldout")
        rate = {c["iteration"]: 100 * c["success_rate"] for c in held["candidates"]}
        vrate = {c["iteration"]: 100 * c["success_rate"] for c in val["candidates"]}
        if set(rate) != set(vrate):
            sys.exit(f"{run}: val and held-out evaluated different snapshots ({sorted(vrate)} / {sorted(rate)})")
        pick, last = val["chosen"], max(rate)
        oracle = max(rate, key=lambda i: (rate[i], i))
        chosen_all.append(rate[pick])
        last_all.append(rate[last])
        values = list(rate.values())
        print(
            f"| {run.name} | {pick} ({vrate[pick]:.2f}) | {rate[pick]:.2f} | {rate[last]:.2f} | "
            f"{rate[oracle]:.2f} ({oracle}) | {min(values):.2f}-{max(values):.2f} ({mean(values):.2f}) |"
        )
    print(f"\nmean over runs on the held-out set: chosen {mean(chosen_all):.2f}, last {mean(last_all):.2f}")


if __name__ == "__main__":
    main([Path(a) for a in sys.argv[1:]])
