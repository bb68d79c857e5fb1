"""The ``junction`` dispatcher handles :class:`JunctionError` once (one line, exit 2) and nothing
else: a ValueError from deep inside training keeps its traceback and a non-2 exit code. The
training test runs real SUMO and PPO in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from cli_helpers import ROOT

from sumo_net.errors import EXIT_USAGE, JunctionError, UsageError
from train.cli import main


def test_project_errors_derive_from_one_base_and_keep_their_old_base():
    from env.playback.display import ReplayError
    from env.playback.recording import EpisodeFormatError
    from env.targets.traffic import SimulationAlreadyRunning
    from generate.paths import OutputPathError
    from generate.scenario import ScenarioError
    from generate.writer import OutputExistsError
    from sumo_net.layout import LayoutError
    from train.checkpoint import CheckpointError
    from train.config import ConfigError
    from train.export import AgentError
    from train.overrides import OverrideError
    from train.plot import PlotInputError
    from train.reproduce import ReproduceError

    for cls, old in (
        (EpisodeFormatError, ValueError),
        (ReplayError, RuntimeError),
        (ScenarioError, ValueError),
        (SimulationAlreadyRunning, RuntimeError),
        (OutputPathError, ValueError),
        (OutputExistsError, FileExistsError),
        (LayoutError, ValueError),
        (CheckpointError, ValueError),
        (ConfigError, ValueError),
        (AgentError, ValueError),
        (OverrideError, ValueError),
        (PlotInputError, ValueError),
        (ReproduceError, ValueError),
        (UsageError, ValueError),
    ):
        assert issubclass(cls, JunctionError) and issubclass(cls, old), cls


def test_a_junction_error_inside_a_command_is_one_line_and_exit_2(tmp_path, capsys):
    missing = tmp_path / "nowhere"
    assert main(["info", str(missing)]) == EXIT_USAGE == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("junction info: error: not a scenario set: ")
    assert str(missing / "manifest.json") in err and "Traceback" not in err


def test_a_usage_error_of_a_command_is_one_line_and_exit_2(capsys):
    assert main(["plot", "--out", "x.png"]) == 2
    assert capsys.readouterr().err == "junction plot: error: give run directories and/or --eval reports\n"


def test_an_unexpected_error_is_not_caught(monkeypatch):
    import generate.cli

    def broken(args):
        raise ValueError("a bug, not a usage error")

    monkeypatch.setattr(generate.cli, "load_scenario_set", broken)
    with pytest.raises(ValueError, match="a bug"):
        main(["info", "anything"])


@pytest.mark.slow
def test_a_value_error_deep_inside_training_keeps_its_traceback(tmp_path):
    """PPO's update raises a plain ValueError after the first rollout: the run must not print as a
    usage error (exit 2), it must show the traceback and exit 1."""
    from generate.sampling import default_settings
    from generate.writer import generate_set

    scenarios = generate_set(default_settings("four-way", count=4, seed=0), tmp_path / "set")
    script = textwrap.dedent(f"""
        import sys
        from stable_baselines3 import PPO
        def train(self):
            raise ValueError("deep inside the update")
        PPO.train = train
        from train.cli import main
        sys.exit(main(["train", "--scenarios", {str(scenarios)!r}, "--curriculum", "none", "--iterations", "2",
                       "--envs", "2", "--n-steps", "8", "--batch-size", "16", "--out", {str(tmp_path / "runs")!r},
                       "--name", "r", "--no-progress"]))
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    r = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300, check=False
    )
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert "Traceback (most recent call last)" in r.stderr and "ValueError: deep inside the update" in r.stderr
    assert "junction train: error:" not in r.stderr
    assert (Path(tmp_path) / "runs" / "r" / "checkpoint").is_dir()  # iteration 0's checkpoint: resumable
