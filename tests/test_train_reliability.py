"""``junction train`` reliability: bad values refused before any work, resume semantics, corrupt
checkpoints named, TensorBoard equal to progress.csv, the progress bar over whole iterations, and
the torch thread switch between rollout and update (real SUMO, tiny budgets)."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
from pathlib import Path

import pytest
from cli_helpers import junction
from cli_helpers import progress_rows as rows
from run_helpers import write_signed_state

from train.config import ConfigError, TrainConfig, c1_phase
from train.progress import DIRECTION_FIELDS

TINY = ["--envs", "2", "--n-steps", "16", "--batch-size", "32"]
SPI = 32  # samples per iteration of TINY


def tb_steps(run: Path, tag: str = "progress/update_s") -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    return [e.step for e in acc.Scalars(tag)] if tag in acc.Tags()["scalars"] else []


def assert_tb_matches_csv(run: Path) -> None:
    table = rows(run)
    assert [int(r["iteration"]) for r in table] == list(range(1, len(table) + 1))
    assert tb_steps(run) == [int(r["timesteps"]) for r in table]
    assert tb_steps(run, "train/value_loss") == [int(r["timesteps"]) for r in table]


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory) -> Path:
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return generate_set(default_settings("four-way", count=8, seed=0), tmp_path_factory.mktemp("set") / "s")


@pytest.fixture(scope="module")
def done_run(tmp_path_factory, tiny_set) -> tuple[Path, subprocess.CompletedProcess]:
    """A finished 4-iteration curriculum-1 run, trained with the progress bar on. Copy before changing."""
    out = tmp_path_factory.mktemp("runs")
    r = junction(
        "train",
        "--scenarios",
        str(tiny_set),
        "--curriculum",
        "c1",
        "--iterations",
        "4",
        "--checkpoint-every",
        "1",
        "--out",
        str(out),
        "--name",
        "a",
        *TINY,
    )
    assert r.returncode == 0, r.stderr
    return out / "a", r


def copy_run(done_run, tmp_path: Path) -> Path:
    return Path(shutil.copytree(done_run[0], tmp_path / "run"))


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--envs", "0"], "--envs: must be >= 1, got 0"),
        (["--envs", "-2"], "--envs: must be >= 1, got -2"),
        (["--n-steps", "0"], "--n-steps: must be >= 1, got 0"),
        (["--threads", "-1"], "--threads: must be >= 1, got -1"),
        (["--threads", "0"], "--threads: must be >= 1, got 0"),
        (["--checkpoint-every", "0"], "--checkpoint-every: must be >= 1, got 0"),
        (["--iterations", "0"], "--iterations: must be >= 1, got 0"),
        (["--seed", "-1"], "--seed: must be >= 0, got -1"),
        (["--envs", "x"], "expected a whole number, got 'x'"),
        (["--envs", "2", "--n-steps", "16", "--batch-size", "24"], "batch_size 24 must divide the 32 samples"),
        (["--vec", "workers", "--workers", "3", "--envs", "4"], "4 envs do not split evenly over 3 workers"),
        (["--name", "a/b"], "a run name is one directory name"),
    ],
)
def test_bad_values_get_one_line_before_any_work(flags, message, tmp_path, monkeypatch, capsys):
    from train.cli import main

    monkeypatch.chdir(tmp_path)  # without --scenarios, train would generate scenarios/four-way here
    try:
        code = main(["train", "--out", str(tmp_path / "runs"), *flags])
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert message in err[-1] and "Traceback" not in "\n".join(err)
    assert not (tmp_path / "scenarios").exists() and not (tmp_path / "runs").exists()


def test_out_in_the_way_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    from train.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("x")
    for out, message in (
        (tmp_path / "file", "is a file, not a directory"),
        (tmp_path / "file" / "runs", "is a file, not a directory"),
    ):
        assert main(["train", "--out", str(out), "--iterations", "1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0] and str(tmp_path / "file") in err[0]
    assert not (tmp_path / "scenarios").exists()


@pytest.mark.slow
def test_progress_bar_counts_whole_iterations(done_run):
    err = done_run[1].stderr
    assert "4/4 [" in err and ("it/s" in err or "s/it" in err)  # one tick per rollout + update
    assert "step/s" not in err


@pytest.mark.slow
def test_run_logs_agree(done_run):
    run = done_run[0]
    assert_tb_matches_csv(run)
    table = rows(run)
    assert [int(r["timesteps"]) for r in table] == [SPI * i for i in range(1, 5)]
    assert all(r["value_loss"] not in ("", "nan") for r in table)
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    assert (state["iteration"], state["timesteps"]) == (4, 4 * SPI)
    assert set(state["files"]) == {
        "policy.safetensors",
        "optimizer.safetensors",
        "normalizer.safetensors",
        "resume.safetensors",
    }


@pytest.mark.slow
def test_resume_below_the_completed_count_is_refused_and_changes_nothing(done_run, tmp_path):
    run = copy_run(done_run, tmp_path)
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file() and p.name != "command.txt"}
    r = junction("train", "--resume", str(run), "--iterations", "3", "--no-progress")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == (
        f"junction train: error: {run} has completed 4 iterations; --iterations 3 is below that (pass 4 or more)"
    )
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file() and p.name != "command.txt"} == before


@pytest.mark.parametrize(
    "damage, named",
    [
        ("truncate normalizer.safetensors", "normalizer.safetensors"),
        ("truncate state.json", "state.json"),
        ("flip policy.safetensors", "policy.safetensors"),
        ("delete optimizer.safetensors", "optimizer.safetensors"),
    ],
)
@pytest.mark.slow
def test_corrupt_checkpoint_is_named_and_config_untouched(damage, named, done_run, tmp_path):
    run = copy_run(done_run, tmp_path)
    action, name = damage.split()
    path = run / "checkpoint" / name
    data = path.read_bytes()
    if action == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif action == "flip":
        path.write_bytes(
            data[: len(data) // 2] + bytes(b ^ 0xFF for b in data[len(data) // 2 :][:64]) + data[len(data) // 2 + 64 :]
        )
    else:
        path.unlink()
    config = (run / "config.json").read_bytes()
    r = junction("train", "--resume", str(run), "--iterations", "6", "--no-progress")
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("junction train: error: ") and str(run / "checkpoint" / named) in err[0]
    assert (run / "config.json").read_bytes() == config and (run / "COMPLETE").exists()


@pytest.mark.slow
def test_extension_keeps_the_phase_and_drops_complete(done_run, tmp_path):
    run = copy_run(done_run, tmp_path)
    last_phase = int(rows(run)[-1]["phase"])
    r = junction("train", "--resume", str(run), "--iterations", "7", "--rebudget", "--no-progress")
    assert r.returncode == 0, r.stderr
    table = rows(run)
    phases = [int(x["phase"]) for x in table]
    assert phases == sorted(phases) and min(phases[4:]) == last_phase  # never back (c1_phase(4, 7) is 2)
    assert json.loads((run / "config.json").read_text())["iterations"] == 7
    assert (run / "COMPLETE").read_text() == "7 iterations\n"
    assert_tb_matches_csv(run)


def direction_rates(row: dict) -> list[float]:
    return [float(row[f]) for f in DIRECTION_FIELDS if row[f] != ""]


@pytest.mark.slow
def test_train_success_per_direction_is_logged_and_an_old_log_resumes(tiny_set, tmp_path):
    # every iteration with an ended episode has a rate for its directions, and the overall rate
    # (a mean over the directions' episodes) lies between the directions' rates; 128 steps an env
    # and iteration, so that episodes end in most (done_run's 16 are often too few to end one)
    run = tmp_path / "long" / "d"
    proc = junction("train", "--scenarios", str(tiny_set), "--curriculum", "c1", "--iterations", "3",
                    "--out", str(run.parent), "--name", run.name,
                    "--envs", "2", "--n-steps", "128", "--batch-size", "64", "--no-progress")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    ended = [r for r in rows(run) if int(r["episodes"]) > 0]
    assert len(ended) >= 2
    for r in ended:
        rates = direction_rates(r)
        assert rates and all(0 <= x <= 1 for x in rates)
        assert min(rates) - 1e-4 <= float(r["success_rate"]) <= max(rates) + 1e-4
    # a progress.csv of an older release (no direction columns) resumes: its rows keep empty ones,
    # the new rows have their rates
    old = [{k: v for k, v in r.items() if k not in DIRECTION_FIELDS} for r in rows(run)]
    with (run / "progress.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(old[0]))
        w.writeheader()
        w.writerows(old)
    proc = junction("train", "--resume", str(run), "--iterations", "6", "--rebudget", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    table = rows(run)
    assert [direction_rates(x) for x in table[:3]] == [[]] * 3
    assert [{k: v for k, v in x.items() if k in old[0]} for x in table[:3]] == old
    new_ended = [x for x in table[3:] if int(x["episodes"]) > 0]
    assert len(table) == 6 and len(new_ended) >= 2 and all(direction_rates(x) for x in new_ended)
    assert_tb_matches_csv(run)


@pytest.mark.slow
def test_failure_sampler_averages_continue_on_resume(tmp_path):
    """``oversample_failures``: the sampler's per-scenario averages are in the checkpoint and a resume
    continues from them (a foreign state is refused, naming state.json)."""
    from generate.sampling import default_settings
    from generate.writer import generate_set

    sset = generate_set(default_settings("four-way", count=30, seed=0), tmp_path / "s30")
    proc = junction("train", "--scenarios", sset, "--curriculum", "none", "--iterations", "1", "--out", tmp_path,
                    "--name", "f", "--set", "oversample_failures=0.5", "--envs", "2", "--n-steps", "128",
                    "--batch-size", "64", "--no-progress")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    state_file = tmp_path / "f" / "checkpoint" / "state.json"
    state = json.loads(state_file.read_text())
    ids = state["sampler"]["ids"]
    assert len(ids) == 21 and len(state["sampler"]["failure"]) == 21  # the train split's 21 scenarios
    # mark every average 0.25: after one more iteration those of scenarios it did not draw are still 0.25
    state["sampler"]["failure"] = [0.25] * 21
    write_signed_state(state_file, state)
    proc = junction("train", "--resume", tmp_path / "f", "--iterations", "2", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    after = json.loads(state_file.read_text())["sampler"]
    assert after["ids"] == ids and after["failure"].count(0.25) >= 10 and set(after["failure"]) != {0.25}
    after["ids"] = ids[:-1]
    write_signed_state(state_file, {**json.loads(state_file.read_text()), "sampler": after})
    proc = junction("train", "--resume", tmp_path / "f", "--iterations", "3", "--no-progress")
    assert proc.returncode == 2 and str(state_file) in proc.stderr and "not for this run's 21 scenarios" in proc.stderr


def test_c1_phase_floor_never_goes_back():
    shares = TrainConfig().c1_phase_shares
    assert c1_phase(10, 30, shares) == 1  # what a plain recomputation would give after 10 of 30
    assert [c1_phase(i, 30, shares, floor=4) for i in range(10, 30)] == [4] * 20
    mid = [c1_phase(i, 30, shares, floor=c1_phase(4, 10, shares)) for i in range(4, 30)]
    assert mid == sorted(mid) and mid[0] == 2 and mid[-1] == 4


def test_config_load_names_the_file(tmp_path):
    path = tmp_path / "config.json"
    for text, message in (
        ('{"iterations": 5', "malformed JSON"),
        ("[1]", "expected a JSON object"),
        ('{"ppo": {"n_envs": 0}}', "ppo.n_envs must be a whole number >= 1"),
        ('{"checkpoint_every": 0}', "checkpoint_every must be a whole number >= 1"),
        ('{"ppo": 3}', "ppo must be a JSON object"),
        ('{"bogus": 1}', "unknown config key"),
    ):
        path.write_text(text)
        with pytest.raises(ConfigError, match=message) as info:
            TrainConfig.load(path)
        assert str(path) in str(info.value)


def test_rollout_runs_on_one_thread_and_the_update_on_the_configured_count(tmp_path):
    import torch

    from train.callbacks import TrainingMonitor

    before = torch.get_num_threads()
    cfg = TrainConfig(curriculum="none", iterations=2)
    monitor = TrainingMonitor(tmp_path, cfg, 0, progress=False, update_threads=2, rollout_threads=1)
    # no model: the iteration-boundary capture (of a model's envs and random states) is not what this tests
    monitor.model, monitor._capture = None, lambda model: {}
    try:
        monitor._on_rollout_start()
        assert torch.get_num_threads() == 1
        monitor._on_rollout_end()
        assert torch.get_num_threads() == 2
    finally:
        monitor.close()
        torch.set_num_threads(before)
