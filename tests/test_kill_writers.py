"""kill -9 of ``junction train`` at seeded random points: the checkpoint on disk is always a complete
one (the previous or the new), ``--resume`` works, and TensorBoard agrees with progress.csv.

Every kill point inside the checkpoint swap itself is covered call by call in test_atomic.py; here
the kills land wherever the seeded delays put them (rollout, update, log rows, checkpoint save).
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

pytestmark = pytest.mark.slow  # end to end: subprocess commands, training, kills

TINY = ["--envs", "2", "--n-steps", "16", "--batch-size", "32", "--no-progress"]
ITERATIONS, EXTENDED, KILLS = 14, 18, 4  # a kill cycle advances at most 3 iterations


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory) -> Path:
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return generate_set(default_settings("four-way", count=8, seed=0), tmp_path_factory.mktemp("set") / "s")


def _rows(run: Path) -> int:
    try:
        with (run / "progress.csv").open(newline="") as f:
            return sum(1 for r in csv.DictReader(f) if None not in r.values())
    except FileNotFoundError:
        return 0


def _last_iteration_s(run: Path) -> float:
    """Rollout + update seconds of the last complete row (0 if none)."""
    try:
        with (run / "progress.csv").open(newline="") as f:
            table = [r for r in csv.DictReader(f) if None not in r.values()]
        return float(table[-1]["rollout_s"]) + float(table[-1]["update_s"]) if table else 0.0
    except (FileNotFoundError, ValueError):
        return 0.0


_LIVE: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_process_left():
    """A failed assertion must not leave a trainer running."""
    yield
    while _LIVE:
        proc = _LIVE.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _start(args: list[str]) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "train.cli", "train", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    _LIVE.append(proc)
    return proc


def _kill_after_progress(proc: subprocess.Popen, run: Path, rng: random.Random) -> bool:
    """kill -9 the process at a seeded random point: after 1 or 2 new rows of progress.csv, plus a random
    fraction of an iteration (at most 3 iterations per cycle, at any machine speed).
    False if the process ended first."""
    from train.checkpoint import CheckpointError, read_state

    try:
        done = read_state(run)["iteration"]  # the resumed process truncates progress.csv to this
    except CheckpointError:
        done = 0  # a new run
    target = done + 1 + rng.randrange(2)
    fraction = rng.random()
    while proc.poll() is None and _rows(run) < target:
        time.sleep(0.01)
    time.sleep(fraction * _last_iteration_s(run))
    if proc.poll() is not None:
        return False
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    return True


def _check_checkpoint(run: Path, previous: int) -> int:
    """The checkpoint is complete (hashes match) and not older than the last one seen."""
    from train.checkpoint import checkpoint_dir, read_state

    state = read_state(run)  # raises CheckpointError on a missing or half-written file
    names = sorted(p.name for p in checkpoint_dir(run).iterdir())
    files = ["normalizer.safetensors", "optimizer.safetensors", "policy.safetensors", "state.json"]
    assert names in (files, sorted([*files, "resume.safetensors"]))  # iteration 0 has no episodes to keep
    assert previous <= state["iteration"] <= _rows(run)
    return state["iteration"]


def _assert_logs_agree(run: Path, iterations: int) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    with (run / "progress.csv").open(newline="") as f:
        table = list(csv.DictReader(f))
    assert [int(r["iteration"]) for r in table] == list(range(1, iterations + 1))
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    for tag in ("progress/update_s", "train/value_loss"):
        assert [e.step for e in acc.Scalars(tag)] == [int(r["timesteps"]) for r in table], tag


def test_kill_minus_9_at_random_points_then_resume(tmp_path, tiny_set):
    rng = random.Random(20261216)
    run = tmp_path / "r"
    args = [
        "--scenarios",
        str(tiny_set),
        "--curriculum",
        "c1",
        "--iterations",
        str(ITERATIONS),
        "--checkpoint-every",
        "1",
        "--out",
        str(tmp_path),
        "--name",
        "r",
        *TINY,
    ]
    done, kills = 0, 0
    proc = _start(args)
    for _ in range(KILLS):
        killed = _kill_after_progress(proc, run, rng)
        if not killed:
            break
        kills += 1
        done = _check_checkpoint(run, done)
        assert not (run / "COMPLETE").exists()
        proc = _start(["--resume", str(run), "--no-progress"])
    assert proc.wait(timeout=120) == 0, proc.stderr.read()
    assert kills == KILLS
    assert (run / "COMPLETE").exists()
    _assert_logs_agree(run, ITERATIONS)

    # an extended run killed part-way must not keep the finished run's COMPLETE
    proc = _start(["--resume", str(run), "--iterations", str(EXTENDED), "--no-progress"])
    assert _kill_after_progress(proc, run, rng)
    assert not (run / "COMPLETE").exists()
    _check_checkpoint(run, ITERATIONS)
    r = subprocess.run(
        [sys.executable, "-m", "train.cli", "train", "--resume", str(run), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert (run / "COMPLETE").read_text() == f"{EXTENDED} iterations\n"
    _assert_logs_agree(run, EXTENDED)
    with (run / "progress.csv").open(newline="") as f:
        phases = [int(r["phase"]) for r in csv.DictReader(f)]
    assert phases == sorted(phases)
