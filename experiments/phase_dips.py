"""Curriculum 1's phase-change dips against the same statistic where no phase changes (issue 12).

The acceptance bound: train success falls by less than 5 points in the 10 iterations after each
curriculum-1 phase change. The dip here is the mean train success of the 3 iterations before the
change minus the least of the 10 after it (points), as in docs/results.md. Train success of one
iteration is a share of some 100-250 episodes, so the least of 10 such values lies below their mean
even when nothing changes: the same statistic at every iteration at least ``--margin`` iterations
from a change (and from ``--from`` on, past the first learning) is the noise floor to read the dips
against.

The first iteration after a change is a rollout of the policy as it stood before the change (its
update comes after the rollout), so its fall (the mean of the 3 before minus that iteration alone)
is what dropping the future states costs an unchanged policy, before any learning on the new phase;
it is printed beside the dip, with its own noise floor.

    python experiments/phase_dips.py reproduce/runs/four-way_c1_seed0/progress.csv \\
        results/default-init/reproduce/runs/four-way_c1_seed0/progress.csv
    python experiments/phase_dips.py reproduce/runs/*_c1_seed*/progress.csv --ramp 40
    python experiments/phase_dips.py results/c1-hard-switch/reproduce/runs/*_c1_seed*/progress.csv --ramp 40
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path


def read(path: Path) -> tuple[list[float | None], list[str]]:
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    rate = [float(r["success_rate"]) if r["success_rate"] not in ("", "nan") else None for r in rows]
    return rate, [r["phase"] for r in rows]


def dip(rate: list[float | None], i: int) -> float | None:
    """Points lost from the 3 iterations before index ``i`` to the least of the 10 from it on."""
    return dip_from(rate, i, 0)


def dip_from(rate: list[float | None], i: int, k: int) -> float | None:
    """Points lost from the 3 iterations before a ramp of ``k`` iterations (``c1_ramp=k``, which
    begins at index ``i - k``) to the least from the ramp's start to 10 after the change at ``i``: a
    ramp that moved the fall before the change does not hide it."""
    if i + 10 > len(rate):  # a window cut short by the run's end is not measured
        return None
    start = max(i - k, 0)
    before = [x for x in rate[max(start - 3, 0) : start] if x is not None]
    during = [x for x in rate[start : i + 10] if x is not None]
    if not before or not during:
        return None
    return 100 * (sum(before) / len(before) - min(during))


def first(rate: list[float | None], i: int) -> float | None:
    """Points lost from the 3 iterations before index ``i`` to iteration ``i`` alone."""
    before = [x for x in rate[max(i - 3, 0) : i] if x is not None]
    if not before or i >= len(rate) or rate[i] is None:
        return None
    return 100 * (sum(before) / len(before) - rate[i])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("progress", nargs="+", type=Path, help="progress.csv files of curriculum-1 runs")
    ap.add_argument("--from", dest="start", type=int, default=300, help="first iteration of the noise floor")
    ap.add_argument("--margin", type=int, default=14, help="iterations kept clear of a change for the floor")
    ap.add_argument("--ramp", type=int, default=0, help="the run's c1_ramp: also print each dip from the ramp's start")
    args = ap.parse_args(argv)
    pooled: dict[str, list[float]] = {"after the change": [], "from the ramp's start": []}
    for path in args.progress:
        rate, phase = read(path)
        changes = [i for i in range(1, len(phase)) if phase[i] != phase[i - 1]]
        dips = [(i + 1, dip(rate, i)) for i in changes]
        pooled["after the change"] += [d for _, d in dips if d is not None]
        # iterations from --from on, at least --margin from every change: the noise floor's windows
        quiet = [i for i in range(max(args.start - 1, 3), len(rate)) if all(abs(i - c) >= args.margin for c in changes)]
        floor = [d for i in quiet if (d := dip(rate, i)) is not None]
        shown = ", ".join(f"it {it}: {d:.1f}" for it, d in dips if d is not None) or "none measurable"
        print(f"{path}: dips at the phase changes {shown}")
        if args.ramp > 0:
            ramped = [(i + 1, dip_from(rate, i, args.ramp)) for i in changes]
            pooled["from the ramp's start"] += [d for _, d in ramped if d is not None]
            shown = ", ".join(f"it {it}: {d:.1f}" for it, d in ramped if d is not None) or "none measurable"
            print(f"  from the ramp's start ({args.ramp} iterations before each change) {shown}")
        falls = [(i + 1, first(rate, i)) for i in changes]
        shown = ", ".join(f"it {it}: {d:.1f}" for it, d in falls if d is not None) or "none measurable"
        print(f"  of which the first iteration alone (the unchanged policy) {shown}")
        if floor:
            over = 100 * sum(d >= 5 for d in floor) / len(floor)
            print(
                f"  no change (iterations >= {args.start}, {len(floor)} windows): median "
                f"{statistics.median(floor):.1f} points, {over:.0f} % of windows at 5 or more"
            )
            ones = [d for i in quiet if (d := first(rate, i)) is not None]
            if len(ones) >= 2:
                print(
                    f"  one iteration, no change: median {statistics.median(ones):.1f} points, "
                    f"90th percentile {statistics.quantiles(ones, n=10)[-1]:.1f}"
                )
    if len(args.progress) > 1:
        for name, values in pooled.items():
            if values:
                print(
                    f"all {len(args.progress)} runs, {name}: {sum(d < 5 for d in values)} of {len(values)} changes "
                    f"under 5 points, median {statistics.median(values):.1f}, largest {max(values):.1f}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
