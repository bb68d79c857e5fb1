"""Helpers of the tests that need a run directory with a checkpoint but no training (not a test module)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np


class _BoxEnv(gym.Env):
    """A Gymnasium env of the junction's spaces (129 observations, 2 actions), never stepped."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (129,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(129, np.float32), {}

    def step(self, action):
        return np.zeros(129, np.float32), 0.0, False, False, {}


def untrained_run(run_dir: Path, seed: int) -> Path:
    """A run directory (``config.json`` + checkpoint) of an untrained PPO model with ``seed``'s weights."""
    import dataclasses

    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from train.checkpoint import save_checkpoint
    from train.config import TrainConfig
    from train.run import build_model

    torch.manual_seed(seed)
    venv = VecNormalize(DummyVecEnv([_BoxEnv]))
    venv.obs_rms.mean[:] = seed + 1.0  # the normalisers differ too
    # a tiny network, and the config says so: a format-2 checkpoint is loaded into the network of config.json
    base = TrainConfig()
    ppo = dataclasses.replace(base.ppo, n_envs=1, n_steps=8, hidden_layers=1, hidden_units=4)
    cfg = dataclasses.replace(base, seed=seed, ppo=ppo)
    model = build_model(cfg, venv)
    run_dir.mkdir(parents=True)
    cfg.save(run_dir / "config.json")
    save_checkpoint(run_dir, model, iteration=1, phase=0)
    return run_dir
