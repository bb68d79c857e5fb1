"""A resume that would move curriculum 1's phase boundaries is refused unless ``--rebudget`` is given.

Before, ``junction train --resume RUN --iterations 20`` on a 650-iteration curriculum-1 run stopped
early moved it from phase 0 to phase 4 in one iteration and marked it COMPLETE, without a word.
The rule itself is unit-tested on plain values; the command on a real (tiny) run.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from cli_helpers import junction, progress_rows
from run_helpers import write_signed_state

from train.config import TrainConfig, c1_phase
from train.schedule import c1_rebudget_change

TINY = ["--envs", "2", "--n-steps", "16", "--batch-size", "32", "--no-progress"]


def test_shortening_a_run_in_phase_0_names_what_changes():
    msg = c1_rebudget_change(TrainConfig(iterations=650, c1_ramp=0), 20, done=19, phase=0)
    assert msg is not None
    assert "130, 260, 390, 520 of the run's 650" in msg and "4, 8, 12, 16 of 20" in msg
    assert "iteration 20 would train in phase 4 instead of phase 0" in msg


def test_the_ramp_counts_as_part_of_the_schedule():
    """Doubling the budget of a run inside its first ramp (c1_ramp 40: iterations 90-129 of 650) moves it."""
    msg = c1_rebudget_change(TrainConfig(iterations=650), 1300, done=100, phase=0)
    assert msg is not None and "instead of phase 0 (ramp share" in msg


@pytest.mark.parametrize(
    ("cfg", "iterations", "done", "phase"),
    [
        (TrainConfig(iterations=650), 650, 100, 0),  # the same budget
        (TrainConfig(iterations=650, curriculum="none"), 20, 10, -1),  # no phases
        (TrainConfig(iterations=650, curriculum="c2"), 20, 10, -1),
        (TrainConfig(iterations=650), 1000, 650, 4),  # a finished run extended stays in its last phase
        (TrainConfig(iterations=650), 10, 100, 0),  # below the completed count: train() refuses it, by its rule
    ],
)
def test_nothing_to_refuse(cfg, iterations, done, phase):
    assert c1_rebudget_change(cfg, iterations, done, phase) is None


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory, fourway_set) -> Path:
    """A curriculum-1 run planned for 650 iterations and stopped after 2, in phase 0: a real 2-iteration
    run whose config.json says 650 and whose checkpoint state says phase 0, as a 650-iteration run's
    checkpoint after 2 iterations does (state.json holds the hashes of the other files, not its own)."""
    out = tmp_path_factory.mktemp("runs")
    r = junction("train", "--scenarios", fourway_set, "--curriculum", "c1", "--iterations", 2, "--out", out,
                 "--name", "r", "--checkpoint-every", 1, *TINY)  # fmt: skip
    assert r.returncode == 0, r.stderr
    run = out / "r"
    cfg = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**cfg, "iterations": 650}, indent=2) + "\n")
    state_file = run / "checkpoint" / "state.json"
    state = json.loads(state_file.read_text())
    assert state["iteration"] == 2
    write_signed_state(state_file, {**state, "phase": 0})
    (run / "COMPLETE").unlink()
    return run


def _snapshot(run: Path) -> dict[str, tuple[bytes, int]]:
    return {
        str(p.relative_to(run)): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(run.rglob("*")) if p.is_file()
    }


@pytest.mark.slow
def test_a_trial_resume_is_refused_and_changes_nothing(stopped_run, tmp_path):
    run = Path(shutil.copytree(stopped_run, tmp_path / "r"))
    before = _snapshot(run)
    r = junction("train", "--resume", run, "--iterations", 20, "--no-progress")
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"junction train: error: {run}: --iterations 20 moves curriculum 1's phase boundaries")
    assert "130, 260, 390, 520 of the run's 650" in line and "4, 8, 12, 16 of 20" in line
    # c1_ramp 40 by default: under 20 iterations, iteration 3 is inside the ramp before phase 1
    assert "iteration 3 would train in phase 0 (ramp share 0.95) instead of phase 0" in line
    assert line.endswith("add --rebudget to train on that schedule")
    after = _snapshot(run)
    del after["command.txt"], before["command.txt"]  # the command log records the attempt
    assert after == before and not (run / "COMPLETE").exists()


@pytest.mark.slow
def test_rebudget_trains_on_the_new_schedule(stopped_run, tmp_path):
    run = Path(shutil.copytree(stopped_run, tmp_path / "r"))
    r = junction("train", "--resume", run, "--iterations", 6, "--rebudget", "--no-progress")
    assert r.returncode == 0, r.stderr
    phases = [int(x["phase"]) for x in progress_rows(run)]
    shares = TrainConfig().c1_phase_shares
    assert phases[2:] == [c1_phase(i, 6, shares) for i in range(2, 6)]
    assert json.loads((run / "config.json").read_text())["iterations"] == 6 and (run / "COMPLETE").exists()


def test_rebudget_without_resume_is_refused(fourway_set, tmp_path):
    r = junction("train", "--scenarios", fourway_set, "--rebudget", "--out", tmp_path, *TINY)
    assert r.returncode == 2 and "--rebudget applies to --resume" in r.stderr
    assert not any(tmp_path.iterdir())
