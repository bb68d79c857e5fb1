"""The training-curve figure with curves that tell the axes apart (issue 36's mutation run: the first
figure test had runs whose per-run and per-iteration means coincide): mean and band over the seeds per
iteration, the first run's steps, a method without progress rows skipped wherever it comes, and the
paper's mark drawn as a horizontal line."""

from __future__ import annotations

import csv

import matplotlib
import pytest

from train import table as tb

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.markers import MarkerStyle


def _run(path, rewards, step=10):
    path.mkdir(parents=True)
    with (path / "progress.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "timesteps", "mean_reward_10", "success_rate"])
        w.writerows([i, step * i, r, 0.1 * i] for i, r in enumerate(rewards, 1))
    return {"run_dir": str(path)}


def test_curves_are_per_iteration_over_seeds_and_a_method_without_rows_is_skipped(tmp_path, monkeypatch):
    saved = []
    monkeypatch.setattr(tb, "_save", lambda fig, path: saved.append(fig))
    runs = {
        "none": [_run(tmp_path / "empty", [])],  # first: skipped, the others still drawn
        "c1": [_run(tmp_path / "a", [0.0, 10.0, 99.0]), _run(tmp_path / "b", [2.0, 30.0], step=15)],
    }
    one = {"best": 0.5, "mean": 0.5, "sd": 0.0, "min": 0.5, "n": 1}
    tb.plot_layout("t", {"c1": {"success": one, "seeds": [], "paper": 50.0}}, runs, tmp_path)
    ax_r = saved[0].axes[0]
    (line,) = ax_r.lines
    assert list(line.get_xdata()) == [10, 20]  # the first run's steps, over the shortest curve
    assert list(line.get_ydata()) == [1.0, 20.0]  # per iteration: (0 + 2) / 2, (10 + 30) / 2
    xy = {tuple(v) for v in ax_r.collections[0].get_paths()[0].vertices}
    assert {(10, 0.0), (20, 10.0), (10, 2.0), (20, 30.0)} <= xy  # min and max per iteration
    (paper,) = saved[1].axes[0].collections[1:]
    bar = MarkerStyle("_")
    assert (paper.get_paths()[0].vertices == bar.get_path().transformed(bar.get_transform()).vertices).all()
    plt.close("all")


def test_the_noise_seed_defaults_to_0():
    import numpy as np
    from run_helpers import _BoxEnv
    from stable_baselines3.common.vec_env import DummyVecEnv

    from train.normalize import MaskedVecNormalize

    venv = MaskedVecNormalize(DummyVecEnv([_BoxEnv]), norm_reward=False)
    venv.set_obs_noise(0.5)
    z = venv.normalize_obs(np.ones((1, 129)))  # every entry observed: 1 / sqrt(1 + 1e-8) + noise
    noise = np.random.default_rng([0, 0x0B5]).normal(0.0, 0.5, (1, 129))
    assert np.allclose(z, 1.0 / np.sqrt(1.0 + 1e-8) + noise, rtol=0, atol=1e-6)


@pytest.fixture(autouse=True)
def _closed():
    yield
    plt.close("all")
