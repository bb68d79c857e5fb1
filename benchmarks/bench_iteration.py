"""A PPO iteration of the paper's config, two commits interleaved in one run.

    python benchmarks/bench_iteration.py --before e75e351 [--after worktree] [--repeats 3]
        [--iterations 3] [--count 50]

Generates a small four-way set (``--count`` scenarios, seed 0) once, then alternates between
the two commits (each checked out into a git worktree under /tmp by ``bench_compare.worktree``;
``--after worktree`` measures this checkout): every repeat runs ``junction train`` of each commit
for ``--iterations`` iterations with the paper's config (32 envs x 512 steps, the whole batch as one minibatch,
10 epochs, 1 torch thread), in its own process at the same nice level, and reads the rollout and
update seconds of every iteration but the first (warm-up: numba's compile, the bank) from its
``progress.csv``. Prints the medians, the ratios after/before and the machine's core count.
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_compare import REPO, worktree


def train_once(tree: Path, scenarios: Path, out: Path, iterations: int, nice: int) -> list[dict]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [
        "nice",
        "-n",
        str(nice),
        sys.executable,
        "-m",
        "train.cli",
        "train",
        "--scenarios",
        str(scenarios),
        "--iterations",
        str(iterations),
        "--out",
        str(out),
        "--name",
        "run",
        "--threads",
        "1",
        "--no-progress",
    ]
    subprocess.run(cmd, check=True, env=env, cwd=tree, capture_output=True)
    with (out / "run" / "progress.csv").open(newline="") as f:
        return list(csv.DictReader(f))[1:]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True)
    ap.add_argument("--after", default="worktree")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--nice", type=int, default=0)
    args = ap.parse_args()
    if args.iterations < 2 or args.repeats < 1:
        ap.error("--iterations must be >= 2 (the first is a warm-up) and --repeats >= 1")
    trees = {"before": worktree(args.before), "after": REPO if args.after == "worktree" else worktree(args.after)}
    work = Path(tempfile.mkdtemp(prefix="bench-iteration-"))
    scenarios = work / "set"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "train.cli",
            "generate",
            "--layout",
            "four-way",
            "--count",
            str(args.count),
            "--out",
            str(scenarios),
        ],
        check=True,
        cwd=REPO,
        capture_output=True,
    )
    rows = {k: [] for k in trees}
    for r in range(args.repeats):
        for name, tree in trees.items():
            rows[name] += train_once(tree, scenarios, work / f"{name}-{r}", args.iterations, args.nice)
            print(f"repeat {r + 1}/{args.repeats} {name}: done", flush=True)
    print(f"{os.cpu_count()} cores; {args.repeats} repeats x {args.iterations - 1} timed iterations per commit")
    med = {}
    for name in trees:
        med[name] = {k: statistics.median(float(row[k]) for row in rows[name]) for k in ("rollout_s", "update_s")}
        total = med[name]["rollout_s"] + med[name]["update_s"]
        ro, up = med[name]["rollout_s"], med[name]["update_s"]
        print(f"{name:6s} rollout {ro:.3f} s  update {up:.3f} s  sum {total:.3f} s")
    for k in ("rollout_s", "update_s"):
        print(f"after/before {k}: {med['after'][k] / med['before'][k]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
