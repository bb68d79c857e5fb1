"""Training, evaluation and plotting: every CLI command in a subprocess with a tiny budget, resume
after SIGTERM, the curriculum-1 schedule, and the TTC driver against random actions (real SUMO)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_helpers import junction
from cli_helpers import progress_rows as rows

from train.config import TrainConfig, c1_phase
from train.report_io import read_report, rows_path

TINY = ["--envs", "2", "--n-steps", "32", "--batch-size", "32", "--no-progress"]


@pytest.fixture(scope="module")
def c2_run(tmp_path_factory, fourway_set) -> Path:
    out = tmp_path_factory.mktemp("runs")
    r = junction(
        "train",
        "--scenarios",
        str(fourway_set),
        "--curriculum",
        "c2",
        "--iterations",
        "2",
        "--out",
        str(out),
        "--name",
        "c2",
        *TINY,
    )
    assert r.returncode == 0, r.stderr
    return out / "c2"


def test_c1_schedule_equal_shares():
    shares = TrainConfig().c1_phase_shares
    phases = [c1_phase(i, 650, shares) for i in range(650)]
    assert phases[0] == 0 and phases[-1] == 4
    assert [phases.count(p) for p in range(5)] == [130] * 5
    assert phases == sorted(phases)


@pytest.mark.slow
def test_train_writes_a_complete_run_directory(c2_run: Path):
    for name in (
        "config.json",
        "command.txt",
        "progress.csv",
        "COMPLETE",
        "checkpoint/policy.safetensors",
        "checkpoint/optimizer.safetensors",
        "checkpoint/normalizer.safetensors",
        "checkpoint/state.json",
    ):
        assert (c2_run / name).exists(), name
    assert any((c2_run / "tb").rglob("events.out.tfevents.*"))
    cfg = json.loads((c2_run / "config.json").read_text())
    assert cfg["curriculum"] == "c2" and cfg["ppo"]["n_envs"] == 2 and cfg["iterations"] == 2
    assert "--curriculum c2" in (c2_run / "command.txt").read_text()
    table = rows(c2_run)
    assert [int(r["iteration"]) for r in table] == [1, 2]
    assert [int(r["timesteps"]) for r in table] == [64, 128]
    assert all(r["mean_pred"] != "" for r in table)  # curriculum 2 reports its pred
    assert float(table[0]["rollout_s"]) > 0 and float(table[0]["update_s"]) > 0


@pytest.mark.slow
def test_resume_after_sigterm_continues_without_gaps(tmp_path, fourway_set):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    args = [
        sys.executable,
        "-m",
        "train.cli",
        "train",
        "--scenarios",
        str(fourway_set),
        "--curriculum",
        "c1",
        "--iterations",
        "40",
        "--checkpoint-every",
        "1",
        "--out",
        str(tmp_path),
        "--name",
        "r",
        *TINY,
    ]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    run = tmp_path / "r"
    deadline = time.monotonic() + 240  # a hang guard, not a timing
    while time.monotonic() < deadline and proc.poll() is None:
        if (run / "progress.csv").exists() and len(rows(run)) >= 3:
            break
        time.sleep(0.5)
    assert proc.poll() is None, proc.stderr.read()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "--resume" in err
    assert not (run / "COMPLETE").exists()
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    done = state["iteration"]
    assert done >= 3 and state["timesteps"] == done * 64
    assert [int(r["iteration"]) for r in rows(run)] == list(range(1, done + 1))

    # resume with a smaller total so that the test stays short (--iterations changes the budget)
    r = junction("train", "--resume", str(run), "--seed", "3")
    assert r.returncode == 2 and "--seed" in r.stderr  # the run's config.json decides
    r = junction("train", "--resume", str(run), "--iterations", str(done + 2), "--no-progress")
    assert r.returncode == 2 and "--rebudget" in r.stderr  # it moves curriculum 1's phase boundaries
    r = junction("train", "--resume", str(run), "--iterations", str(done + 2), "--rebudget", "--no-progress")
    assert r.returncode == 0, r.stderr
    table = rows(run)
    assert [int(x["iteration"]) for x in table] == list(range(1, done + 3))
    assert [int(x["timesteps"]) for x in table] == [64 * i for i in range(1, done + 3)]
    # curriculum-1 phases never go back, and the resumed rows carry on the schedule
    phases = [int(x["phase"]) for x in table]
    assert phases == sorted(phases)
    assert (run / "COMPLETE").exists()


@pytest.mark.slow
def test_train_refuses_bad_input(tmp_path, fourway_set):
    r = junction("train", "--scenarios", str(tmp_path / "nope"), "--iterations", "1", *TINY)
    assert r.returncode == 2 and "manifest.json" in r.stderr
    r = junction("train", "--scenarios", str(fourway_set), "--curriculum", "c3")
    assert r.returncode == 2 and "invalid choice" in r.stderr
    r = junction("train", "--resume", str(tmp_path), "--no-progress")
    assert r.returncode == 2 and "config.json" in r.stderr


@pytest.mark.slow
def test_eval_run_ttc_random_and_plot(tmp_path, c2_run, fourway_set):
    reports = {}
    for name, spec in (("run", [str(c2_run)]), ("ttc", ["--policy", "ttc"]), ("random", ["--policy", "random"])):
        out = tmp_path / f"{name}.json"
        workers = ["--workers", "2"] if name == "ttc" else []
        r = junction(
            "eval",
            *spec,
            "--scenarios",
            str(fourway_set),
            "--split",
            "test",
            "--limit",
            "6",
            "--out",
            str(out),
            *workers,
        )
        assert r.returncode == 0, r.stderr
        assert "success" in r.stdout
        assert "results" not in json.loads(out.read_text()) and rows_path(out).is_file()  # summary + rows
        reports[name] = read_report(out)
    for rep in reports.values():
        assert rep["episodes"] == 6 and sum(rep["outcomes"].values()) == 6
        assert rep["success_rate"] == rep["outcomes"]["goal"] / 6
        assert [x["scenario"] for x in rep["results"]] == sorted(x["scenario"] for x in rep["results"])
        by_goal = rep["by_goal"]  # per goal direction: the episodes and outcomes add up to the whole
        assert sum(g["episodes"] for g in by_goal.values()) == 6
        for o, count in rep["outcomes"].items():
            assert sum(g["outcomes"][o] for g in by_goal.values()) == count
        for g, sub in by_goal.items():
            assert sub["episodes"] == sum(x["goal"] == g for x in rep["results"])
    assert "pred" in reports["run"]  # curriculum 2: pred as a confidence score
    png = tmp_path / "fig.png"
    r = junction("plot", str(c2_run), "--eval", *(str(tmp_path / f"{n}.json") for n in reports), "--out", str(png))
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000
    r = junction("eval", "--scenarios", str(fourway_set))
    assert r.returncode == 2 and "RUN_DIR or --policy" in r.stderr


@pytest.mark.slow
def test_ttc_beats_random(fourway_set):
    """On a fixed set of test scenarios the TTC driver succeeds far more often than random actions."""
    from generate.scenario import load_scenario_set
    from train.evaluate import evaluate_chunk, summarize

    ids = [s.id for s in load_scenario_set(fourway_set).split("test")][:12]
    ttc = summarize(evaluate_chunk("ttc", str(fourway_set), ids))
    rnd = summarize(evaluate_chunk("random", str(fourway_set), ids, seed=0))
    assert ttc["success_rate"] >= 0.5
    assert ttc["success_rate"] > rnd["success_rate"] + 0.3
