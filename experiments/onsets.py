"""When each goal direction was learned: per run, the first iteration at which a direction's train
success reached a threshold (default 30 %; one iteration is enough, so a single noisy one can set
it), the mean train success per direction and the mean pred
(curriculum 2) over the last 10 iterations, and the mean episode length there.

Usage: python experiments/onsets.py RUN_DIR_OR_PARENT [...] [--threshold 0.3]
Reads RUN/progress.csv (written by junction train); a parent directory stands for every run in it.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from train.progress import DIRECTION_FIELDS


def runs_of(paths: list[Path]) -> list[Path]:
    out = []
    for p in paths:
        if not p.exists():
            sys.exit(f"{p}: no such run or directory")
        out += [p] if (p / "progress.csv").is_file() else sorted(q.parent for q in p.glob("*/progress.csv"))
    return out


def _mean(values: list[str]) -> float | None:
    """Mean of the non-empty cells; "nan" and "" are missing."""
    xs = [x for x in (float(v) for v in values if v not in ("", None)) if x == x]
    return sum(xs) / len(xs) if xs else None


def _fmt(x: float | None, spec: str) -> str:
    return "" if x is None else format(x, spec)


def onsets(rows: list[dict], threshold: float) -> dict[str, int | None]:
    """Direction -> first iteration with train success >= threshold (None: never)."""
    out = {}
    for field in DIRECTION_FIELDS:
        if not any(r.get(field) for r in rows):
            continue  # a direction the layout does not have (the T-junction's straight)
        out[field.removeprefix("success_")] = next(
            (int(r["iteration"]) for r in rows if r.get(field) and float(r[field]) >= threshold), None
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+", type=Path)
    ap.add_argument("--threshold", type=float, default=0.3)
    args = ap.parse_args()
    runs = runs_of(args.paths)
    if not runs:
        sys.exit(f"no progress.csv under {', '.join(map(str, args.paths))}")
    print(
        f"| run | iterations | first iteration at {args.threshold:.0%} | "
        "last 10: success by direction % | mean pred | mean length |"
    )
    print("|---|---|---|---|---|---|")
    for run in runs:
        with open(run / "progress.csv", newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        first = onsets(rows, args.threshold)
        tail = rows[-10:]
        by = {d: _mean([r.get(f"success_{d}", "") for r in tail]) for d in first}
        pred = _mean([r.get("mean_pred", "") for r in tail])
        print(
            f"| {run.name} | {len(rows)} | "
            + ", ".join(f"{d} {'never' if i is None else i}" for d, i in first.items())
            + " | "
            + ", ".join(f"{d} {100 * v:.1f}" for d, v in by.items() if v is not None)
            + f" | {_fmt(pred, '.2f')} | {_fmt(_mean([r.get('mean_length', '') for r in tail]), '.0f')} |"
        )


if __name__ == "__main__":
    main()
