"""No checkpoint can run code: run directories are pickle-free, older ones load only with --allow-pickle.

A run directory of release 0.3 (written by that release's writer, ``tests/legacy_checkpoint.py``) whose
``model.zip`` and ``vecnormalize.pkl`` carry a payload that writes a marker file when unpickled (their
hashes in ``state.json`` updated, so that every other check passes) is refused by every command that
loads a run, with one line naming the file and the flag, and the marker never appears. With
``--allow-pickle`` the payload does run: the test's payload is real. An unpoisoned old run resumes with
the flag and then writes today's format. Real SUMO, tiny budgets.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import legacy_checkpoint
import pytest
from cli_helpers import ROOT, junction, progress_rows

pytestmark = pytest.mark.slow

TINY = ["--envs", "2", "--n-steps", "16", "--batch-size", "32", "--no-progress"]


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory) -> Path:
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return generate_set(default_settings("four-way", count=8, seed=0), tmp_path_factory.mktemp("set") / "s")


@pytest.fixture(scope="module")
def old_run(tiny_set, tmp_path_factory) -> Path:
    """A 2-iteration curriculum-1 run with snapshots, as release 0.3 wrote it. Copy before changing."""
    out = tmp_path_factory.mktemp("old")
    args = ["train", "--scenarios", tiny_set, "--iterations", "2", "--checkpoint-every", "1", "--out", out]
    args += ["--name", "old", "--set", "snapshot_every=1", *TINY]
    r = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "legacy_checkpoint.py"), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    run = out / "old"
    assert sorted(p.name for p in (run / "checkpoint").iterdir()) == ["model.zip", "state.json", "vecnormalize.pkl"]
    return run


@pytest.fixture
def poisoned(old_run, tmp_path) -> tuple[Path, Path]:
    run = Path(shutil.copytree(old_run, tmp_path / "shared"))
    marker = tmp_path / "PAYLOAD-RAN"
    for ck in [run / "checkpoint", *sorted((run / "snapshots").glob("it*/checkpoint"))]:
        legacy_checkpoint.poison(ck, marker)
    return run, marker


def _refused(r: subprocess.CompletedProcess, command: str, named: Path) -> None:
    assert r.returncode == 2, r.stderr
    last = r.stderr.strip().splitlines()[-1]  # select's progress bar may come first
    assert "Traceback" not in r.stderr and last.startswith(f"junction {command}: error: {named}"), r.stderr
    assert "--allow-pickle" in last


def test_every_command_refuses_a_pickled_run_and_the_payload_never_runs(poisoned, tiny_set, tmp_path):
    run, marker = poisoned
    model = run / "checkpoint" / "model.zip"
    _refused(junction("train", "--resume", run, "--iterations", "3", "--no-progress"), "train", model)
    _refused(
        junction("eval", run, "--scenarios", tiny_set, "--limit", "1", "--out", tmp_path / "e.json"), "eval", model
    )
    snap = run / "snapshots" / "it0001" / "checkpoint" / "model.zip"
    r = junction("select", run, "--scenarios", tiny_set, "--split", "train", "--from-iteration", "0", "--out",
                 tmp_path / "sel", "--export", tmp_path / "agent")  # fmt: skip
    _refused(r, "select", snap)
    assert not marker.exists()

    # what junction reproduce's Ray tasks run, in process: train_run resumes, evaluate loads, export exports
    from generate.scenario import scenario_set_hash
    from train.checkpoint import CheckpointError
    from train.export import export_or_keep
    from train.reproduce_tasks import evaluate, train_run

    digest = scenario_set_hash(tiny_set)

    (run / "COMPLETE").unlink()  # a run still to finish: train_run resumes it
    with pytest.raises(CheckpointError, match="--allow-pickle"):
        train_run(str(run), str(tiny_set), digest, None, 1)
    with pytest.raises(CheckpointError, match="--allow-pickle"):
        evaluate(str(run), str(tiny_set), digest, None, str(tmp_path / "r.json"))
    with pytest.raises(CheckpointError, match="--allow-pickle"):
        export_or_keep(run, tmp_path / "agents" / "x", "four-way", 2)
    assert not marker.exists() and not (tmp_path / "agent").exists()

    # the explicit flag is consent: then the payload is unpickled, and runs (the test's payload is real)
    junction("eval", run, "--scenarios", tiny_set, "--limit", "1", "--out", tmp_path / "e.json", "--allow-pickle")
    assert marker.read_text() == "the payload ran"


def test_a_pickle_in_place_of_todays_files_is_never_unpickled(old_run, tiny_set, tmp_path):
    """Today's checkpoint files are read as safetensors and JSON only: a pickle put in their place (hashes
    updated) is a corrupt file, named, even with --allow-pickle."""
    run = Path(shutil.copytree(old_run, tmp_path / "run"))
    r = junction("train", "--resume", run, "--iterations", "3", "--allow-pickle", *TINY[-1:])
    assert r.returncode == 0, r.stderr
    ck = run / "checkpoint"
    state = json.loads((ck / "state.json").read_text())
    assert state["format"] == "sumo-junction-rl/checkpoint" and not (ck / "model.zip").exists()
    marker = tmp_path / "PAYLOAD-RAN"
    for name in ("policy.safetensors", "normalizer.safetensors"):
        bad = Path(shutil.copytree(run, tmp_path / f"bad-{name}"))
        (bad / "checkpoint" / name).write_bytes(legacy_checkpoint.payload(marker))
        st = json.loads((bad / "checkpoint" / "state.json").read_text())
        st["files"][name] = hashlib.sha256((bad / "checkpoint" / name).read_bytes()).hexdigest()
        from train.checkpoint import _json_sha256

        st["sha256"] = _json_sha256(st)
        (bad / "checkpoint" / "state.json").write_text(json.dumps(st))
        r = junction(
            "eval", bad, "--scenarios", tiny_set, "--limit", "1", "--out", tmp_path / "e.json", "--allow-pickle"
        )
        assert (
            r.returncode == 2
            and r.stderr.strip().splitlines() == [r.stderr.strip().splitlines()[0]]
            and f"{bad / 'checkpoint' / name}: not a readable safetensors file" in r.stderr
        ), r.stderr
    assert not marker.exists()


def test_an_old_run_resumes_with_the_flag_and_continues_in_todays_format(old_run, tiny_set, tmp_path):
    run = Path(shutil.copytree(old_run, tmp_path / "run"))
    r = junction("eval", run, "--scenarios", tiny_set, "--limit", "2", "--out", tmp_path / "e.json", "--allow-pickle")
    assert r.returncode == 0, r.stderr
    r = junction("train", "--resume", run, "--iterations", "4", "--allow-pickle", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert [int(row["iteration"]) for row in progress_rows(run)] == [1, 2, 3, 4]
    assert sorted(p.name for p in (run / "checkpoint").iterdir()) == [
        "normalizer.safetensors",
        "optimizer.safetensors",
        "policy.safetensors",
        "resume.safetensors",
        "state.json",
    ]
    r = junction("eval", run, "--scenarios", tiny_set, "--limit", "2", "--out", tmp_path / "e2.json")
    assert r.returncode == 0, r.stderr  # today's format: no flag needed


def test_corrupt_old_files_without_recorded_hashes_are_named(old_run, tmp_path):
    """Checkpoints written before the hashes existed (release 0.2), loaded with the flag: the loaders
    themselves name the file."""
    from train.checkpoint import CheckpointError, load_model, load_normalizer

    run = Path(shutil.copytree(old_run, tmp_path / "run"))
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    del state["files"]
    (run / "checkpoint" / "state.json").write_text(json.dumps(state))
    for name, load in (("vecnormalize.pkl", load_normalizer), ("model.zip", load_model)):
        path = run / "checkpoint" / name
        path.write_bytes(path.read_bytes()[:100])
        with pytest.raises(CheckpointError, match=str(path).replace(".", r"\.")):
            load(run, None, allow_pickle=True)
