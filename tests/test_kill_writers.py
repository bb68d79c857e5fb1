"""kill -9 of ``junction train`` at seeded random points: the checkpoint on disk is always a complete
one (the previous or the new), ``--resume`` works, and TensorBoard agrees with progress.csv.

Every kill point inside the checkpoint swap itself is covered call by call in test_atomic.py; here
the kills land at seeded calls of the work (an env step of a rollout, an Adam step of an update, a
tensor file of a checkpoint write; ``tests/kill_at.py``), so at the same point on any machine at any load.
"""

from __future__ import annotations

import csv
import random
import subprocess
import sys
from pathlib import Path

import pytest
from cli_helpers import ROOT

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


#: calls of each kill point per iteration of TINY (2 envs x 16 steps; one minibatch, 10 epochs; --checkpoint-every 1)
PER_ITERATION = {"rollout": 16, "update": 10, "checkpoint": 4}


def _seeded_kill(rng: random.Random) -> tuple[str, int]:
    """A kill point and call: within the process's 2nd or 3rd iteration, so a cycle advances at most 3."""
    point = rng.choice(sorted(PER_ITERATION))
    per = PER_ITERATION[point]
    return point, per * rng.randrange(1, 3) + 1 + rng.randrange(per)


def _killed(args: list[str], rng: random.Random) -> int:
    """``junction train ARGS`` killed with SIGKILL at a seeded point; its return code (-9 when it got there)."""
    point, n = _seeded_kill(rng)
    r = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "kill_at.py"), point, str(n), "train", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    return r.returncode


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
    done = 0
    resume = ["--resume", str(run), "--no-progress"]
    for k in range(KILLS):
        assert _killed(args if k == 0 else resume, rng) == -9
        done = _check_checkpoint(run, done)
        assert not (run / "COMPLETE").exists()
    r = subprocess.run([sys.executable, "-m", "train.cli", "train", *resume], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (run / "COMPLETE").exists()
    _assert_logs_agree(run, ITERATIONS)

    # an extended run killed part-way must not keep the finished run's COMPLETE
    assert _killed(["--resume", str(run), "--iterations", str(EXTENDED), "--rebudget", "--no-progress"], rng) == -9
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
