"""The training noise of ``MaskedVecNormalize``: off for a new normaliser, its stream seeded by
``[seed, 0x0B5]``, and its bounds with their message (issue 36's mutation run)."""

from __future__ import annotations

import numpy as np
import pytest
from run_helpers import _BoxEnv
from stable_baselines3.common.vec_env import DummyVecEnv

from train.normalize import MaskedVecNormalize


def test_a_new_normaliser_adds_no_noise():
    venv = MaskedVecNormalize(DummyVecEnv([_BoxEnv]), norm_reward=False)
    assert venv.obs_noise == 0.0
    obs = np.ones((1, 129))
    assert np.array_equal(venv.normalize_obs(obs), venv.normalize_obs(obs))


def test_the_noise_stream_is_seeded_by_seed_and_0x0b5():
    venv = MaskedVecNormalize(DummyVecEnv([_BoxEnv]), norm_reward=False)
    venv.set_obs_noise(0.5, seed=7)
    assert venv.obs_noise == 0.5
    z = venv.normalize_obs(np.ones((1, 129)))  # mean 0, var 1: (1 - 0) / sqrt(1 + 1e-8), clipped at 10
    base = np.float32(1.0 / np.sqrt(1.0 + 1e-8))
    want = (base + np.random.default_rng([7, 0x0B5]).normal(0.0, 0.5, (1, 129))).astype(np.float32)
    assert np.allclose(z, want, rtol=0, atol=1e-6) and not np.allclose(z, base)


@pytest.mark.parametrize("sd", [-0.1, float("inf"), float("nan")])
def test_noise_outside_zero_to_infinity_is_refused(sd):
    venv = MaskedVecNormalize(DummyVecEnv([_BoxEnv]), norm_reward=False)
    with pytest.raises(ValueError) as exc:
        venv.set_obs_noise(sd)
    assert str(exc.value) == f"observation noise sd must be >= 0, got {sd}"
