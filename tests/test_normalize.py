"""Pure unit tests (no SUMO) of the masked observation normaliser, the val/fit splits' arithmetic
and the ``--set`` overrides."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.running_mean_std import RunningMeanStd

from env.task.config import EnvConfig
from env.task.observation import LAYOUT
from train.config import PPOConfig, TrainConfig
from train.normalize import MaskedRunningMeanStd, normalize_observation
from train.overrides import apply_overrides, parse_overrides

NOW = LAYOUT.slices["targets_now"]
F1 = LAYOUT.slices["targets_future_1"]


def _batch(rng: np.random.Generator, n: int) -> np.ndarray:
    obs = rng.normal(3.0, 2.0, (n, LAYOUT.size))
    obs[:, NOW.start + 2 :: 4] = rng.uniform(5.0, 10.0, (n, 5 * 5))[:, :25]  # target speeds, every block
    return obs


def test_observed_marks_target_slots_whose_four_values_are_all_zero():
    obs = np.ones((2, LAYOUT.size))
    obs[0, NOW.start : NOW.start + 4] = 0.0  # slot 0 empty
    obs[1, F1] = 0.0  # future 1 dropped
    obs[1, NOW.start + 4 + 2] = 0.0  # a target at rest is still observed (x, y non-zero)
    m = LAYOUT.observed(obs)
    assert m.shape == obs.shape and m.dtype == bool
    assert not m[0, NOW.start : NOW.start + 4].any() and m[0, NOW.start + 4 :].all() and m[0, : NOW.start].all()
    assert not m[1, F1].any() and m[1, NOW].all() and m[1, F1.stop :].all()
    obs[0, : NOW.start] = 0.0  # ego, path, goal and road entries always count, even at zero
    assert LAYOUT.observed(obs)[0, : NOW.start].all()


def test_dropped_blocks_reach_the_network_as_exact_zero_and_do_not_move_the_statistics():
    rng = np.random.default_rng(0)
    full = _batch(rng, 4000)
    dropped = full.copy()
    dropped[::2, F1] = 0.0  # future 1 dropped in half the rows
    rms, plain = MaskedRunningMeanStd(shape=(LAYOUT.size,)), RunningMeanStd(shape=(LAYOUT.size,))
    for chunk in np.array_split(dropped, 7):
        rms.update(chunk)
    plain.update(dropped[1::2])  # the observed rows of future 1 only
    np.testing.assert_allclose(rms.mean[F1], plain.mean[F1], rtol=1e-9)
    np.testing.assert_allclose(rms.var[F1], plain.var[F1], rtol=1e-9)
    everything = RunningMeanStd(shape=(LAYOUT.size,))
    everything.update(dropped)
    np.testing.assert_allclose(rms.mean[: F1.start], everything.mean[: F1.start], rtol=1e-9)  # every row counts
    np.testing.assert_allclose(rms.count[F1], 1e-4 + 2000)
    np.testing.assert_allclose(rms.count[: NOW.start], 1e-4 + 4000)
    z = normalize_observation(dropped[:4], rms.mean, rms.var, 10.0, 1e-8)
    assert z.dtype == np.float32
    assert np.all(z[0, F1] == 0.0) and np.all(z[2, F1] == 0.0)
    assert np.all(z[1, F1] != 0.0)
    # SB3's plain formula reads a dropped speed as a fast or slow target several standard deviations off
    speed = F1.start + 2
    assert abs((0.0 - rms.mean[speed]) / np.sqrt(rms.var[speed])) > 3.0


def test_copy_keeps_per_entry_counts():
    rms = MaskedRunningMeanStd(shape=(LAYOUT.size,))
    rms.update(_batch(np.random.default_rng(1), 10))
    c = rms.copy()
    assert np.array_equal(c.count, rms.count) and np.array_equal(c.mean, rms.mean) and c.count is not rms.count


def test_overrides_parse_by_field_type_and_refuse_unknown_keys():
    cfg = apply_overrides(
        TrainConfig(),
        parse_overrides(
            [
                "env.time_out=30",
                "ppo.batch_size=2048",
                "ppo.mask_unobserved=false",
                "env.waypoint_offsets=2,5,10,15,25",
                "env.reward.goal=1000",
                "split=fit",
            ]
        ),
    )
    assert cfg.env.time_out == 30.0 and cfg.ppo.batch_size == 2048 and cfg.ppo.mask_unobserved is False
    assert cfg.env.waypoint_offsets == (2.0, 5.0, 10.0, 15.0, 25.0) and cfg.env.reward.goal == 1000.0
    assert cfg.split == "fit" and TrainConfig().env == EnvConfig()
    whole = apply_overrides(TrainConfig(), parse_overrides(["ppo.batch_size=16384"]))
    assert whole == TrainConfig() and whole.ppo.batch_size is None  # >= the batch: the whole batch, stored as None
    assert whole.ppo.minibatch == whole.ppo.samples_per_iteration == 16384
    assert apply_overrides(TrainConfig(), parse_overrides(["ppo.batch_size=99999"])).ppo.minibatch == 16384
    assert apply_overrides(cfg, parse_overrides(["ppo.batch_size=none"])).ppo.batch_size is None
    for bad, msg in [
        ("env.time_ot=3", "unknown key 'env.time_ot'"),
        ("ppo.batch_size=x", "not a valid int"),
        ("env=3", "is a group"),
        ("env.waypoint_offsets=1,2", "waypoint_offsets"),
        ("novalue", "expected KEY=VALUE"),
        ("ppo.norm_obs=maybe", "true or false"),
        ("env.time_out=nan", "not a valid float"),
    ]:
        with pytest.raises(ValueError, match=msg):
            apply_overrides(TrainConfig(), parse_overrides([bad]))


def test_the_whole_batch_follows_the_batch_and_hashes_as_the_number_it_was_stored_as():
    """The default minibatch is the whole batch (ppo2.yml's ``nminibatches: 1``) at any envs x steps;
    a table's record from when 16384 was the stored default keeps its hash."""
    from train.reproduce import config_hash

    assert PPOConfig().batch_size is None and PPOConfig().minibatch == 32 * 512
    assert PPOConfig(n_envs=64).minibatch == 64 * 512 and PPOConfig(n_envs=40).minibatch == 40 * 512
    old = TrainConfig(ppo=PPOConfig(batch_size=16384))  # the stored default of the table started in session 9
    assert old == TrainConfig() and config_hash(old) == config_hash(TrainConfig())
    assert config_hash(TrainConfig(ppo=PPOConfig(batch_size=2048))) != config_hash(TrainConfig())
    # overrides apply at once: the config checks the final combination, in either order
    for order in (["ppo.n_envs=40", "ppo.batch_size=640"], ["ppo.batch_size=640", "ppo.n_envs=40"]):
        assert apply_overrides(TrainConfig(), parse_overrides(order)).ppo.minibatch == 640
    both = ["ppo.batch_size=16384", "ppo.n_envs=64"]  # 2 minibatches of 16384, not the whole batch
    assert apply_overrides(TrainConfig(), parse_overrides(both)).ppo.minibatch == 16384
    with pytest.raises(ValueError, match="whole number >= 2 or null"):
        PPOConfig(batch_size=1)


def test_observation_noise_reaches_observed_entries_in_training_only_and_not_the_pickle():
    """Pure unit test on a DummyVecEnv of a fake env that returns a fixed observation (no SUMO)."""
    import pickle

    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from train.normalize import MaskedVecNormalize

    fixed = _batch(np.random.default_rng(2), 1)[0].astype(np.float32)
    fixed[F1] = 0.0  # future 1 dropped

    class Fixed(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (LAYOUT.size,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

        def reset(self, *, seed=None, options=None):
            return fixed.copy(), {}

        def step(self, action):
            return fixed.copy(), 0.0, False, False, {}

    def run(sd: float, training: bool = True) -> tuple[np.ndarray, MaskedVecNormalize]:
        venv = MaskedVecNormalize(DummyVecEnv([Fixed, Fixed]), norm_reward=False)
        venv.reset()
        venv.set_obs_noise(sd, seed=3)
        venv.training = training
        return np.stack([venv.step(np.zeros((2, 2), np.float32))[0] for _ in range(200)]), venv

    clean, _ = run(0.0)
    noisy, venv = run(0.5)
    again, _ = run(0.5)
    assert np.array_equal(noisy, again)  # seeded
    assert np.all(noisy[:, :, F1] == 0.0) and np.all(clean[:, :, F1] == 0.0)  # dropped blocks stay exactly 0
    diff = (noisy - clean)[:, :, : F1.start]
    assert abs(diff.std() - 0.5) < 0.02 and abs(diff.mean()) < 0.02
    frozen, _ = run(0.5, training=False)  # evaluation: the statistics are frozen and no noise is added
    assert np.allclose(frozen[1:], frozen[:1])
    restored = pickle.loads(pickle.dumps(venv))
    assert restored.obs_noise == 0.0  # a saved normaliser never carries the training noise to evaluation
    with pytest.raises(ValueError, match="obs_noise"):
        TrainConfig(obs_noise=-0.1)
    with pytest.raises(ValueError, match="mask_unobserved"):
        TrainConfig(obs_noise=0.1, ppo=PPOConfig(mask_unobserved=False))
    cfg = apply_overrides(TrainConfig(), parse_overrides(["obs_noise=0.2"]))
    assert cfg.obs_noise == 0.2
