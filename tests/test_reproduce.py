"""``junction reproduce`` end to end on a local Ray (tiny budget), its resume after SIGKILL of the
driver, the table against ``junction eval``, determinism, and the pure parts (overrides,
convergence, scenario-set hash, refusals)."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_helpers import junction

from generate.scenario import scenario_set_hash
from train.callbacks import CSV_FIELDS
from train.config import TrainConfig
from train.report_io import read_report
from train.reproduce_tasks import is_locked
from train.table import convergence

TINY_SET = ["--set", "ppo.n_envs=2", "--set", "ppo.n_steps=32", "--set", "ppo.batch_size=64"]
RUNS = ("four-way_none_seed0", "four-way_none_seed1", "four-way_c2_seed0", "four-way_c2_seed1")
#: progress.csv columns that do not measure wall time (SB3's losses included)
STABLE = tuple(f for f in CSV_FIELDS if f not in ("rollout_s", "update_s"))


def reproduce_args(scenarios: Path, out: Path, *extra: str) -> list[str]:
    return [
        "reproduce",
        "--layouts",
        "four-way",
        "--methods",
        "none,c2",
        "--seeds",
        "0,1",
        "--iterations",
        "2",
        "--scenarios",
        f"four-way={scenarios}",
        "--out",
        str(out),
        "--cpus",
        "1",
        "--progress-every",
        "2",
        *TINY_SET,
        *extra,
    ]


def stable_rows(run: Path) -> list[dict]:
    with (run / "progress.csv").open(newline="") as f:
        return [{k: r[k] for k in STABLE} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory, fourway_set) -> dict:
    """A reproduce killed with SIGKILL once its first run finished, then rerun to the end."""
    out = tmp_path_factory.mktemp("reproduce") / "out"
    cmd = [sys.executable, "-m", "train.cli", *reproduce_args(fourway_set, out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 400  # a hang guard, not a timing: the other xdist worker shares the cores
    first = None
    while time.monotonic() < deadline and proc.poll() is None and first is None:
        first = next((n for n in RUNS if (out / "runs" / n / "COMPLETE").exists()), None)
        time.sleep(0.05)
    assert first is not None and proc.poll() is None, proc.stderr.read() if proc.poll() is not None else "timeout"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    proc.stderr.close()
    while any(is_locked(out / "runs" / n) for n in RUNS if (out / "runs" / n).exists()):  # orphans die
        assert time.monotonic() < deadline, "a Ray worker outlived its killed driver"
        time.sleep(0.2)
    finished = {
        n: (out / "runs" / n / "progress.csv").read_bytes() for n in RUNS if (out / "runs" / n / "COMPLETE").exists()
    }
    mtimes = {n: (out / "runs" / n / "progress.csv").stat().st_mtime_ns for n in finished}
    rerun = junction(*reproduce_args(fourway_set, out, "--export", str(out / "agents")), timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    return {"out": out, "finished": finished, "mtimes": mtimes, "rerun": rerun, "scenarios": fourway_set}


@pytest.mark.slow
def test_rerun_after_sigkill_trains_only_what_is_missing(reproduced):
    out = reproduced["out"]
    assert reproduced["finished"]
    for name, data in reproduced["finished"].items():  # finished before the kill: not trained again
        assert (out / "runs" / name / "progress.csv").read_bytes() == data
        assert (out / "runs" / name / "progress.csv").stat().st_mtime_ns == reproduced["mtimes"][name]
    assert f"{4 - len(reproduced['finished'])} run(s) to train" in reproduced["rerun"].stdout
    for name in RUNS:
        assert [int(r["iteration"]) for r in stable_rows(out / "runs" / name)] == [1, 2]
        assert (out / "runs" / name / "COMPLETE").exists()
    again = junction(*reproduce_args(reproduced["scenarios"], out))  # all done: no Ray, nothing recomputed
    assert again.returncode == 0, again.stderr
    assert "nothing to do" in again.stdout


@pytest.mark.slow
def test_table_equals_junction_eval(reproduced, tmp_path):
    out = reproduced["out"]
    table = json.loads((out / "table.json").read_text())
    assert (out / "table.md").read_text().startswith("# Reproduction")
    assert {p.name for p in (out / "figures").iterdir()} == {"four-way-training.png", "four-way-success.png"}
    assert sorted(p.name for p in (out / "agents").iterdir()) == sorted(RUNS)
    assert table["overrides"] == {"ppo.n_envs": "2", "ppo.n_steps": "32", "ppo.batch_size": "64"}
    assert table["scenarios"]["four-way"]["sha256"] == scenario_set_hash(reproduced["scenarios"])
    rows = table["layouts"]["four-way"]
    # the paper's four-way numbers beside ours (its T-junction ones differ: 6 M / 8.25 M)
    assert (rows["c2"]["paper"], rows["c2"]["paper_convergence"]) == (93.83, "8.5 M")
    assert (rows["none"]["paper"], rows["none"]["paper_convergence"]) == (81.33, "9.25 M")
    name = "four-way_c2_seed1"
    r = junction(
        "eval", str(out / "runs" / name), "--scenarios", str(reproduced["scenarios"]), "--out", str(tmp_path / "e.json")
    )
    assert r.returncode == 0, r.stderr
    report = read_report(tmp_path / "e.json")
    seed = next(s for s in rows["c2"]["seeds"] if s["run"] == name)
    assert seed["success_rate"] == report["success_rate"]
    assert seed["by_goal"] == {g: v["success_rate"] for g, v in report["by_goal"].items()}
    assert (seed["time_outs"], seed["episodes"]) == (report["outcomes"]["time_out"], report["episodes"])
    md = (out / "table.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith(f"| {name} |"))
    assert row.startswith(f"| {name} | {100 * report['success_rate']:.2f} |")
    assert f"| {report['outcomes']['time_out']} of {report['episodes']} |" in row
    assert "Every direction at 80% or more: " in md
    own = read_report(out / "runs" / name / "eval-test.json")
    assert own["results"] == report["results"]  # episode for episode
    assert rows["c2"]["pred"]["mean"] == pytest.approx(
        sum(
            json.loads((out / "runs" / n / "eval-test.json").read_text())["pred"]["mean"]
            for n in ("four-way_c2_seed0", "four-way_c2_seed1")
        )
        / 2
    )
    ttc = json.loads((out / "baselines" / "four-way-ttc-test.json").read_text())
    assert rows["ttc"]["success"]["best"] == ttc["success_rate"] and ttc["episodes"] == report["episodes"]
    cfg = TrainConfig.load(out / "runs" / name / "config.json")
    assert (cfg.ppo.n_envs, cfg.ppo.n_steps, cfg.ppo.minibatch, cfg.curriculum, cfg.seed) == (2, 32, 64, "c2", 1)


@pytest.mark.slow
def test_a_reproduce_run_equals_junction_train_with_the_same_seed(reproduced, tmp_path):
    """Training is deterministic for a seed and thread count (reproduce uses --cpus-per-run 1)."""
    r = junction(
        "train",
        "--scenarios",
        str(reproduced["scenarios"]),
        "--curriculum",
        "none",
        "--seed",
        "1",
        "--iterations",
        "2",
        "--envs",
        "2",
        "--n-steps",
        "32",
        "--batch-size",
        "64",
        "--threads",
        "1",
        "--out",
        str(tmp_path),
        "--name",
        "plain",
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    assert stable_rows(tmp_path / "plain") == stable_rows(reproduced["out"] / "runs" / "four-way_none_seed1")


@pytest.mark.slow
def test_a_worker_killed_mid_run_is_retried_and_resumes_from_its_checkpoint(reproduced, tmp_path):
    """The retry resumes: rows up to the checkpoint equal the uninterrupted run's (rows after it differ,
    see the README: the checkpoint holds no running episodes, and SB3's load reseeds the RNGs from the
    run's seed instead of continuing their streams)."""
    out, run = tmp_path / "out", tmp_path / "out" / "runs" / "four-way_none_seed1"
    args = [
        "reproduce",
        "--layouts",
        "four-way",
        "--methods",
        "none",
        "--seeds",
        "1",
        "--iterations",
        "4",
        "--scenarios",
        f"four-way={reproduced['scenarios']}",
        "--out",
        str(out),
        "--cpus",
        "2",
        "--progress-every",
        "60",
        "--no-baselines",
        "--set",
        "checkpoint_every=2",
        *TINY_SET,
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "train.cli", *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    state, killed, deadline = run / "checkpoint" / "state.json", None, time.monotonic() + 400
    while killed is None and time.monotonic() < deadline and proc.poll() is None:
        if state.exists() and not (run / "COMPLETE").exists():
            killed = int((run / ".lock").read_text())
            checkpoint = json.loads(state.read_text())["iteration"]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.02)
    _, stderr = proc.communicate(timeout=600)
    assert killed is not None and proc.returncode == 0, stderr
    assert int((run / ".lock").read_text()) != killed  # another worker finished the run
    rows = stable_rows(run)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    plain = stable_rows(reproduced["out"] / "runs" / "four-way_none_seed1")  # curriculum none: no schedule
    assert rows[: min(checkpoint, 2)] == plain[:checkpoint]


@pytest.mark.slow
def test_refuses_another_scenario_set_or_config_in_the_same_dir(reproduced, tmp_path):
    other = tmp_path / "set"
    shutil.copytree(reproduced["scenarios"], other)
    route = sorted((other / "routes").iterdir())[0]
    os.chmod(route, 0o644)
    route.write_bytes(route.read_bytes() + b"\n")  # same scenarios, other bytes: another set
    r = junction(*reproduce_args(other, reproduced["out"]))
    assert r.returncode == 2 and "scenario set sha256" in r.stderr and "reproduce.json" in r.stderr
    r = junction(*reproduce_args(reproduced["scenarios"], reproduced["out"], "--set", "env.time_out=30"))
    assert r.returncode == 2 and "another run config" in r.stderr, r.stderr
    assert "it differs in env.time_out (stored 150.0, now 30.0)" in r.stderr, r.stderr  # names what differs
    assert "to continue it, --set env.time_out=150.0" in r.stderr, r.stderr  # and how to match it
    r = junction(*reproduce_args(reproduced["scenarios"], tmp_path / "o", "--set", "ppo.batch_size=big"))
    assert r.returncode == 2
    assert r.stderr.startswith("junction reproduce: error: --set ppo.batch_size=big: not a valid int"), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = junction(*reproduce_args(reproduced["scenarios"], tmp_path / "o", "--set", "seed=3"))
    assert r.returncode == 2 and r.stderr.strip() == "junction reproduce: error: --set seed: set by --seeds, not --set"
    assert len(r.stderr.strip().splitlines()) == 1


def test_every_run_row_names_the_weakest_direction_and_the_runs_below_the_floor():
    """Pure unit test of the table's per-run rows (a hand-made table dict, no SUMO)."""
    from train.table import render_markdown

    def seed(run, left, right, time_outs):
        return {
            "seed": 0, "run": run, "success_rate": (left + right) / 2, "by_goal": {"left": left, "right": right},
            "time_outs": time_outs, "episodes": 164, "convergence_iteration": 10, "convergence_timesteps": 163840,
        }  # fmt: skip

    seeds = [seed("t-junction_c2_seed0", 0.864, 0.843, 0), seed("t-junction_c2_seed1", 0.605, 0.0, 82)]
    entry = {"success": {"best": 0.85, "mean": 0.58, "sd": 0.39, "min": 0.3, "n": 2}, "by_goal": {}, "seeds": seeds}
    md = render_markdown(
        {"seeds": [0, 1], "convergence_definition": "x", "layouts": {"t-junction": {"c2": {**entry, "paper": 99.39}}}}
    )
    assert "| t-junction_c2_seed1 | 30.25 | 60.50 | 0.00 | right 0.00 | 82 of 164 | 10 / 0.16 |" in md
    assert "| t-junction_c2_seed0 | 85.35 | 86.40 | 84.30 | right 84.30 | 0 of 164 | 10 / 0.16 |" in md
    assert "Every direction at 80% or more: 1 of 2 runs; below it: t-junction_c2_seed1 (right 0.00)." in md


def test_convergence_is_the_first_iteration_that_stays_within_5_percent():
    reward = [-900.0, -300.0, 190.0, 230.0, 196.0, 200.0]  # final 200: band [190, 210]; 230 leaves it
    its = list(range(1, 7))
    assert convergence(its, [i * 10 for i in its], reward) == (5, 50)
    assert convergence(its, [i * 10 for i in its], [*reward[:3], 205.0, 196.0, 200.0]) == (3, 30)
    assert convergence([1, 2], [10, 20], [1.0, float("nan")]) == (None, None)


def test_scenario_set_hash_sees_every_file(fourway_set, tmp_path):
    copy = tmp_path / "set"
    shutil.copytree(fourway_set, copy)
    assert scenario_set_hash(copy) == scenario_set_hash(fourway_set)
    route = sorted((copy / "routes").iterdir())[-1]
    os.chmod(route, 0o644)
    route.write_bytes(route.read_bytes() + b"\n")
    assert scenario_set_hash(copy) != scenario_set_hash(fourway_set)


def test_progress_lines_and_eta_from_measured_iteration_times(tmp_path):
    import dataclasses

    from train.callbacks import CSV_FIELDS
    from train.reproduce_status import Run, status_lines
    from train.reproduce_tasks import run_lock

    def run(name: str, done: int, seconds: float, **success) -> Run:
        d = tmp_path / name
        d.mkdir()
        with (d / "progress.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CSV_FIELDS, restval="")
            w.writeheader()
            w.writerows(
                {"iteration": i, "rollout_s": seconds / 2, "update_s": seconds / 2, **success}
                for i in range(1, done + 1)
            )
        return Run("four-way", "c1", 0, dataclasses.replace(TrainConfig(), iterations=10), d)

    finished, waiting, running = run("finished", 10, 9.0), run("waiting", 4, 3.0), run("running", 2, 2.0)
    # a running run shows its recent train success, per goal direction where progress.csv has it
    lost = run("lost", 3, 2.0, success_rate=0.6, success_left=0.0, success_right=0.9)
    with run_lock(lost.run_dir):
        line = status_lines([lost], evaluating=set(), slots=1)[0]
    assert line.split()[1:] == (
        "running at iteration 3 of 10; train success 60 % (left 0, right 90) over the last 3 iterations".split()
    )
    (finished.run_dir / "COMPLETE").write_text("10 iterations\n")
    with run_lock(running.run_dir):
        lines = status_lines([finished, waiting, running], evaluating={"finished"}, slots=2)
    assert lines[0].split() == ["finished", "done,", "evaluating"]
    assert lines[1].split() == ["waiting", "waiting", "(4", "of", "10", "iterations", "done)"]
    assert lines[2].split() == ["running", "running", "at", "iteration", "2", "of", "10"]
    eta = (6 * 3.0 + 8 * 2.0) / 2  # remaining iterations x measured s per iteration, 2 runs at a time
    assert lines[3].split()[:2] == ["ETA:", f"0h00m{int(eta):02d}s"]
    wide = status_lines([finished, waiting, running], evaluating=set(), slots=8)  # 2 unfinished runs: 2 at a time
    assert wide[-1] == lines[3]
    broke = status_lines([finished, waiting], evaluating=set(), slots=2, failed={"waiting": "RuntimeError: boom"})
    assert broke[1].split() == ["waiting", "failed", "at", "iteration", "4", "of", "10:", "RuntimeError:", "boom"]
    assert broke[2] == "  ETA: 0h00m00s of training left (1 run(s) at a time)"  # a failed run is not waited for


def test_a_shipped_set_is_unpacked_once_per_node_and_checked(fourway_set, tmp_path, monkeypatch):
    from train.reproduce_tasks import materialise_set, pack_set

    monkeypatch.setenv("SUMO_JUNCTION_CACHE", str(tmp_path / "cache"))
    digest = scenario_set_hash(fourway_set)
    assert materialise_set(str(fourway_set), digest, None) == fourway_set  # on this node: used in place
    blob = pack_set(fourway_set)
    elsewhere = str(tmp_path / "not-on-this-node")
    local = materialise_set(elsewhere, digest, blob)
    assert local == tmp_path / "cache" / "reproduce-sets" / digest and scenario_set_hash(local) == digest
    assert materialise_set(elsewhere, digest, None) == local  # cached: no blob needed
    with pytest.raises(ValueError, match="does not match sha256"):
        materialise_set(elsewhere, "0" * 64, blob)
    with pytest.raises(FileNotFoundError, match="not on this node"):
        materialise_set(elsewhere, "1" * 64, None)


@pytest.mark.slow
def test_an_address_where_no_cluster_listens_is_one_line(fourway_set, tmp_path):
    import socket

    with socket.socket() as s:  # a port that was free a moment ago and has no listener
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = junction(*reproduce_args(fourway_set, tmp_path / "o", "--address", f"127.0.0.1:{port}"), timeout=60)
    assert r.returncode == 2
    assert (
        r.stderr.strip()
        .splitlines()[-1]
        .startswith(f"junction reproduce: error: cannot join the Ray cluster at 127.0.0.1:{port}: ")
    )
    assert "Traceback" not in r.stderr


@pytest.mark.slow
def test_table_only_tabulates_what_is_finished_and_names_the_rest(reproduced, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(reproduced["out"], out)
    full = json.loads((out / "table.json").read_text())["layouts"]["four-way"]
    (out / "runs" / "four-way_c2_seed1" / "eval-test.json").unlink()  # finished, not evaluated: not tabulated
    args = reproduce_args(reproduced["scenarios"], out, "--table-only")
    args[args.index("--seeds") + 1] = "0,1,2"  # seed 2 never trained
    r = junction(*args)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    for name in ("four-way_none_seed2", "four-way_c2_seed2"):  # planned, nothing trained
        assert not (out / "runs" / name / "progress.csv").exists() and not (out / "runs" / name / "checkpoint").exists()
    assert not (out / "runs" / "four-way_c2_seed1" / "eval-test.json").exists()  # nothing evaluated either
    table = json.loads((out / "table.json").read_text())
    assert sorted(table["pending"]) == ["four-way_c2_seed1", "four-way_c2_seed2", "four-way_none_seed2"]
    rows = table["layouts"]["four-way"]
    assert rows["none"]["success"] == {**full["none"]["success"]}  # both finished PPO seeds, as before
    assert [s["seed"] for s in rows["c2"]["seeds"]] == [0]
    assert rows["c2"]["seeds"][0] == next(s for s in full["c2"]["seeds"] if s["seed"] == 0)
    md = (out / "table.md").read_text()
    assert f"Not in this table yet (3): {', '.join(table['pending'])}." in md
    assert "(2 of 3 seeds)" in md and "(1 of 3 seeds)" in md


@pytest.mark.slow
def test_a_finished_run_without_its_checkpoint_stands_on_its_report_and_exported_agent(reproduced, tmp_path):
    """The issue's "remove the checkpoints once a run has finished; the exported agent stays"."""
    out = tmp_path / "out"
    shutil.copytree(reproduced["out"], out)
    name = "four-way_none_seed0"
    agent = out / "agents" / name / "agent.json"
    before = agent.read_bytes()
    shutil.rmtree(out / "runs" / name / "checkpoint")
    r = junction(*reproduce_args(reproduced["scenarios"], out, "--export", str(out / "agents")))
    assert r.returncode == 0, r.stderr
    assert "nothing to do" in r.stdout and "exported 3 agents" in r.stdout and "(1 kept: no checkpoint)" in r.stdout
    assert agent.read_bytes() == before  # the agent of the final policy is kept, not rewritten
    table = json.loads((out / "table.json").read_text())
    seed = next(s for s in table["layouts"]["four-way"]["none"]["seeds"] if s["run"] == name)
    assert seed["success_rate"] == read_report(out / "runs" / name / "eval-test.json")["success_rate"]
    r = junction(*reproduce_args(reproduced["scenarios"], out, "--export", str(tmp_path / "elsewhere")))
    assert r.returncode != 0 and f"{name} has no checkpoint to export" in r.stderr, r.stderr
    assert str(tmp_path / "elsewhere" / name / "agent.json") in r.stderr
    (out / "runs" / name / "eval-test.json").unlink()
    r = junction(*reproduce_args(reproduced["scenarios"], out))
    assert r.returncode != 0 and "finished (COMPLETE) but has neither its checkpoint" in r.stderr, r.stderr
    assert str(out / "runs" / name) in r.stderr


def test_a_record_of_another_config_names_the_set_that_continues_it(tmp_path):
    """Pure unit test of ``check_record`` (a hand-written record, no SUMO): the error names each
    differing field and the ``--set`` that matches the stored value; a field the record lacks
    because it was written before the field existed counts as its old value."""
    from train.config import TrainConfig
    from train.overrides import apply_overrides
    from train.reproduce import ReproduceError, check_record, config_hash

    stored = apply_overrides(TrainConfig(), {"env.waypoint_offsets": "1,5,10,15,25", "ppo.use_sde": "true"})
    config = stored.to_dict()
    del config["env"]["reward"]["moving"]  # written before the setting existed: read as 0.0
    record = {"scenario_hashes": {}, "config_hash": config_hash(stored), "overrides": {}, "config": config}
    (tmp_path / "reproduce.json").write_text(json.dumps(record))
    now = apply_overrides(TrainConfig(), {"env.reward.moving": "2.0"})
    with pytest.raises(ReproduceError) as err:
        check_record(tmp_path, {}, now, {"env.reward.moving": "2.0"})
    msg = str(err.value)
    assert "env.reward.moving (stored 0.0, now 2.0)" in msg and "env.waypoint_offsets (stored [1.0" in msg, msg
    assert "to continue it, --set env.reward.moving=0.0 --set env.waypoint_offsets=1.0,5.0,10.0,15.0,25.0" in msg, msg
    assert "--set ppo.use_sde=true" in msg and msg.endswith("(or use another --out)"), msg
    assert len(msg.splitlines()) == 1


def test_the_table_names_scenario_sets_below_the_working_directory_relative(tmp_path, monkeypatch):
    """A table committed from one clone must not name that clone's location (pure path logic)."""
    from train.reproduce import _shown

    monkeypatch.chdir(tmp_path)
    assert _shown(tmp_path.resolve() / "scenarios" / "four-way") == "scenarios/four-way"
    outside = tmp_path.resolve().parent / "elsewhere" / "t-junction"
    assert _shown(outside) == str(outside)
