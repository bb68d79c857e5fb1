"""A run's per-iteration log: ``progress.csv`` and the TensorBoard scalars, kept in agreement.

TensorBoard holds exactly the rows of ``progress.csv`` (tag ``progress/COLUMN`` or
``train/COLUMN``, step = timesteps). On every start, :class:`ProgressLog` keeps the CSV rows of
the iterations the checkpoint holds (a kill -9 may leave later rows, or half a row) and rebuilds
``tb/`` from them, so that after a kill and ``--resume`` no iteration is missing and none is
logged twice.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from generate.scenario import DIRECTIONS
from sumo_net.atomic import atomic_dir, atomic_write
from sumo_net.errors import JunctionError

#: Train success of the iteration's episodes per goal direction (empty if none of it ended): a
#: direction the policy stops attempting shows here long before an evaluation does.
DIRECTION_FIELDS = tuple(f"success_{d}" for d in DIRECTIONS)
#: Columns of ``progress.csv``; the ``TRAIN_FIELDS`` are SB3's ``train/*`` values of the update.
TRAIN_FIELDS = (
    "loss",
    "policy_gradient_loss",
    "value_loss",
    "entropy_loss",
    "approx_kl",
    "clip_fraction",
    "explained_variance",
    "std",
)
CSV_FIELDS = (
    "iteration",
    "timesteps",
    "episodes",
    "mean_reward",
    "mean_reward_10",
    "success_rate",
    *DIRECTION_FIELDS,
    "mean_length",
    "phase",
    "mean_pred",
    "rollout_s",
    "update_s",
    *TRAIN_FIELDS,
)
TB_DIR = "tb"


class ProgressError(JunctionError, ValueError):
    """A ``progress.csv`` that does not hold the rows of the checkpoint's iterations (names the file)."""


def read_rows(path: Path, iterations: int) -> list[dict]:
    """The complete rows of iterations ``1..iterations`` in ``path`` (later or partial rows dropped).

    Raises:
        ProgressError: fewer than ``iterations`` complete consecutive rows.
    """
    rows: list[dict] = []
    if iterations == 0:
        return rows
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProgressError(f"{path} is missing; the checkpoint is at iteration {iterations}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProgressError(f"{path}: unreadable ({exc})") from None
    for row in csv.DictReader(io.StringIO(text)):
        if len(rows) == iterations:
            break
        if None in row or None in row.values() or row.get("iteration") != str(len(rows) + 1):
            break  # half a row from a kill, or a row out of sequence: stop at the last good one
        rows.append(row)
    if len(rows) < iterations:
        raise ProgressError(
            f"{path}: holds {len(rows)} complete consecutive rows, but the checkpoint is at iteration {iterations}"
        )
    return rows


def _scalars(row: dict) -> dict[str, float]:
    out = {}
    for key in CSV_FIELDS[2:]:
        value = row.get(key)
        if value in (None, ""):
            continue
        try:
            x = float(value)
        except ValueError:
            continue
        if math.isfinite(x):
            out[f"train/{key}" if key in TRAIN_FIELDS else f"progress/{key}"] = x
    return out


class ProgressLog:
    """Appends one row per iteration to ``progress.csv`` and the same values to TensorBoard."""

    def __init__(self, run_dir: Path, iterations_done: int):
        from torch.utils.tensorboard import SummaryWriter

        self.csv_path = Path(run_dir) / "progress.csv"
        self.rows = read_rows(self.csv_path, iterations_done)
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=CSV_FIELDS, restval="", extrasaction="ignore")
        writer.writeheader()
        writer.writerows(self.rows)
        atomic_write(self.csv_path, buf.getvalue())
        with atomic_dir(Path(run_dir) / TB_DIR) as tmp:  # rebuilt from the rows the checkpoint holds
            tb = SummaryWriter(str(tmp))
            for row in self.rows:
                self._add(tb, row)
            tb.close()
        self._tb = SummaryWriter(str(Path(run_dir) / TB_DIR))

    @staticmethod
    def _add(tb, row: dict) -> None:
        step = int(row["timesteps"])
        for tag, value in _scalars(row).items():
            tb.add_scalar(tag, value, step)

    def append(self, row: dict) -> None:
        """Write one iteration's row to the CSV and TensorBoard (flushed, so a kill loses nothing)."""
        row = {k: row.get(k, "") for k in CSV_FIELDS}
        with self.csv_path.open("a", newline="", encoding="utf-8") as f:
            csv.DictWriter(f, fieldnames=CSV_FIELDS).writerow(row)
        self._add(self._tb, row)
        self._tb.flush()
        self.rows.append(row)

    def close(self) -> None:
        self._tb.close()
