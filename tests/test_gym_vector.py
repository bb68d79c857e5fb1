"""``gym.make_vec(..., vectorization_mode="vector_entry_point")``: a Gymnasium VectorEnv on the
engine, with NEXT_STEP autoreset, equal to SyncVectorEnv of JunctionEnvs (real SUMO fills the bank)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

from env.adapters.gym_vector import JunctionVectorEnv
from env.adapters.registration import register_envs

register_envs()


@pytest.mark.parametrize("curriculum", ["none", "c2"])
def test_make_vec_equals_sync_vector_env_of_junction_envs(fourway_set, curriculum):
    n, steps = 3, 300
    fast = gym.make_vec(
        "junction/FourWay-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        scenarios=fourway_set,
        curriculum=curriculum,
    )
    sync = gym.make_vec(
        "junction/FourWay-v0", num_envs=n, vectorization_mode="sync", scenarios=fourway_set, curriculum=curriculum
    )
    try:
        assert isinstance(fast, JunctionVectorEnv) and isinstance(fast, VectorEnv)
        assert fast.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert fast.single_observation_space == sync.single_observation_space
        assert fast.single_action_space == sync.single_action_space
        assert fast.action_space.shape == (n, 3 if curriculum == "c2" else 2)
        o1, i1 = fast.reset(seed=11)
        o2, i2 = sync.reset(seed=11)
        np.testing.assert_array_equal(o1, o2)
        assert i1["scenario"].tolist() == i2["scenario"].tolist()
        fast.action_space.seed(0)
        ends = restarts = 0
        prev_term = np.zeros(n, dtype=bool)
        for t in range(steps):
            a = fast.action_space.sample()
            r1 = fast.step(a)
            r2 = sync.step(a)
            # as env/adapters/vector.py documents: the batched KS1 step sums in another order than the one-env
            # path (float64 differs by ~1e-15), so rewards agree as float32, float64 terms to 1e-9
            for x, y, name in zip(r1[:4], r2[:4], ("obs", "reward", "terminated", "truncated"), strict=True):
                if name == "reward":
                    x, y = x.astype(np.float32), y.astype(np.float32)
                np.testing.assert_array_equal(x, y, err_msg=f"{name} at step {t}")
            assert sorted(r1[4]) == sorted(r2[4]), t
            for key in r1[4]:
                if r1[4][key].dtype == np.float64:
                    np.testing.assert_allclose(r1[4][key], r2[4][key], rtol=0, atol=1e-9, err_msg=f"{key} at {t}")
                else:
                    np.testing.assert_array_equal(r1[4][key], r2[4][key], err_msg=f"info {key} at step {t}")
            np.testing.assert_array_equal(r1[1][prev_term], 0.0)  # NEXT_STEP: the reset, reward 0
            assert not prev_term.any() or r1[4]["_scenario"][prev_term].all()
            ends += int(r1[2].sum())
            restarts += int(prev_term.sum())
            prev_term = r1[2]
        assert ends >= 2 and restarts >= 2  # NEXT_STEP resets happened
    finally:
        fast.close()
        sync.close()


def test_the_step_after_an_end_is_the_reset_with_reward_zero(fourway_set):
    venv = JunctionVectorEnv(fourway_set, 2)
    try:
        venv.reset(seed=0)
        full = np.array([[1.0, 1.0], [0.0, 0.0]], np.float32)  # env 0 steers off the road, env 1 waits
        for _ in range(200):
            obs, rew, term, trunc, info = venv.step(full)
            if term[0]:
                break
        assert term[0] and not trunc.any() and info["_outcome"][0]
        obs, rew, term, trunc, info = venv.step(full)  # the action of env 0 is ignored
        assert rew[0] == 0.0 and not term[0] and info["_scenario"][0] and not info["_advance_long"][0]
        assert obs[0, 0] == 0.0  # at rest: a first observation
        with pytest.raises(ValueError, match="NaN"):
            venv.step(np.full((2, 2), np.nan))
        obs, info = venv.reset(options={"reset_mask": np.array([False, True])})
        assert info["_scenario"].tolist() == [False, True]
        with pytest.raises(ValueError, match="reset_mask"):
            venv.reset(options={"reset_mask": [True, True]})
    finally:
        venv.close()
    with pytest.raises(RuntimeError, match="closed"):
        venv.step(np.zeros((2, 2)))
