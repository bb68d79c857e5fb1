"""Exported agents (``junction reproduce --export``): pickle-free, evaluated like the run itself,
and refused by name when tampered with or foreign (real SUMO)."""

from __future__ import annotations

import hashlib
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import junction

from train.export import AGENT_FILES, AgentError, ExportedPolicy, _meta_sha256, export_agent
from train.report_io import read_report

pytestmark = pytest.mark.slow  # end to end: subprocess commands, training, kills


@pytest.fixture(scope="module")
def run_and_agent(tmp_path_factory, fourway_set) -> tuple[Path, Path]:
    out = tmp_path_factory.mktemp("export")
    r = junction(
        "train",
        "--scenarios",
        str(fourway_set),
        "--curriculum",
        "c2",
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
        str(out),
        "--name",
        "run",
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    return out / "run", export_agent(out / "run", out / "agents" / "run")


def test_agent_holds_no_pickle_and_no_optimiser(run_and_agent):
    _, agent = run_and_agent
    assert sorted(p.name for p in agent.iterdir()) == sorted(AGENT_FILES)
    with np.load(agent / "weights.npz", allow_pickle=False) as z:  # raises on any object (pickled) array
        names = z.files
        assert all(z[k].dtype.kind == "f" for k in names)
    assert any(k.startswith("policy/mlp_extractor.policy_net") for k in names)
    assert "obs_rms/mean" in names and not any("optim" in k for k in names)
    with zipfile.ZipFile(agent / "weights.npz") as zf:  # npz members are .npy files, nothing else
        assert all(n.endswith(".npy") for n in zf.namelist())


def test_exported_agent_evaluates_episode_for_episode_like_the_run(run_and_agent, fourway_set, tmp_path):
    run, agent = run_and_agent
    reports = []
    for spec in (run, agent):
        r = junction("eval", str(spec), "--scenarios", str(fourway_set), "--out", str(tmp_path / f"{spec.name}.json"))
        assert r.returncode == 0, r.stderr
        reports.append(read_report(tmp_path / f"{spec.name}.json"))
    assert reports[0]["episodes"] > 0 and reports[0]["results"] == reports[1]["results"]
    assert reports[1]["curriculum"] == "c2" and reports[1]["iteration"] == 2


def _copy(agent: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "agent"
    shutil.copytree(agent, dest)
    return dest


def test_tampered_weights_are_refused_by_name(run_and_agent, tmp_path):
    agent = _copy(run_and_agent[1], tmp_path)
    data = bytearray((agent / "weights.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (agent / "weights.npz").write_bytes(bytes(data))
    with pytest.raises(AgentError, match=r"weights\.npz: sha256 does not match"):
        ExportedPolicy(agent)


def test_a_foreign_file_is_refused_by_name(run_and_agent, tmp_path, fourway_set):
    agent = _copy(run_and_agent[1], tmp_path)
    (agent / "vecnormalize.pkl").write_bytes(b"\x80\x04N.")
    r = junction("eval", str(agent), "--scenarios", str(fourway_set))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"junction eval: error: {agent / 'vecnormalize.pkl'}: unexpected file in "
        f"an agent directory (allowed: {', '.join(AGENT_FILES)})"
    ]


def test_an_object_array_is_refused_even_with_a_matching_hash(run_and_agent, tmp_path):
    """A shared agent whose author also fixed agent.json's hashes: np.load(allow_pickle=False) refuses it."""
    agent = _copy(run_and_agent[1], tmp_path)
    with np.load(agent / "weights.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["obs_rms/mean"] = np.array([object()], dtype=object)
    np.savez(agent / "weights.npz", **arrays)
    meta = json.loads((agent / "agent.json").read_text())
    meta["sha256"]["weights.npz"] = hashlib.sha256((agent / "weights.npz").read_bytes()).hexdigest()
    meta["self_sha256"] = _meta_sha256(meta)
    (agent / "agent.json").write_text(json.dumps(meta))
    with pytest.raises(AgentError, match=r"weights\.npz: not a plain numeric npz"):
        ExportedPolicy(agent)


def test_a_wrong_tensor_shape_is_refused(run_and_agent, tmp_path):
    agent = _copy(run_and_agent[1], tmp_path)
    cfg = json.loads((agent / "config.json").read_text())
    cfg["ppo"]["hidden_units"] = 32
    (agent / "config.json").write_text(json.dumps(cfg))
    meta = json.loads((agent / "agent.json").read_text())
    meta["sha256"]["config.json"] = hashlib.sha256((agent / "config.json").read_bytes()).hexdigest()
    meta["self_sha256"] = _meta_sha256(meta)
    (agent / "agent.json").write_text(json.dumps(meta))
    with pytest.raises(AgentError, match=r"weights\.npz: tensor .* has shape"):
        ExportedPolicy(agent)
