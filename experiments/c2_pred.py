"""Did a curriculum-2 run train in the regime it is tested in? Its pred in training against at test.

Curriculum 2 drops every future state only when pred >= kappa_1; at evaluation no method sees
one. For each run directory this prints, over the last ``--last`` training iterations
(``progress.csv``), the mean pred and the train success, and, from the run's test report
(``eval-test.episodes.jsonl``), the test success and the share of test episodes whose mean pred
is at least kappa_1 (the run's ``config.json``).

    python experiments/c2_pred.py reproduce/runs/four-way_c2_seed0 reproduce/runs/t-junction_c2_seed0
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path


def summary(run: Path, last: int) -> str:
    kappa_1 = json.loads((run / "config.json").read_text())["c2"]["kappa"][0]
    with (run / "progress.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))[-last:]
    pred = [float(r["mean_pred"]) for r in rows if r["mean_pred"] not in ("", "nan")]
    success = [float(r["success_rate"]) for r in rows if r["success_rate"] not in ("", "nan")]
    if not pred:
        raise SystemExit(f"{run / 'progress.csv'}: no mean_pred (not a curriculum-2 run?)")
    report = run / "eval-test.episodes.jsonl"
    if not report.exists():
        raise SystemExit(f"{report}: missing (evaluate the run first: junction eval {run} --scenarios DIR)")
    episodes = [json.loads(line) for line in report.read_text().splitlines()]
    test_pred = [e["mean_pred"] for e in episodes if e["mean_pred"] is not None]
    goal = sum(e["outcome"] == "goal" for e in episodes) / len(episodes)
    high = f"{sum(p >= kappa_1 for p in test_pred) / len(test_pred):.0%}" if test_pred else "n/a"
    train = f"{statistics.mean(success):.1%}" if success else "n/a"
    return (
        f"{run}: training (last {len(rows)} iterations) mean pred {statistics.mean(pred):.3f}, "
        f"train success {train}; test success {goal:.2%} of {len(episodes)}, "
        f"episodes with mean pred >= kappa_1 = {kappa_1}: {high}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="curriculum-2 run directories")
    ap.add_argument("--last", type=int, default=50, help="training iterations averaged (default 50)")
    args = ap.parse_args(argv)
    for run in args.runs:
        print(summary(run, args.last))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
