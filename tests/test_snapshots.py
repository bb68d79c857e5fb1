"""Snapshots (``--set snapshot_every=N``) and ``junction select`` (CommonRoad-RL's best_model on a split
the test never sees): real SUMO, tiny budgets; the choice rule and the refusals are pure unit tests."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_helpers import junction
from cli_helpers import progress_rows as rows

from train.config import ConfigError, TrainConfig
from train.select import choose

TINY = ["--envs", "2", "--n-steps", "16", "--batch-size", "32", "--no-progress", "--iterations", "4"]
TIMING = ("rollout_s", "update_s")


def learning(run: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows(run)]


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory) -> Path:
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return generate_set(default_settings("t-junction", count=10, seed=0), tmp_path_factory.mktemp("set") / "s")


@pytest.fixture(scope="module")
def runs(tmp_path_factory, tiny_set) -> tuple[Path, Path]:
    """The same 4-iteration run without and with a snapshot every 2 iterations."""
    out = tmp_path_factory.mktemp("runs")
    for name, extra in (("plain", []), ("snap", ["--set", "snapshot_every=2"])):
        r = junction("train", "--scenarios", tiny_set, "--curriculum", "none", "--out", out, "--name", name,
                     *TINY, *extra)  # fmt: skip
        assert r.returncode == 0, r.stderr
    return out / "plain", out / "snap"


@pytest.mark.slow
def test_snapshots_copy_the_checkpoint_and_leave_training_unchanged(runs):
    plain, snap = runs
    assert learning(plain) == learning(snap)  # same seed, same training: only files were copied
    assert not (plain / "snapshots").exists()
    assert sorted(p.name for p in (snap / "snapshots").iterdir()) == ["it0002", "it0004"]
    for it in (2, 4):
        state = json.loads((snap / "snapshots" / f"it{it:04d}" / "checkpoint" / "state.json").read_text())
        assert state["iteration"] == it and state["timesteps"] == it * 32
    final = (snap / "checkpoint" / "policy.safetensors").read_bytes()
    assert (snap / "snapshots" / "it0004" / "checkpoint" / "policy.safetensors").read_bytes() == final
    assert (snap / "snapshots" / "it0002" / "checkpoint" / "policy.safetensors").read_bytes() != final


@pytest.mark.slow
def test_select_evaluates_each_snapshot_reuses_reports_and_exports_the_choice(runs, tiny_set, tmp_path):
    snap = runs[1]
    out, agent = tmp_path / "sel", tmp_path / "agent"
    args = ("select", snap, "--scenarios", tiny_set, "--split", "train", "--from-iteration", "0", "--out", out)
    r = junction(*args, "--export", agent)
    assert r.returncode == 0, r.stderr
    result = json.loads((out / "select.json").read_text())
    assert [c["iteration"] for c in result["candidates"]] == [2, 4]
    for c in result["candidates"]:  # each candidate is its own junction eval report
        report = json.loads((out / c["report"]).read_text())
        assert report["iteration"] == c["iteration"] and report["success_rate"] == c["success_rate"]
        assert report["split"] == "train" and report["complete"]
    assert result["chosen"] == choose(result["candidates"])["iteration"]
    assert json.loads((agent / "agent.json").read_text())["iteration"] == result["chosen"]
    ev = junction("eval", agent, "--scenarios", tiny_set, "--split", "train", "--out", tmp_path / "e.json")
    assert ev.returncode == 0, ev.stderr
    chosen = next(c for c in result["candidates"] if c["iteration"] == result["chosen"])
    assert json.loads((tmp_path / "e.json").read_text())["success_rate"] == chosen["success_rate"]
    # a second call reuses the reports (none is rewritten) and makes the same choice
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("it*.json")}
    r = junction(*args)
    assert r.returncode == 0, r.stderr
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("it*.json")} == stamps
    assert json.loads((out / "select.json").read_text())["chosen"] == result["chosen"]


@pytest.mark.slow
def test_select_refuses_what_would_choose_on_seen_or_missing_snapshots(runs, tiny_set, tmp_path):
    plain, snap = runs
    r = junction("select", plain, "--scenarios", tiny_set, "--split", "train", "--out", tmp_path / "a")
    assert r.returncode == 2 and "has no snapshots" in r.stderr and str(plain) in r.stderr
    r = junction("select", snap, "--scenarios", tiny_set, "--split", "val", "--out", tmp_path / "b")
    assert r.returncode == 2 and "val included" in r.stderr
    r = junction("select", snap, "--scenarios", tiny_set, "--split", "test")
    assert r.returncode == 2 and "invalid choice: 'test'" in r.stderr
    r = junction("select", snap, "--scenarios", tiny_set, "--split", "train", "--from-iteration", "5")
    assert r.returncode == 2 and "no snapshot at or after iteration 5 (last: 4)" in r.stderr
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "notes.txt").write_text("mine")
    r = junction("select", snap, "--scenarios", tiny_set, "--split", "train", "--export", keep, "--out", tmp_path / "c")
    assert r.returncode == 2 and "not an agent (it would be replaced)" in r.stderr
    assert (keep / "notes.txt").read_text() == "mine"
    assert not any((tmp_path / name).exists() for name in ("a", "b", "c"))


def test_choose_takes_the_best_rate_and_the_later_of_ties():
    cands = [{"iteration": i, "success_rate": s} for i, s in ((10, 0.9), (20, 0.95), (30, 0.95), (40, 0.7))]
    assert choose(cands)["iteration"] == 30


def test_snapshot_every_is_a_whole_number_at_least_zero(tmp_path):
    assert TrainConfig().snapshot_every == 0
    path = tmp_path / "config.json"
    for bad, message in (("-1", " >= 0"), ("2.5", ", got 2.5"), ("true", ", got True")):  # range, then type
        path.write_text(f'{{"snapshot_every": {bad}}}')
        with pytest.raises(ConfigError, match=f"snapshot_every must be a whole number{message}"):
            TrainConfig.load(path)
