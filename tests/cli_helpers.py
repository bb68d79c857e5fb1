"""Helpers of the tests that run the ``junction`` command in a subprocess (not a test module)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def junction(*args, cwd: Path | None = None, timeout: float = 300.0, **kw) -> subprocess.CompletedProcess:
    """``python -m train.cli ARGS`` with this checkout's packages first on the path."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    return subprocess.run(
        [sys.executable, "-m", "train.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        env=env,
        check=False,
        **kw,
    )


def progress_rows(run: Path) -> list[dict]:
    """The rows of a run directory's ``progress.csv``."""
    with (Path(run) / "progress.csv").open(newline="") as f:
        return list(csv.DictReader(f))
