"""``junction plot``: training curves (paper figs. 3 and 5) and success rates (figs. 4 and 6).

Several runs of one method (e.g. seeds) keep the method's colour and get their own line style,
labelled with their seed. Several eval reports of one method and layout are aggregated: the
bar is their mean, the error bar their min-max range, labelled ``mean of k``. A report of part
of a split (``junction eval --limit``) is labelled ``partial`` with the episodes it covers.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
from pathlib import Path

from sumo_net.atomic import atomic_path
from sumo_net.errors import JunctionError, UsageError

LABELS = {"none": "PPO", "c1": "Curriculum 1", "c2": "Curriculum 2", "ttc": "TTC", "random": "Random"}
COLORS = {"none": "tab:blue", "c1": "tab:orange", "c2": "tab:green", "ttc": "tab:purple", "random": "tab:gray"}
STYLES = ("-", "--", "-.", ":")
#: File types matplotlib's Agg backend writes.
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")


class PlotInputError(JunctionError, ValueError):
    """A run directory or an eval report cannot be plotted; the message names the file."""


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="training curves of runs and success-rate bars of eval reports")
    p.add_argument("runs", nargs="*", type=Path, help="run directories")
    p.add_argument(
        "--eval",
        nargs="*",
        type=Path,
        default=[],
        help="eval JSON reports (several of one method and layout: mean bar with min-max range)",
    )
    p.add_argument("--out", type=Path, required=True, help="image file (" + ", ".join(IMAGE_SUFFIXES) + ")")
    p.add_argument("--title", default="")
    p.set_defaults(func=run_plot)


def _json(path: Path) -> object:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PlotInputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise PlotInputError(f"{path}: is a directory, expected a JSON file") from None
    except OSError as exc:
        raise PlotInputError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise PlotInputError(f"{path}: malformed JSON ({exc})") from None


def _rate(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and 0 <= v <= 1


def load_report(path: Path) -> dict:
    """An eval report of ``junction eval``, checked; ``complete`` is filled in for old reports
    (from ``--limit`` in their ``command``)."""
    data = _json(path)
    if isinstance(data, dict) and str(data.get("schema", "")).startswith("sumo-junction-rl/"):
        raise PlotInputError(f"{path}: is a {data['schema']} file, not an eval report (junction eval writes those)")
    if not isinstance(data, dict):
        raise PlotInputError(f"{path}: not an eval report (a JSON {type(data).__name__}, expected an object)")
    from train.report_io import summary_intact

    if not summary_intact(data):
        raise PlotInputError(f"{path}: corrupt (its content does not match its own SHA-256, or that key is damaged)")
    for key, ok in (
        ("layout", lambda v: isinstance(v, str)),
        ("success_rate", _rate),
        ("episodes", lambda v: isinstance(v, int) and not isinstance(v, bool) and v > 0),
    ):
        if not ok(data.get(key)):
            raise PlotInputError(f"{path}: not an eval report: field {key!r} is missing or bad ({data.get(key)!r})")
    method = data.get("curriculum") or data.get("policy")
    if not isinstance(method, str):
        raise PlotInputError(f"{path}: not an eval report: neither 'curriculum' nor 'policy' names the method")
    complete = data.get("complete")
    if not isinstance(complete, bool):
        try:
            complete = "--limit" not in shlex.split(str(data.get("command", "")))
        except ValueError:
            complete = False
    return {**data, "method": method, "complete": complete, "path": str(path)}


def read_progress(run_dir: Path) -> tuple[str, int | None, list[int], list[float], list[float], list[int]]:
    """Curriculum, seed, and per iteration: steps, 10-update mean reward, success, phase starts."""
    path = run_dir / "progress.csv"
    if not path.is_file():
        raise PlotInputError(f"{path} is missing (is {run_dir} a run directory?)")
    cfg = _json(run_dir / "config.json")
    if not isinstance(cfg, dict) or not isinstance(cfg.get("curriculum"), str):
        raise PlotInputError(f"{run_dir / 'config.json'}: field 'curriculum' is missing")
    seed = cfg.get("seed") if isinstance(cfg.get("seed"), int) else None
    steps, reward10, success, phase_starts = [], [], [], []
    last_phase = None
    try:
        with path.open(newline="", encoding="utf-8") as f:
            for i, row in enumerate(csv.DictReader(f), start=2):
                try:
                    steps.append(int(row["timesteps"]))
                    reward10.append(float(row["mean_reward_10"]))
                    success.append(float(row["success_rate"]))
                except (KeyError, TypeError, ValueError) as exc:
                    raise PlotInputError(f"{path}: line {i}: bad or missing column ({exc})") from None
                if row.get("phase") not in (None, "") and row["phase"] != last_phase:
                    if last_phase is not None:
                        phase_starts.append(steps[-1])
                    last_phase = row["phase"]
    except (UnicodeDecodeError, csv.Error) as exc:
        raise PlotInputError(f"{path}: malformed CSV ({exc})") from None
    return cfg["curriculum"], seed, steps, reward10, success, phase_starts


def bar_groups(reports: list[dict]) -> tuple[list[str], list[str], dict[tuple[str, str], dict]]:
    """Layouts, methods (first-seen order) and per (method, layout): mean, min, max, count,
    partial (some report covers part of its split) and the episodes of each report."""
    layouts = sorted({r["layout"] for r in reports})
    methods = list(dict.fromkeys(r["method"] for r in reports))
    groups = {}
    for m in methods:
        for lay in layouts:
            match = [r for r in reports if r["method"] == m and r["layout"] == lay]
            if match:
                vals = [100 * r["success_rate"] for r in match]
                groups[m, lay] = {
                    "mean": sum(vals) / len(vals),
                    "min": min(vals),
                    "max": max(vals),
                    "n": len(vals),
                    "partial": not all(r["complete"] for r in match),
                    "episodes": [r["episodes"] for r in match],
                }
    return layouts, methods, groups


def _bar_label(g: dict) -> str:
    text = f"{g['mean']:.1f}"
    if g["n"] > 1:
        text += f"\nmean of {g['n']}\n{g['min']:.1f}-{g['max']:.1f}"
    if g["partial"]:
        text += "\npartial: " + "/".join(map(str, g["episodes"])) + " ep."
    return text


def _draw_curves(ax_r, ax_s, curves) -> None:
    seen: dict[str, int] = {}
    for run, cur, seed, steps, reward10, success, phase_starts in curves:
        k = seen[cur] = seen.get(cur, -1) + 1  # the k-th run of this method: its own line style
        label = f"{LABELS.get(cur, cur)}" + (f" seed {seed}" if seed is not None else "") + f" ({run.name})"
        style = {"color": COLORS.get(cur), "ls": STYLES[k % len(STYLES)]}
        ax_r.plot(steps, reward10, label=label, **style)
        ax_s.plot(steps, success, label=label, lw=0.8, **style)
        for x in phase_starts:  # curriculum-1 phase changes
            for ax in (ax_r, ax_s):
                ax.axvline(x, color=style["color"], ls=":", lw=0.6)
    ax_r.set(xlabel="environment steps", ylabel="mean episode reward (10-update average)", title="Training curves")
    ax_s.set(xlabel="environment steps", ylabel="train success rate", title="Training success", ylim=(0, 1))
    for ax in (ax_r, ax_s):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)


def _draw_bars(ax, reports) -> None:
    layouts, methods, groups = bar_groups(reports)
    width = 0.8 / max(len(methods), 1)
    for i, m in enumerate(methods):
        xs, vals, lo, hi, labels = [], [], [], [], []
        for j, lay in enumerate(layouts):
            g = groups.get((m, lay))
            if g:  # a method not evaluated on a layout gets no bar (not a zero)
                xs.append(j + (i - (len(methods) - 1) / 2) * width)
                vals.append(g["mean"])
                lo.append(g["mean"] - g["min"])
                hi.append(g["max"] - g["mean"])
                labels.append(_bar_label(g))
        partial = any(groups[m, lay]["partial"] for lay in layouts if (m, lay) in groups)
        bars = ax.bar(
            xs,
            vals,
            width,
            color=COLORS.get(m),
            label=LABELS.get(m, m) + (" (partial)" if partial else ""),
            hatch="//" if partial else None,
        )
        multi = [k for k in range(len(xs)) if lo[k] or hi[k]]  # a range bar only where reports differ
        if multi:
            ax.errorbar(
                [xs[k] for k in multi],
                [vals[k] for k in multi],
                yerr=[[lo[k] for k in multi], [hi[k] for k in multi]],
                fmt="none",
                ecolor="black",
                capsize=3,
                lw=0.8,
            )
        ax.bar_label(bars, labels=labels, fontsize=6, padding=2)
    ax.set_xticks(range(len(layouts)), layouts)
    any_partial = any(g["partial"] for g in groups.values())
    title = "Success rates (test split" + (", hatched = partial" if any_partial else "") + ")"
    ax.set(ylabel="success rate [%] (several reports: mean, min-max)", ylim=(0, 125), title=title)
    ax.legend(fontsize=7, loc="upper right", ncol=2)


def run_plot(args: argparse.Namespace) -> int:
    from generate.paths import check_output_file

    if not args.runs and not args.eval:
        raise UsageError("give run directories and/or --eval reports")
    check_output_file(args.out, IMAGE_SUFFIXES, what="--out")  # errors: one line, by the dispatcher
    curves = [(run, *read_progress(run)) for run in args.runs]
    reports = [load_report(p) for p in args.eval]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (2 if curves else 0) + (1 if reports else 0)
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 4.2), squeeze=False)
    axes = list(axes[0])
    if curves:
        _draw_curves(axes.pop(0), axes.pop(0), curves)
    if reports:
        _draw_bars(axes.pop(0), reports)
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, dpi=120, format=args.out.suffix[1:].lower())
    print(f"wrote {args.out}")
    return 0
