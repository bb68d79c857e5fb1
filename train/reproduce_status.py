"""``junction reproduce``'s runs and progress report: :class:`Run`, one run of the grid, and one line
per run (done / running at iteration i of N, with its recent train success per goal direction /
waiting) and an ETA from the iteration times the runs' ``progress.csv`` measured."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from train.progress import DIRECTION_FIELDS

if TYPE_CHECKING:
    from train.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of ``junction reproduce``'s grid: a layout, a method and a seed, trained in ``run_dir``."""

    layout: str
    method: str
    seed: int
    config: TrainConfig
    run_dir: Path

    @property
    def name(self) -> str:
        return self.run_dir.name


def status_lines(runs: list[Run], evaluating: set[str], slots: int, failed: dict[str, str] | None = None) -> list[str]:
    """One line per run (done / running at iteration i of N / failed / waiting) and an overall ETA line;
    ``failed``: {run name: error} of the tasks that ended with an error (no ETA counted for them)."""
    from train.reproduce_tasks import is_locked

    lines, remaining_s, unknown, unfinished = [], 0.0, 0, 0
    progress = {run.name: _progress(run.run_dir) for run in runs}  # each progress.csv read once
    for run in runs:
        n = run.config.iterations
        done_it, times, recent = progress[run.name]
        if (run.run_dir / "COMPLETE").exists():
            state = "done, evaluating" if run.name in evaluating else "done"
        elif is_locked(run.run_dir):
            state = f"running at iteration {done_it} of {n}{recent}"
        elif run.name in (failed or {}):
            lines.append(f"  {run.name:<28} failed at iteration {done_it} of {n}: {failed[run.name]}")
            continue
        else:
            state = f"waiting ({done_it} of {n} iterations done)" if done_it else "waiting"
        lines.append(f"  {run.name:<28} {state}")
        if not (run.run_dir / "COMPLETE").exists():
            unfinished += 1
            per_it = _median(times) or _median([t for r in runs if r.layout == run.layout for t in progress[r.name][1]])
            if per_it is None:
                unknown += 1
            else:
                remaining_s += (n - done_it) * per_it
    if unknown:
        lines.append(f"  ETA: unknown until {unknown} more run(s) measure an iteration")
    else:
        at_once = max(1, min(slots, unfinished))
        lines.append(f"  ETA: {_hms(remaining_s / at_once)} of training left ({at_once} run(s) at a time)")
    return lines


def _progress(run_dir: Path) -> tuple[int, list[float], str]:
    """(last iteration, seconds per iteration of the last 20 rows, :func:`_recent_success`) from
    progress.csv."""
    path = run_dir / "progress.csv"
    if not path.exists():
        return 0, [], ""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    try:
        return (
            int(rows[-1]["iteration"]) if rows else 0,
            [float(r["rollout_s"]) + float(r["update_s"]) for r in rows[-20:]],
            _recent_success(rows[-10:]),
        )
    except (KeyError, ValueError):  # a row being written
        return 0, [], ""


def _recent_success(rows: list[dict]) -> str:
    """``"; train success 62 % (left 0, straight 91, right 88) over the last 10 iterations"``: the
    mean of the rows' rates, per goal direction where logged, so that a run that stops attempting
    a turn shows it while it trains ("" without rates)."""

    def mean(key: str) -> float | None:
        vals = [float(r[key]) for r in rows if r.get(key) not in (None, "", "nan")]
        return 100 * sum(vals) / len(vals) if vals else None

    overall = mean("success_rate")
    if overall is None:
        return ""
    parts = ", ".join(f"{f.removeprefix('success_')} {v:.0f}" for f in DIRECTION_FIELDS if (v := mean(f)) is not None)
    where = f" ({parts})" if parts else ""
    return f"; train success {overall:.0f} %{where} over the last {len(rows)} iterations"


def _median(xs: list[float]) -> float | None:
    return sorted(xs)[len(xs) // 2] if xs else None


def _hms(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600}h{s % 3600 // 60:02d}m{s % 60:02d}s"
