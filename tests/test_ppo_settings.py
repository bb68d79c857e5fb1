"""Pure unit tests (no SUMO: a fake fixed-observation env stands in, and says so) of how
``train.run.build_model`` turns the PPO settings into SB3's model: the L2 penalty and the
learning-rate schedule, and that both survive the checkpoint's save and load."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sumo_net.config_io import from_dict
from train.config import TrainConfig
from train.run import build_model


class _FakeEnv(gym.Env):
    """A fake: a constant observation and zero reward, only to give PPO its spaces."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(3, np.float32), {}

    def step(self, action):
        return np.zeros(3, np.float32), 0.0, False, False, {}


def _model(ppo: dict):
    cfg = from_dict(TrainConfig, {"ppo": {"n_envs": 1, "n_steps": 8, "hidden_layers": 1, "hidden_units": 4, **ppo}})
    return build_model(cfg, DummyVecEnv([_FakeEnv]))


def test_the_defaults_leave_sb3s_optimizer_and_a_constant_learning_rate():
    model = _model({})
    group = model.policy.optimizer.param_groups[0]
    assert group["weight_decay"] == 0 and group["eps"] == 1e-5
    assert model.lr_schedule(1.0) == model.lr_schedule(0.3) == pytest.approx(5e-4)


def test_weight_decay_reaches_adam_beside_sb3s_eps_and_survives_save_and_load(tmp_path):
    from stable_baselines3 import PPO

    model = _model({"weight_decay": 1e-4})
    group = model.policy.optimizer.param_groups[0]
    assert group["weight_decay"] == pytest.approx(1e-4) and group["eps"] == 1e-5
    model.save(tmp_path / "model.zip")
    loaded = PPO.load(tmp_path / "model.zip", env=DummyVecEnv([_FakeEnv]), device="cpu")
    assert loaded.policy.optimizer.param_groups[0]["weight_decay"] == pytest.approx(1e-4)


def test_the_linear_schedule_falls_from_the_learning_rate_to_zero_and_survives_save_and_load(tmp_path):
    from stable_baselines3 import PPO

    model = _model({"lr_schedule": "linear", "learning_rate": 1e-3})
    assert [model.lr_schedule(f) for f in (1.0, 0.5, 0.0)] == pytest.approx([1e-3, 5e-4, 0.0])
    model.save(tmp_path / "model.zip")
    loaded = PPO.load(tmp_path / "model.zip", env=DummyVecEnv([_FakeEnv]), device="cpu")
    assert loaded.lr_schedule(0.25) == pytest.approx(2.5e-4)
