"""Two `junction reproduce` tables side by side, per layout and method (issue 12): the paper's best,
each table's best of its seeds, mean, least, the weakest goal direction of any seed and how many
seeds keep every direction at ``--bound`` % or more; the seeds each table holds are named, so a
table still in progress is read as such.

    git show 15e8300:results/paper-reward/reproduce/table.json > paper-reward.json  # an archived table
    python experiments/compare_tables.py paper-reward.json reproduce/table.json \\
        --labels "paper's reward" "reward for motion"
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

METHODS = {"none": "PPO", "c1": "curriculum 1", "c2": "curriculum 2"}


def summary(entry: dict, bound: float) -> str:
    seeds = entry["seeds"]
    pct = [100 * s["success_rate"] for s in seeds]
    weakest = min((100 * v, d, s["seed"]) for s in seeds for d, v in s["by_goal"].items())
    kept = sum(min(s["by_goal"].values()) * 100 >= bound for s in seeds)
    names = ",".join(str(s["seed"]) for s in sorted(seeds, key=lambda s: s["seed"]))
    return (
        f"{max(pct):.2f} / {sum(pct) / len(pct):.2f} / {min(pct):.2f} | {weakest[1]} {weakest[0]:.1f} "
        f"(seed {weakest[2]}) | {kept} of {len(seeds)} (seeds {names})"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tables", nargs=2, type=Path, help="two table.json files")
    ap.add_argument("--labels", nargs=2, default=None)
    ap.add_argument("--bound", type=float, default=80.0, help="per-direction success bound, %%")
    args = ap.parse_args(argv)
    tables = [json.loads(p.read_text()) for p in args.tables]
    labels = args.labels or [str(p.parent) for p in args.tables]
    print(
        "| layout | method | paper | "
        + " | ".join(f"{lab}: best / mean / least | weakest | kept" for lab in labels)
        + " |"
    )
    print("|---|---|---|" + "---|---|---|" * 2)
    for layout in tables[0]["layouts"]:
        for method, name in METHODS.items():
            entries = [t["layouts"].get(layout, {}).get(method) for t in tables]
            if not any(entries):
                continue
            paper = next(e["paper"] for e in entries if e)
            cells = [summary(e, args.bound) if e else "not run | | " for e in entries]
            print(f"| {layout} | {name} | {paper:.2f} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
