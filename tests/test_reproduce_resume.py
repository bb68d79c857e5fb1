"""``junction reproduce`` with its training worker killed equals the uninterrupted reproduce (issue 34, item 1).

The Ray worker training a run is killed with SIGKILL (as a preempted node's would be) once a seeded number
of iterations is logged; Ray retries the task, which resumes from the run's checkpoint. ``progress.csv``
(every column but the timings), the final checkpoint (byte for byte) and the test report's episodes then
equal those of a reproduce that was never interrupted. Wherever the kill lands (in a rollout, an update or
a checkpoint write: it depends on the machine's speed), the result must be the same; the test asserts
that, and that the kill happened before the run finished.
"""

from __future__ import annotations

import csv
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_helpers import ROOT, junction

from train.report_io import read_report
from train.reproduce_tasks import is_locked

pytestmark = pytest.mark.slow  # two reproduces on a local Ray

ITERATIONS = 10
RUN = "four-way_none_seed0"
TIMINGS = ("rollout_s", "update_s")


@pytest.fixture(scope="module")
def small_set(tmp_path_factory) -> Path:
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return generate_set(default_settings("four-way", count=10, seed=0), tmp_path_factory.mktemp("set") / "s")


def _args(scenarios: Path, out: Path) -> list[str]:
    return [
        "reproduce",
        *("--layouts", "four-way", "--methods", "none", "--seeds", "0", "--iterations", str(ITERATIONS)),
        *("--scenarios", f"four-way={scenarios}", "--out", str(out), "--cpus", "1", "--progress-every", "100"),
        *("--set", "ppo.n_envs=2", "--set", "ppo.n_steps=16", "--set", "ppo.batch_size=32"),
        *("--set", "checkpoint_every=2"),
    ]


def _rows(run: Path) -> list[dict]:
    if not (run / "progress.csv").exists():
        return []
    with (run / "progress.csv").open(newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMINGS} for r in csv.DictReader(f)]


def _checkpoint(run: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run / "checkpoint").iterdir())}


def test_a_killed_training_worker_is_retried_and_the_table_equals_the_uninterrupted_one(small_set, tmp_path):
    whole = tmp_path / "whole"
    r = junction(*_args(small_set, whole), timeout=900)
    assert r.returncode == 0, r.stderr

    after = random.Random(34).randrange(2, ITERATIONS - 4)  # iterations logged before the kill
    out = tmp_path / "cut"
    run = out / "runs" / RUN
    proc = subprocess.Popen(
        [sys.executable, "-m", "train.cli", *_args(small_set, out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)},
    )
    deadline = time.monotonic() + 600  # a hang guard, not a timing
    killed = None
    while killed is None and proc.poll() is None and time.monotonic() < deadline:
        if len(_rows(run)) >= after and is_locked(run):
            pid = int((run / ".lock").read_text().split()[0])  # the worker training this run
            os.kill(pid, signal.SIGKILL)
            killed = (pid, len(_rows(run)))
        time.sleep(0.01)
    stdout, stderr = proc.communicate(timeout=900)
    assert killed is not None, f"the run finished before the kill: {stderr}"
    assert killed[1] < ITERATIONS, killed
    assert proc.returncode == 0, stdout + stderr

    assert [int(row["iteration"]) for row in _rows(run)] == list(range(1, ITERATIONS + 1))
    assert _rows(run) == _rows(whole / "runs" / RUN)
    assert _checkpoint(run) == _checkpoint(whole / "runs" / RUN)
    cut_report = read_report(run / "eval-test.json")
    whole_report = read_report(whole / "runs" / RUN / "eval-test.json")
    assert cut_report["results"] == whole_report["results"]
    print(f"killed worker {killed[0]} after {killed[1]} of {ITERATIONS} iterations (seeded {after})")
