"""Stopping ``junction reproduce`` (SIGTERM to the driver, Ctrl-C to its process group) loses no
finished iteration: the trainings running on Ray save a checkpoint of their last whole iteration
before the driver exits, and the same command continues from there. Real Ray, real SUMO."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from train.reproduce_tasks import is_locked

pytestmark = pytest.mark.slow  # real Ray and SUMO, two trainings

RUN = "four-way_none_seed0"


def _rows(run: Path) -> list[int]:
    with (run / "progress.csv").open(newline="") as f:
        return [int(r["iteration"]) for r in csv.DictReader(f)]


def _start(scenarios: Path, out: Path, iterations: int) -> subprocess.Popen:
    args = ["reproduce", "--layouts", "four-way", "--methods", "none", "--seeds", "0"]
    args += ["--iterations", str(iterations), "--scenarios", f"four-way={scenarios}", "--out", str(out)]
    args += ["--cpus", "1", "--progress-every", "60", "--no-baselines"]
    # no periodic checkpoint within the budget: only the stop itself can save the iterations run
    args += ["--set", "checkpoint_every=100000", "--set", "ppo.n_envs=2", "--set", "ppo.n_steps=32"]
    args += ["--set", "ppo.batch_size=64"]
    return subprocess.Popen(
        [sys.executable, "-m", "train.cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal gives a foreground job
        # a shell may start background jobs with SIGINT ignored: give the run a terminal's Ctrl-C
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _stop_after(proc: subprocess.Popen, run: Path, rows: int, send) -> str:
    deadline = time.monotonic() + 400  # a hang guard, not a timing
    while not ((run / "progress.csv").exists() and len(_rows(run)) >= rows):
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, "the run never reached its iterations"
        time.sleep(0.1)
    send(proc)
    _, stderr = proc.communicate(timeout=300)
    deadline = time.monotonic() + 120  # its own hang guard
    while is_locked(run):  # the worker has let go of the run
        assert time.monotonic() < deadline, "a Ray worker outlived its stopped driver"
        time.sleep(0.2)
    return stderr


def _kill(proc: subprocess.Popen) -> None:
    """After a failed assertion: the driver's group (Ray, its trainings) goes too."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def test_sigterm_and_ctrl_c_save_every_finished_iteration_and_the_rerun_continues(fourway_set, tmp_path):
    out = tmp_path / "out"
    run = out / "runs" / RUN
    state = run / "checkpoint" / "state.json"

    proc = _start(fourway_set, out, 400)
    try:
        stderr = _stop_after(proc, run, 4, lambda p: os.kill(p.pid, signal.SIGTERM))
    finally:
        _kill(proc)
    assert proc.returncode == 143, stderr
    assert "terminated; rerun the same command" in stderr
    done = json.loads(state.read_text())["iteration"]
    assert done >= 4 and _rows(run) == list(range(1, done + 1)), stderr  # every logged iteration is saved
    assert f"{RUN}: checkpoint at iteration {done}" in stderr
    assert not (run / "COMPLETE").exists()

    proc = _start(fourway_set, out, 400)  # the same command continues; Ctrl-C reaches the driver's group
    try:
        stderr = _stop_after(proc, run, done + 3, lambda p: os.killpg(p.pid, signal.SIGINT))
    finally:
        _kill(proc)
    assert proc.returncode == 130, stderr
    assert "interrupted; rerun the same command" in stderr
    again = json.loads(state.read_text())["iteration"]
    assert again >= done + 3 and _rows(run) == list(range(1, again + 1)), stderr
