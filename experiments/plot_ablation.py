"""Train success and 10-update reward against env steps for every ablation run, labelled by run name.

Usage: python experiments/plot_ablation.py OUT_DIR --out docs/ablation-curves.png [--runs NAME ...]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--runs", nargs="*")
    a = ap.parse_args()
    runs = sorted(p for p in a.out_dir.iterdir() if (p / "progress.csv").exists())
    if a.runs:
        runs = [r for r in runs if r.name in a.runs]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.8))
    for run in runs:
        rows = list(csv.DictReader((run / "progress.csv").open()))
        steps = [int(r["timesteps"]) / 1e6 for r in rows]
        style = "--" if "_none_" in run.name else "-"
        ax1.plot(steps, [100 * float(r["success_rate"]) for r in rows], style, label=run.name, lw=1.3)
        ax2.plot(steps, [float(r["mean_reward_10"]) for r in rows], style, label=run.name, lw=1.3)
    ax1.set(xlabel="env steps [M]", ylabel="train success [%]", title="train success (per iteration)")
    ax2.set(xlabel="env steps [M]", ylabel="reward", title="mean episode reward, 10-update average")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    ax2.legend(fontsize=7, loc="lower right")
    fig.suptitle("four-way, seed 0 (unless _s1), fit split, 100 iterations; dashed: standard PPO, solid: curriculum 1")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
