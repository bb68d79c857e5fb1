"""The TTC driver's steering look-ahead (clipped at both ends, proportional to the speed), its arithmetic
in float64 whatever the observation's dtype, and the random baseline's default seed and action size:
issue 36's mutation run, each assertion a value a mutant changes."""

from __future__ import annotations

import numpy as np
import pytest

from env.physics.dynamics import VEHICLE1
from env.task.observation import LAYOUT
from train.ttc import RandomPolicy, TTCConfig, TTCPolicy

OFFSETS = (0.5, 3.0, 6.0, 10.0, 20.0)  # from the rear axle (+ VEHICLE1.b): about 2.0, 4.5, 7.5, 11.5, 21.5 m
LATERAL = (0.01, 0.02, 0.03, 0.04, 0.05)  # small: no steering rate reaches its limit


def _obs(v: float) -> np.ndarray:
    o = np.zeros(LAYOUT.size)
    o[LAYOUT.slices["ego"]] = [v, 0.0, 0.0, 0.0]
    o[LAYOUT.slices["path"]] = np.column_stack([OFFSETS, LATERAL, np.zeros(5)]).ravel()
    return o


def _steer_towards(k: int) -> np.float32:
    """Pure pursuit's normalised steering rate towards waypoint ``k``, wheels straight now."""
    p = VEHICLE1
    tx, ty = OFFSETS[k] + p.b, LATERAL[k]
    target = np.arctan2(2.0 * p.wheelbase * np.sin(np.arctan2(ty, tx)), np.hypot(tx, ty))
    return np.float32(np.clip(target / 0.1, p.steer_rate_min, p.steer_rate_max) / p.steer_rate_max)


@pytest.mark.parametrize(
    "v, k",
    [
        (0.0, 1),  # look-ahead 0.8 v = 0, clipped up to 3.5 m: the 4.5 m waypoint (unclipped: the 2 m one)
        (10.0, 2),  # 8 m: the 7.5 m waypoint
        (30.0, 3),  # 24 m, clipped down to 12 m: the 11.5 m waypoint (unclipped: the 21.5 m one)
    ],
)
def test_the_steering_look_ahead_is_clip_of_time_times_speed(v, k):
    cfg = TTCConfig()
    assert (cfg.lookahead_time, cfg.lookahead_min, cfg.lookahead_max) == (0.8, 3.5, 12.0)
    steer = [_steer_towards(i) for i in range(5)]
    assert len(set(steer)) == 5  # each waypoint gives another steering rate
    (action,), _ = TTCPolicy(cfg, waypoint_offsets=OFFSETS).predict(_obs(v))
    assert action[0] == steer[k]


def test_the_driver_computes_in_float64_whatever_the_observation_dtype():
    rng = np.random.default_rng(0)
    o = np.zeros(LAYOUT.size)
    o[LAYOUT.slices["ego"]] = [rng.uniform(0, 12), 0, rng.uniform(-0.3, 0.3), 0]
    offsets = np.array([2.0, 5.0, 10.0, 15.0, 25.0])
    path = np.column_stack([offsets + rng.normal(0, 0.3, 5), rng.normal(0, 1.5, 5), rng.normal(0, 0.3, 5)])
    o[LAYOUT.slices["path"]] = path.ravel()
    o32 = o.astype(np.float32)
    policy = TTCPolicy()
    a32, _ = policy.predict(o32)
    a64, _ = policy.predict(o32.astype(np.float64))
    assert a32.dtype == np.float32 and np.array_equal(a32, a64)
    assert not np.array_equal(policy._act(o32).astype(np.float32), a64[0])  # float32 arithmetic would differ


def test_random_policy_defaults_to_seed_0_and_two_actions():
    obs = np.zeros((3, LAYOUT.size))
    actions, state = RandomPolicy().predict(obs)
    want = np.random.default_rng(0).uniform(-1.0, 1.0, (3, 2)).astype(np.float32)
    assert state is None and actions.dtype == np.float32 and np.array_equal(actions, want)
    again, _ = RandomPolicy(action_dim=3, seed=5).predict(obs[0])
    assert np.array_equal(again, np.random.default_rng(5).uniform(-1.0, 1.0, (1, 3)).astype(np.float32))
