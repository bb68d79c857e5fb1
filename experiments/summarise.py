"""Summarise ablation runs: validation success overall and per goal direction, the weakest
direction, final train success, curriculum 1's train-success dip after each phase change, and
the iteration from which a goal direction's train success stayed below 5 %, or "never" if it
never went above (runs whose progress.csv has the per-direction columns).

Usage: python experiments/summarise.py OUT_DIR [--md FILE]
Reads OUT_DIR/NAME/progress.csv and OUT_DIR/NAME-val.json (written by experiments/ablate_task.sh).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from train.progress import DIRECTION_FIELDS


def phase_dips(rows: list[dict]) -> list[float]:
    """Train success (percentage points) lost in the 10 iterations after each phase change:
    the mean over the 3 iterations before the change minus the least value in the 10 after."""
    dips = []
    for i in range(1, len(rows)):
        if rows[i]["phase"] != rows[i - 1]["phase"]:
            before = [float(r["success_rate"]) for r in rows[max(0, i - 3) : i]]
            after = [float(r["success_rate"]) for r in rows[i : i + 10]]
            dips.append(100 * (sum(before) / len(before) - min(after)))
    return dips


def pooled_dips(rows: list[dict], window: int = 10, ramp: int = 0) -> list[float]:
    """Train success (percentage points) lost after each phase change, pooled over episodes: the
    success rate of every episode finished in the ``window`` iterations before the change minus
    that of the ``window`` after. With a ramp (``c1_ramp`` = K > 0), "before" ends where the ramp
    begins, K iterations before the change, so that what the ramp loses counts too. A single
    iteration's rate rests on 30-150 episodes, so the
    least of 10 such rates (:func:`phase_dips`) sits several points below their mean even where
    nothing changed; pooling compares like with like."""

    def rate(part):
        n = sum(int(r["episodes"]) for r in part)
        return sum(int(r["episodes"]) * float(r["success_rate"]) for r in part) / n if n else float("nan")

    dips = []
    for i in range(1, len(rows)):
        if rows[i]["phase"] != rows[i - 1]["phase"]:
            start = i - ramp
            dips.append(100 * (rate(rows[max(0, start - window) : start]) - rate(rows[i : i + window])))
    return dips


def direction_series(rows: list[dict]) -> dict[str, list[float | None]]:
    """Per goal direction logged in ``rows`` (the per-direction columns of progress.csv): its train
    success per iteration, None where no episode of it ended."""
    present = [f for f in DIRECTION_FIELDS if rows and f in rows[0]]
    return {
        f.removeprefix("success_"): [float(r[f]) if r[f] not in ("", "nan") else None for r in rows] for f in present
    }


def lost_at(rows: list[dict], floor: float = 0.05, window: int = 10) -> dict[str, int]:
    """Per goal direction whose train success was ever above ``floor``: the first iteration from
    which its mean over every later ``window``-iteration span stays below ``floor`` (the turn the
    policy stopped attempting, or stopped managing), if that stretch is at least ``window`` long.
    Directions never lost, or never logged, are left out."""
    out = {}
    for direction, vals in direction_series(rows).items():
        if not any(v is not None and v > floor for v in vals):
            continue
        start = None  # start of the trailing stretch of spans below the floor
        for i in range(len(vals)):
            span = [v for v in vals[i : i + window] if v is not None]
            if span:
                below = sum(span) / len(span) < floor
                start = (start if start is not None else i) if below else None
        if start is not None and start < len(rows) - window:
            out[direction] = int(rows[start]["iteration"])
    return out


def never_learned(rows: list[dict], floor: float = 0.05) -> list[str]:
    """Goal directions logged in ``rows`` whose train success never went above ``floor``."""
    return [
        d
        for d, vals in direction_series(rows).items()
        if any(v is not None for v in vals) and max(v for v in vals if v is not None) <= floor
    ]


def summarise(out: Path) -> list[dict]:
    table = []
    for run in sorted(p for p in out.iterdir() if (p / "progress.csv").exists()):
        rows = list(csv.DictReader((run / "progress.csv").open()))
        ev = out / f"{run.name}-val.json"
        rep = json.loads(ev.read_text()) if ev.exists() else None
        last = rows[-10:]
        cfg = json.loads((run / "config.json").read_text()) if (run / "config.json").exists() else {}
        ramp = int(cfg.get("c1_ramp", 0))
        entry = {
            "run": run.name,
            "iterations": len(rows),
            "steps_M": int(rows[-1]["timesteps"]) / 1e6,
            "train_success_last10": 100 * sum(float(r["success_rate"]) for r in last) / len(last),
            "dips": phase_dips(rows) if rows and rows[0].get("phase") not in (None, "") else [],
            "pooled_dips": pooled_dips(rows, ramp=ramp) if rows and rows[0].get("phase") not in (None, "") else [],
            "lost_at": lost_at(rows),
            "never_learned": never_learned(rows),
        }
        if rep:
            entry["val"] = 100 * rep["success_rate"]
            entry["by_goal"] = {g: 100 * v["success_rate"] for g, v in sorted(rep["by_goal"].items())}
            entry["time_outs"] = rep["outcomes"].get("time_out", 0)
            entry["episodes"] = rep["episodes"]
        table.append(entry)
    return table


def markdown(table: list[dict]) -> str:
    lines = [
        "| run | iterations | val success % | left | straight | right | weakest | time-outs | "
        "train success (last 10 it.) % | c1 dips after phase changes (points) | pooled dips (points) | "
        "lost in training at iteration (never: never above 5 %) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in table:
        g = e.get("by_goal", {})
        weakest = min(g.values()) if g else float("nan")
        dips = ", ".join(f"{d:.1f}" for d in e["dips"]) or "-"
        pooled = ", ".join(f"{d:.1f}" for d in e.get("pooled_dips", [])) or "-"
        lost = [f"{d} {i}" for d, i in e.get("lost_at", {}).items()]
        lost = ", ".join(lost + [f"{d} never" for d in e.get("never_learned", [])]) or "-"
        lines.append(
            f"| {e['run']} | {e['iterations']} | {e.get('val', float('nan')):.1f} | "
            f"{g.get('left', float('nan')):.1f} | {g.get('straight', float('nan')):.1f} | "
            f"{g.get('right', float('nan')):.1f} | {weakest:.1f} | {e.get('time_outs', '-')} | "
            f"{e['train_success_last10']:.1f} | {dips} | {pooled} | {lost} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--md", type=Path)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    table = summarise(a.out)
    text = markdown(table)
    print(text)
    if a.md:
        a.md.write_text(text)
    if a.json:
        a.json.write_text(json.dumps(table, indent=1) + "\n")


if __name__ == "__main__":
    main()
