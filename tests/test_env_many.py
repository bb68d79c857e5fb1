"""Several JunctionEnvs in one process (real SUMO fills the bank): interleaved envs, Gymnasium's
SyncVectorEnv and SB3's DummyVecEnv, which libsumo's one simulation per process forbade."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from env.adapters.junction_env import JunctionEnv
from env.adapters.registration import register_envs

register_envs()


class _Runner:
    """Steps one env through ``actions`` one call at a time, resetting after each end, and keeps
    every step's (obs, reward, terminated, outcome)."""

    def __init__(self, env, seed: int, actions: np.ndarray):
        self.env, self.actions, self.k = env, actions, 0
        self.trace = [env.reset(seed=seed)[0].copy()]

    def tick(self) -> bool:
        if self.k == len(self.actions):
            return False
        obs, rew, term, trunc, info = self.env.step(self.actions[self.k])
        self.trace.append((obs.copy(), rew, term, info.get("outcome")))
        if term or trunc:
            self.trace.append(self.env.reset()[0].copy())
        self.k += 1
        return True

    def run(self) -> list:
        while self.tick():
            pass
        return self.trace


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, tuple):
            np.testing.assert_array_equal(x[0], y[0])
            assert x[1:] == y[1:]
        else:
            np.testing.assert_array_equal(x, y)


def test_two_envs_stepping_interleaved_equal_each_alone(fourway_set, tjunction_set, closing):
    rng = np.random.default_rng(3)
    actions = np.clip(rng.normal(scale=0.5, size=(2, 250, 3)), -1, 1).astype(np.float32)
    a = closing(gym.make("junction/FourWay-v0", scenarios=fourway_set, curriculum="c2"))
    b = closing(gym.make("junction/TJunction-v0", scenarios=tjunction_set, curriculum="c2"))
    ra, rb = _Runner(a, 1, actions[0]), _Runner(b, 2, actions[1])
    while ra.tick() | rb.tick():
        pass
    a.close()
    b.close()
    alone_a = closing(JunctionEnv(fourway_set, layout="four-way", curriculum="c2"))
    alone_b = closing(JunctionEnv(tjunction_set, layout="t-junction", curriculum="c2", targets="live"))
    _same(ra.trace, _Runner(alone_a, 1, actions[0]).run())
    _same(rb.trace, _Runner(alone_b, 2, actions[1]).run())  # and equal to live SUMO
    assert sum(1 for x in ra.trace if isinstance(x, tuple) and x[2]) >= 2  # episodes ended and restarted


def test_gymnasium_sync_vector_env_of_three(fourway_set):
    envs = gym.vector.SyncVectorEnv([lambda: gym.make("junction/FourWay-v0", scenarios=fourway_set) for _ in range(3)])
    try:
        obs, infos = envs.reset(seed=[0, 1, 2])
        assert obs.shape == (3, 129) and len(set(infos["scenario"].tolist())) >= 2
        singles = [JunctionEnv(fourway_set) for _ in range(3)]
        for e, env in enumerate(singles):
            np.testing.assert_array_equal(env.reset(seed=e)[0], obs[e])
        for _ in range(40):
            a = np.full((3, 2), [0.0, 0.5], np.float32)
            obs, rew, term, _, _ = envs.step(a)
            assert obs.shape == (3, 129) and rew.shape == (3,) and np.isfinite(obs).all()
            for e, env in enumerate(singles):
                o, r, *_ = env.step(a[e])
                np.testing.assert_array_equal(o, obs[e])
                assert np.float64(r) == rew[e]
            if term.any():
                break
        for env in singles:
            env.close()
    finally:
        envs.close()


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_sb3_dummy_vec_env_with_two_envs(fourway_set):
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from env.task.config import EnvConfig
    from train.envs import make_vec_env

    venv = make_vec_env(fourway_set, 2, "c1", EnvConfig(), vec="dummy")
    assert isinstance(venv, DummyVecEnv) and venv.num_envs == 2
    try:
        venv.seed(5)
        obs = venv.reset()
        assert obs.shape == (2, 129)
        venv.env_method("set_phase", 3)
        for _ in range(50):
            obs, rew, *_ = venv.step(np.zeros((2, 2), np.float32))
            assert obs.shape == (2, 129) and rew.shape == (2,)
        check_env(JunctionEnv(fourway_set))
    finally:
        venv.close()
