"""Train success per goal direction over training, one panel per direction, one line per run
(the per-direction columns of progress.csv, averaged over a moving window of iterations).

Usage: python experiments/plot_directions.py RUN_DIR... --out IMAGE [--window 10] [--labels A,B,...]
(default labels: the run directories' names)
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from generate.scenario import DIRECTIONS


def curve(run: Path, direction: str, window: int) -> tuple[list[int], list[float]]:
    """(iterations, moving mean of success_DIRECTION over the last ``window`` logged values)."""
    with (run / "progress.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    its, ys, vals = [], [], []
    for r in rows:
        v = r.get(f"success_{direction}", "")
        if v not in ("", "nan", None):
            vals.append(float(v))
        if vals:
            its.append(int(r["iteration"]))
            ys.append(100 * sum(vals[-window:]) / len(vals[-window:]))
    return its, ys


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--window", type=int, default=10)
    ap.add_argument("--labels", help="comma-separated, one per run (default: the run directories' names)")
    a = ap.parse_args()
    labels = a.labels.split(",") if a.labels else [run.name for run in a.runs]
    if len(labels) != len(a.runs):
        ap.error(f"--labels: {len(labels)} labels for {len(a.runs)} runs")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(DIRECTIONS), figsize=(13, 3.8), sharey=True)
    for ax, d in zip(axes, DIRECTIONS, strict=True):
        for run, label in zip(a.runs, labels, strict=True):
            its, ys = curve(run, d, a.window)
            ax.plot(its, ys, label=label)
        ax.set(title=f"goal {d}", xlabel="iteration", ylim=(0, 100))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"train success [%] ({a.window}-iteration mean)")
    axes[-1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
