"""Observation normalisation in which "no information" stays exactly 0.

An empty target slot or a dropped future state is written as zeros by the env (see
:mod:`env.task.observation`). SB3's ``VecNormalize`` would hand it to the network as
``(0 - mean) / std`` of the live values: for a target's speed (mean 10.4 m/s, std 3.4) that is
-3.05, a fake "fast target" reading, and one that drifts as the statistics change. Here:

- the statistics of each entry are updated only from the observations in which it is observed
  (:meth:`env.task.observation.ObservationLayout.observed`), each entry with its own count;
- an unobserved entry reaches the network as exactly 0, the value it has at its running mean.

Chosen over a presence flag per block because it keeps the paper's 129 inputs, and because 0
in normalised space is the input a dropped block must carry: the mean, i.e. "nothing known".
The same arithmetic serves evaluation (:func:`normalize_observation`).

With :meth:`MaskedVecNormalize.set_obs_noise` (``TrainConfig.obs_noise``), training observations get
Gaussian noise on their observed entries after normalisation; evaluation never does.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize

from env.task.observation import LAYOUT


class MaskedRunningMeanStd(RunningMeanStd):
    """Running mean and variance per entry, counting only observed entries."""

    def __init__(self, epsilon: float = 1e-4, shape: tuple[int, ...] = ()):
        super().__init__(epsilon, shape)
        self.count = np.full(shape, epsilon, np.float64)

    def copy(self) -> MaskedRunningMeanStd:
        new = MaskedRunningMeanStd(shape=self.mean.shape)
        new.mean, new.var, new.count = self.mean.copy(), self.var.copy(), np.array(self.count, dtype=np.float64)
        return new

    def update(self, arr: np.ndarray) -> None:
        arr = np.asarray(arr, dtype=np.float64)
        mask = LAYOUT.observed(arr)
        n = mask.sum(axis=0).astype(np.float64)
        has = n > 0
        safe = np.where(has, n, 1.0)
        batch_mean = np.where(mask, arr, 0.0).sum(axis=0) / safe
        batch_var = np.where(mask, (arr - batch_mean) ** 2, 0.0).sum(axis=0) / safe
        delta = batch_mean - self.mean
        tot = self.count + n
        new_mean = self.mean + delta * n / tot
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / tot
        self.mean = np.where(has, new_mean, self.mean)
        self.var = np.where(has, m2 / tot, self.var)
        self.count = tot


def normalize_observation(
    obs: np.ndarray, mean: np.ndarray, var: np.ndarray, clip: float, epsilon: float, noise: np.ndarray | None = None
) -> np.ndarray:
    """``clip((obs - mean) / sqrt(var + epsilon))`` (``+ noise`` if given) with unobserved entries
    exactly 0 (float32)."""
    z = np.clip((obs - mean) / np.sqrt(var + epsilon), -clip, clip)
    if noise is not None:
        z = z + noise
    return np.where(LAYOUT.observed(obs), z, 0.0).astype(np.float32)


class MaskedVecNormalize(VecNormalize):
    """``VecNormalize`` whose observation statistics and output follow :class:`MaskedRunningMeanStd`."""

    def __init__(self, venv, **kwargs):
        super().__init__(venv, **kwargs)
        if self.norm_obs:
            self.obs_rms = MaskedRunningMeanStd(shape=self.observation_space.shape)
        self.set_obs_noise(0.0)

    def set_obs_noise(self, sd: float, seed: int = 0) -> None:
        """Add N(0, sd) to every observed entry of the normalised observations while ``training``
        (not stored in the normaliser's pickle: the run sets it again on resume, from a fresh stream)."""
        if not 0.0 <= sd < float("inf"):
            raise ValueError(f"observation noise sd must be >= 0, got {sd}")
        self.obs_noise = float(sd)
        self._noise_rng = np.random.default_rng([seed, 0x0B5])

    def _normalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        noise = None
        if self.obs_noise > 0 and self.training:
            noise = self._noise_rng.normal(0.0, self.obs_noise, obs.shape)
        return normalize_observation(obs, obs_rms.mean, obs_rms.var, self.clip_obs, self.epsilon, noise)

    def __getstate__(self):
        state = super().__getstate__()
        del state["obs_noise"], state["_noise_rng"]
        return state

    def __setstate__(self, state) -> None:  # also a normaliser pickled before the noise existed
        super().__setstate__(state)
        self.set_obs_noise(0.0)
