"""``junction plot``: training curves (paper figs. 3 and 5) and success rates (figs. 4 and 6)."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

LABELS = {"none": "PPO", "c1": "Curriculum 1", "c2": "Curriculum 2", "ttc": "TTC", "random": "Random"}
COLORS = {"none": "tab:blue", "c1": "tab:orange", "c2": "tab:green", "ttc": "tab:purple", "random": "tab:gray"}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="training curves of runs and success-rate bars of eval reports")
    p.add_argument("runs", nargs="*", type=Path, help="run directories")
    p.add_argument("--eval", nargs="*", type=Path, default=[], help="eval JSON reports")
    p.add_argument("--out", type=Path, required=True, help="PNG file")
    p.add_argument("--title", default="")
    p.set_defaults(func=run_plot)


def read_progress(run_dir: Path) -> tuple[str, list[int], list[float], list[float], list[int]]:
    path = run_dir / "progress.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing (is {run_dir} a run directory?)")
    cfg = json.loads((run_dir / "config.json").read_text())
    steps, reward10, success, phase_starts = [], [], [], []
    last_phase = None
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            steps.append(int(row["timesteps"]))
            reward10.append(float(row["mean_reward_10"]))
            success.append(float(row["success_rate"]))
            if row.get("phase") not in (None, "") and row["phase"] != last_phase:
                if last_phase is not None:
                    phase_starts.append(steps[-1])
                last_phase = row["phase"]
    return cfg["curriculum"], steps, reward10, success, phase_starts


def run_plot(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not args.runs and not args.eval:
        print("junction plot: error: give run directories and/or --eval reports", file=sys.stderr)
        return 2
    try:
        curves = [(run, *read_progress(run)) for run in args.runs]
        reports = [json.loads(p.read_text()) for p in args.eval]
    except (FileNotFoundError, json.JSONDecodeError, KeyError, ValueError) as exc:
        print(f"junction plot: error: {exc}", file=sys.stderr)
        return 2
    panels = (2 if curves else 0) + (1 if reports else 0)
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 4.2), squeeze=False)
    axes = list(axes[0])
    if curves:
        ax_r, ax_s = axes.pop(0), axes.pop(0)
        for run, cur, steps, reward10, success, phase_starts in curves:
            label = f"{LABELS.get(cur, cur)} ({run.name})"
            color = COLORS.get(cur)
            ax_r.plot(steps, reward10, label=label, color=color)
            ax_s.plot(steps, success, label=label, color=color, lw=0.8)
            for x in phase_starts:  # curriculum-1 phase changes
                for ax in (ax_r, ax_s):
                    ax.axvline(x, color=color, ls=":", lw=0.8)
        ax_r.set(xlabel="environment steps", ylabel="mean episode reward (10-update average)", title="Training curves")
        ax_s.set(xlabel="environment steps", ylabel="train success rate", title="Training success", ylim=(0, 1))
        for ax in (ax_r, ax_s):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    if reports:
        ax = axes.pop(0)
        layouts = sorted({r["layout"] for r in reports})
        methods = list(dict.fromkeys(r.get("curriculum") or r["policy"] for r in reports))
        width = 0.8 / max(len(methods), 1)
        for i, m in enumerate(methods):
            xs, vals = [], []
            for j, lay in enumerate(layouts):
                match = [r for r in reports if (r.get("curriculum") or r["policy"]) == m and r["layout"] == lay]
                if match:  # a method not evaluated on a layout gets no bar (not a zero)
                    xs.append(j + (i - (len(methods) - 1) / 2) * width)
                    vals.append(100 * max(r["success_rate"] for r in match))
            bars = ax.bar(xs, vals, width, label=LABELS.get(m, m), color=COLORS.get(m))
            ax.bar_label(bars, fmt="%.1f", fontsize=7)
        ax.set_xticks(range(len(layouts)), layouts)
        ax.set(ylabel="success rate on the test split [%]", ylim=(0, 110), title="Success rates (test split)")
        ax.legend(fontsize=7, loc="upper right", ncol=2)
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
    return 0
