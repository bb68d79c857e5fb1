"""A run killed with SIGKILL and resumed equals the uninterrupted run: ``progress.csv`` in every column
but the timings, and the final checkpoint (weights, optimiser, normaliser, random and episode states)
byte for byte. For PPO, curriculum 1 and curriculum 2 on tiny budgets, one run each is killed at seeded
points in the middle of a rollout, of an update and of a checkpoint write (``tests/kill_at.py`` kills at the
N-th env step, Adam step or checkpoint file, at any machine speed), resumed after each kill. Every env's
episode is still in progress at each kill (16 steps per iteration), so the episodes' state matters.
"""

from __future__ import annotations

import csv
import random
import subprocess
import sys
from pathlib import Path

import pytest
from cli_helpers import ROOT, junction

pytestmark = pytest.mark.slow

ITERATIONS = 8
TINY = ["--envs", "2", "--n-steps", "16", "--batch-size", "32", "--checkpoint-every", "2", "--no-progress"]
TIMINGS = ("rollout_s", "update_s")


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory) -> Path:
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return generate_set(default_settings("four-way", count=8, seed=0), tmp_path_factory.mktemp("set") / "s")


def _table(run: Path) -> list[dict]:
    with (run / "progress.csv").open(newline="") as f:
        return [{k: v for k, v in row.items() if k not in TIMINGS} for row in csv.DictReader(f)]


def _checkpoint(run: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run / "checkpoint").iterdir())}


def _killed(point: str, n: int, *args) -> int:
    r = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "kill_at.py"), point, str(n), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    return r.returncode


@pytest.mark.parametrize("curriculum, seed", [("none", 3), ("c1", 4), ("c2", 5)])
def test_killed_and_resumed_equals_uninterrupted(curriculum, seed, tiny_set, tmp_path):
    new = ["train", "--scenarios", tiny_set, "--curriculum", curriculum, "--iterations", ITERATIONS]
    new += ["--seed", seed, "--out", tmp_path, *TINY]
    r = junction(*new, "--name", "whole")
    assert r.returncode == 0, r.stderr

    rng = random.Random(seed)  # where the kills land: within 3 iterations each, so that all three happen
    kills = [("rollout", rng.randrange(1, 48)), ("update", rng.randrange(1, 30)), ("checkpoint", rng.randrange(1, 5))]
    run = tmp_path / "cut"
    codes = [_killed(*kills[0], *new, "--name", "cut")]
    for point, n in kills[1:]:
        codes.append(_killed(point, n, "train", "--resume", run, "--no-progress"))
    assert codes == [-9, -9, -9], f"a kill point was not reached: {codes} for {kills}"
    r = junction("train", "--resume", run, "--no-progress")
    assert r.returncode == 0, r.stderr

    whole = tmp_path / "whole"
    assert _table(run) == _table(whole)
    assert [int(row["iteration"]) for row in _table(run)] == list(range(1, ITERATIONS + 1))
    assert _checkpoint(run) == _checkpoint(whole)
