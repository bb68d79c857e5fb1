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


def _straight(v: float, steer: float = 0.0, last_heading: float = 0.0) -> np.ndarray:
    o = np.zeros(LAYOUT.size)
    o[LAYOUT.slices["ego"]] = [v, 0.0, steer, 0.0]
    path = np.column_stack([[2.0, 5.0, 10.0, 15.0, 25.0], np.zeros(5), np.zeros(5)])
    path[-1, 2] = last_heading
    o[LAYOUT.slices["path"]] = path.ravel()
    return o


def test_a_turn_is_a_last_waypoint_heading_above_turn_heading_not_at_it():
    cfg, a_max = TTCConfig(), VEHICLE1.a_max
    assert (cfg.turn_heading, cfg.turn_speed, cfg.cruise_speed, cfg.max_accel) == (0.6, 5.0, 8.0, 2.0)
    policy = TTCPolicy(cfg)
    at, _ = policy.predict(_straight(5.0, last_heading=0.6))
    above, _ = policy.predict(_straight(5.0, last_heading=-0.61))
    assert at[0, 1] == np.float32(2.0 / a_max)  # cruise: 8 - 5 m/s, clipped to max_accel
    assert above[0, 1] == np.float32(0.0)  # the turn speed already


def test_below_the_ttc_threshold_it_brakes_and_at_0_1_m_s_stops_in_one_step():
    policy = TTCPolicy()
    o = _straight(0.1)
    o[LAYOUT.slices["targets_now"].start] = 5.0  # a stationary target 5 m ahead: TTC 0.1 s
    assert policy.time_to_collision(o) < TTCConfig().ttc_threshold
    (crawl,), _ = policy.predict(o)
    assert crawl[1] == np.float32(-0.1 / 0.1 / VEHICLE1.a_max)  # -v / step_length: not the full brake
    o[LAYOUT.slices["ego"].start] = 0.11
    (moving,), _ = policy.predict(o)
    assert moving[1] == np.float32(-6.0 / VEHICLE1.a_max)


def test_a_waypoint_half_a_metre_from_the_rear_axle_steers_by_its_true_distance():
    p = VEHICLE1
    o = np.zeros(LAYOUT.size)
    # the nearest waypoint 0.5 m in front of the rear axle and 0.3 m to the left, the others far: its distance
    # (0.58 m) is used, not a floor (the floor, 1e-3 m, only guards the division)
    path = np.column_stack([[0.5 - p.b, 40.0, 41.0, 42.0, 43.0], [0.3, 0, 0, 0, 0], np.zeros(5)])
    o[LAYOUT.slices["path"]] = path.ravel()
    target = np.arctan2(2.0 * p.wheelbase * np.sin(np.arctan2(0.3, 0.5)), np.hypot(0.5, 0.3))
    o[LAYOUT.slices["ego"]] = [0.0, 0.0, target - 0.01, 0.0]  # steering 0.01 rad short of it
    (action,), _ = TTCPolicy(waypoint_offsets=(0.0, 40.0, 41.0, 42.0, 43.0)).predict(o)
    assert action[0] == np.float32(0.01 / 0.1 / p.steer_rate_max)
