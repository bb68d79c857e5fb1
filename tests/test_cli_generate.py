"""``junction generate`` and ``junction info`` end to end, each in a subprocess."""

from __future__ import annotations

import collections
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from generate.scenario import MANIFEST, load_scenario_set

pytestmark = pytest.mark.slow  # end to end: subprocess commands, training, kills

JUNCTION = Path(sys.executable).parent / "junction"  # the console script of this environment


def junction(*args, cwd: Path | None = None, script: bool = False, timeout: float = 120.0):
    cmd = [str(JUNCTION)] if script else [sys.executable, "-m", "train.cli"]
    return subprocess.run(
        [*cmd, *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        check=False,
    )


@pytest.fixture(scope="module")
def cli_set(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "fw"
    proc = junction("generate", "--count", 50, "--seed", 3, "--out", out, script=True)
    assert proc.returncode == 0, proc.stderr
    assert f"wrote 50 scenarios (35 train / 15 test) to {out}" in proc.stdout
    return out


def test_generate_writes_a_loadable_set(cli_set):
    sset = load_scenario_set(cli_set)
    assert len(sset.scenarios) == 50 and sset.settings["seed"] == 3 and sset.layout.kind == "four-way"
    assert not [p for p in cli_set.parent.iterdir() if p.name != "fw"]  # no temporary left beside it


def test_generate_is_reproducible(cli_set, tmp_path):
    proc = junction("generate", "--count", 50, "--seed", 3, "--out", tmp_path / "again")
    assert proc.returncode == 0, proc.stderr
    for f in (MANIFEST, "routes/fw-00049.rou.xml", "net.net.xml"):
        assert (tmp_path / "again" / f).read_bytes() == (cli_set / f).read_bytes()


def test_info_summarises_the_set(cli_set):
    proc = junction("info", cli_set)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert f"{cli_set}: four-way, 50 scenarios, seed 3" in out
    sset = load_scenario_set(cli_set)
    for split in ("train", "test"):
        scs = sset.split(split)
        block = out.split(f"  {split}: ")[1].split("\n  t")[0]
        assert block.startswith(f"{len(scs)} scenarios")
        goals = collections.Counter(s.goal.direction for s in scs)
        assert "goal directions: " + ", ".join(f"{k} {v}" for k, v in sorted(goals.items())) in block
        assert f"targets per scenario: 3: {len(scs)}" in block
        lo, hi = map(float, re.search(r"target speeds: ([\d.]+) \.\. ([\d.]+) m/s", block).groups())
        speeds = [t.depart_speed for s in scs for t in s.targets]
        assert (lo, hi) == (round(min(speeds), 2), round(max(speeds), 2)) and 5.0 <= lo <= hi <= 10.0
        assert re.search(r"ego start \(arc length on its lane\): [\d.]+ \.\. [\d.]+ m", block)


def test_info_into_a_closed_pipe_stops_quietly(cli_set):
    """``junction info DIR | head -1``: no BrokenPipeError traceback when the reader has gone."""
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first line: every write fails with EPIPE
    try:
        proc = subprocess.run(
            [str(JUNCTION), "info", str(cli_set)], stdout=write, stderr=subprocess.PIPE, timeout=60, check=False
        )
    finally:
        os.close(write)
    assert b"Traceback" not in proc.stderr and b"BrokenPipe" not in proc.stderr, proc.stderr.decode()
    assert proc.returncode == 141


def test_info_on_t_junction_with_target_range(tmp_path):
    out = tmp_path / "tj"
    proc = junction("generate", "--layout", "t-junction", "--count", 40, "--targets", "1-5", "--out", out)
    assert proc.returncode == 0, proc.stderr
    info = junction("info", out, script=True)
    assert info.returncode == 0, info.stderr
    assert "t-junction, 40 scenarios" in info.stdout
    assert "straight" not in info.stdout  # the ego's arm of the T has no straight exit
    counts = re.findall(r"targets per scenario: (.*)", info.stdout)
    assert len(counts) == 2 and all(set(re.findall(r"(\d): \d+", c)) <= set("12345") for c in counts)


def test_info_on_a_non_set_fails_cleanly(tmp_path):
    proc = junction("info", tmp_path)
    assert proc.returncode == 2
    assert "junction info: error:" in proc.stderr and MANIFEST in proc.stderr
    assert "Traceback" not in proc.stderr


def test_non_empty_output_needs_force(cli_set, tmp_path):
    out = tmp_path / "set"
    assert junction("generate", "--count", 5, "--out", out).returncode == 0
    before = (out / MANIFEST).read_bytes()
    (out / "stray.txt").write_text("keep me unless --force")
    proc = junction("generate", "--count", 8, "--seed", 4, "--out", out)
    assert proc.returncode == 2
    assert f"junction generate: error: {out} exists and is not empty; pass --force" in proc.stderr
    assert (out / MANIFEST).read_bytes() == before and (out / "stray.txt").exists()
    proc = junction("generate", "--count", 8, "--seed", 4, "--out", out, "--force")
    assert proc.returncode == 0, proc.stderr
    sset = load_scenario_set(out)
    assert len(sset.scenarios) == 8 and sset.settings["seed"] == 4
    assert not (out / "stray.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--targets", "4-9"], "targets must satisfy 0 <= MIN <= MAX <= 5, got 4-9"),
        (["--targets", "3-1"], "targets must satisfy"),
        (["--targets", "6"], "targets must satisfy"),
        (["--targets", "x"], "argument --targets: expected MIN-MAX (e.g. 1-5), got 'x'"),
        (["--targets", "1-"], "argument --targets: expected MIN-MAX"),
        (["--count", "0"], "count must be >= 1"),
        (["--test-fraction", "1.5"], "test fraction must be in [0, 1]"),
        (["--layout", "roundabout"], "invalid choice"),
    ],
)
def test_bad_arguments_are_rejected(args, message, tmp_path):
    out = tmp_path / "set"
    proc = junction("generate", *args, "--out", out)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_default_output_directory(tmp_path):
    proc = junction("generate", "--layout", "t-junction", "--count", 5, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert len(load_scenario_set(tmp_path / "scenarios" / "t-junction").scenarios) == 5


def _start_long_run(out: Path) -> subprocess.Popen:
    """A generate run too long to finish, waited for until it is writing its partial set."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "train.cli", "generate", "--count", "200000", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a shell may start background jobs with SIGINT ignored: give the run a terminal's Ctrl-C
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 120.0  # a hang guard, not a timing
    while not list(out.parent.glob(f".{out.name}.partial-*")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run never started writing"
        time.sleep(0.05)
    time.sleep(1.0)
    assert proc.poll() is None, "200000 scenarios should take longer than a second"
    return proc


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_interrupted_run_leaves_no_complete_looking_set(sig, tmp_path):
    out = tmp_path / "big"
    proc = _start_long_run(out)
    try:
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not out.exists() and not (out / MANIFEST).exists()
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "interrupted" in stderr
        assert list(tmp_path.iterdir()) == []  # the partial directory is cleaned up too
    else:
        assert proc.returncode == -signal.SIGKILL
        # what a killed run leaves is hidden and has no manifest
        left = list(tmp_path.iterdir())
        assert left and all(p.name.startswith(".big.partial-") and not (p / MANIFEST).exists() for p in left)
        # the next run removes it, and keeps the temporary of a run that is still alive
        alive = tmp_path / f".big.partial-{os.getpid()}-x"
        alive.mkdir()
        proc = junction("generate", "--count", 5, "--out", out)
        assert proc.returncode == 0, proc.stderr
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["big", alive.name])


def test_killed_forced_run_keeps_the_previous_set(cli_set, tmp_path):
    out = tmp_path / "big"
    assert junction("generate", "--count", 5, "--out", out).returncode == 0
    before = (out / MANIFEST).read_bytes()
    proc = subprocess.Popen(
        [sys.executable, "-m", "train.cli", "generate", "--count", "200000", "--out", str(out), "--force"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120.0  # a hang guard, not a timing
        while not list(tmp_path.glob(".big.partial-*")):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(0.5)
        proc.kill()
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert (out / MANIFEST).read_bytes() == before
    assert len(load_scenario_set(out).scenarios) == 5


def test_full_default_four_way_set(tmp_path):
    """The paper's 2000 four-way scenarios through the installed script (its speed is measured by
    benchmarks/bench_generate.py, not here)."""
    out = tmp_path / "x"
    proc = junction("generate", "--layout", "four-way", "--count", 2000, "--out", out, "--force", script=True)
    assert proc.returncode == 0, proc.stderr
    assert "wrote 2000 scenarios (1400 train / 600 test)" in proc.stdout
    assert len(list((out / "routes").iterdir())) == 2000
