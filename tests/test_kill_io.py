"""kill -9 of ``junction generate`` and of ``junction eval --record`` (report and episode writing)
at seeded points: what is on disk afterwards is the previous complete state or the new complete
state, never a half-written one, and the next command works (subprocesses, real SUMO).

The kill points are points of progress, not of time: the test waits until the child has written
k routes files (generate) or k episode files (eval), k drawn from a seeded generator, or until
the last stage (the manifest, the report) is being written, then sends SIGKILL.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from env.playback.recording import PARTIAL, load_episode
from generate.scenario import MANIFEST, load_scenario_set
from train.report_io import read_report

pytestmark = pytest.mark.slow  # end to end: subprocess commands, training, kills

ROOT = Path(__file__).resolve().parents[1]


def spawn(*args) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "train.cli", *map(str, args)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env
    )


def run(*args) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "train.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )


def kill_when(proc: subprocess.Popen, reached, timeout: float = 120.0) -> bool:
    """SIGKILL ``proc`` as soon as ``reached()`` holds; False if it finished first."""
    end = time.monotonic() + timeout  # a guard against a hang, not part of what is tested
    while proc.poll() is None:
        if reached():
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            return True
        if time.monotonic() > end:
            proc.kill()
            pytest.fail("the child neither reached the kill point nor finished")
        time.sleep(0.001)
    return False


def snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _routes_written(parent: Path, name: str, k: int):
    def reached() -> bool:
        for tmp in parent.glob(f".{name}.partial-*"):
            routes = tmp / "routes"
            if k == -1 and (tmp / MANIFEST).exists():
                return True
            try:  # the writer renames the partial directory into place at any moment
                if k >= 0 and routes.is_dir() and sum(1 for _ in routes.iterdir()) >= k:
                    return True
            except FileNotFoundError:
                continue
        return False

    return reached


def test_kill_generate_keeps_the_previous_or_the_new_set(tmp_path):
    rng = np.random.default_rng(20261216)
    out = tmp_path / "set"
    assert run("generate", "--count", 20, "--seed", 1, "--out", out).returncode == 0
    previous = snapshot(out)
    kills = 0
    points = [*rng.integers(0, 150, size=5).tolist(), -1]  # k routes files written; -1: the manifest
    for i, k in enumerate(points):
        seed = 100 + i
        proc = spawn("generate", "--count", 150, "--seed", seed, "--out", out, "--force")
        killed = kill_when(proc, _routes_written(tmp_path, "set", k))
        kills += killed
        now = snapshot(out)
        if now != previous:  # the new set, complete
            sset = load_scenario_set(out)
            assert len(sset.scenarios) == 150 and sset.settings["seed"] == seed, (k, killed)
            previous = now
    assert kills >= 4, "the kill points were not reached: the test tested nothing"
    proc = run("generate", "--count", 30, "--seed", 7, "--out", out, "--force")  # the next command works
    assert proc.returncode == 0, proc.stderr
    assert len(load_scenario_set(out).scenarios) == 30
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]  # the killed runs' temporaries are gone


def test_interrupted_swap_is_recovered(tmp_path):
    """Where no atomic exchange exists, a kill between the two renames leaves the previous set at
    ``.NAME.old-PID``: the next run puts it back before deciding anything."""
    from generate.sampling import default_settings
    from generate.writer import OutputExistsError, generate_set

    out = generate_set(default_settings("t-junction", count=4, seed=0), tmp_path / "set")
    before = snapshot(out)
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True, check=True
    )
    os.replace(out, tmp_path / f".set.old-{int(dead.stdout)}")
    with pytest.raises(OutputExistsError, match="--force"):  # the restored set is not silently replaced
        generate_set(default_settings("t-junction", count=5, seed=1), out)
    assert snapshot(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["set"]


@pytest.fixture(scope="module")
def small_set(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("kill-eval") / "set"
    assert run("generate", "--count", 40, "--seed", 2, "--out", out).returncode == 0
    return out


def test_kill_eval_keeps_the_previous_report_and_whole_episodes(tmp_path, small_set):
    rng = np.random.default_rng(7)
    report, record = tmp_path / "report.json", tmp_path / "episodes"
    assert run("eval", "--policy", "ttc", "--scenarios", small_set, "--limit", 2, "--out", report).returncode == 0
    previous = report.read_bytes()
    n = 6
    points = [*rng.integers(0, n, size=2).tolist(), n]  # k episode files written; n: the report is next
    kills = 0
    for k in points:
        before = {p.name for p in record.glob("*.npz")} if record.exists() else set()
        proc = spawn(
            "eval", "--policy", "ttc", "--scenarios", small_set, "--limit", n, "--record", record, "--out", report
        )
        kills += kill_when(
            proc, lambda b=before, k=k: record.is_dir() and len({p.name for p in record.glob("*.npz")} - b) >= k
        )
        now = report.read_bytes()
        if now != previous:  # the new report, complete
            rep = read_report(report)  # the summary and its rows, checked against each other
            assert rep["episodes"] == n and rep["complete"] is False and len(rep["results"]) == n
            previous = now
        for p in record.glob("*.npz"):  # every episode file that looks complete is
            assert load_episode(p).steps > 0
    assert kills >= 2, "the kill points were not reached: the test tested nothing"
    proc = run("eval", "--policy", "ttc", "--scenarios", small_set, "--limit", 3, "--record", record, "--out", report)
    assert proc.returncode == 0, proc.stderr  # the next command works, and cleans the killed writers' temporaries
    assert json.loads(report.read_text())["episodes"] == 3
    assert not list(record.glob(f"{PARTIAL}*"))
    episode = sorted(record.glob("*.npz"))[-1]
    proc = run("replay", episode, "--no-gui", "--fcd", tmp_path / "ep.xml")
    assert proc.returncode == 0, proc.stderr
