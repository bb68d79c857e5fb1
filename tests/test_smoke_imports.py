"""Pure unit test (no SUMO): importing the packages starts nothing and registers the gym ids."""

import importlib
import sys


def test_import_registers_ids_without_starting_sumo():
    import gymnasium as gym

    importlib.import_module("env")
    assert "junction/FourWay-v0" in gym.registry
    assert "junction/TJunction-v0" in gym.registry
    from env.targets import traffic

    assert traffic._ACTIVE_LIBSUMO is None


def test_import_is_light():
    """The environment packages do not pull in torch, stable-baselines3 or ``train`` (fast subprocess
    start; imports flow sumo_net <- generate <- env <- train)."""
    import subprocess

    code = (
        "import sys, env.adapters.junction_env, env.playback.replay_cli, generate.cli; "
        "print(sorted({'torch', 'stable_baselines3', 'train'} & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
