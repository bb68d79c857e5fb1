"""The TTC driver against a scalar re-statement of its rules (module docstring of ``train/ttc.py``) on
seeded random observations, and the random baseline. Pure numpy, no simulation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from env.physics.dynamics import VEHICLE1
from env.task.observation import LAYOUT
from train.ttc import RandomPolicy, TTCConfig, TTCPolicy

OFFSETS = (-5.0, 0.0, 0.5, 18.0, 60.0)  # behind, at, just ahead of the ego, near, far: every waypoint rule


def _ego_at(path: list[tuple[float, float]], d: float) -> tuple[float, float]:
    """The point ``d`` m along the polyline ``path`` (its end beyond it)."""
    for (x0, y0), (x1, y1) in itertools.pairwise(path):
        seg = math.hypot(x1 - x0, y1 - y0)
        if d <= seg and seg > 0:
            return x0 + (x1 - x0) * d / seg, y0 + (y1 - y0) * d / seg
        d -= seg
    return path[-1]


def ttc_by_hand(o: np.ndarray, offsets, c: TTCConfig) -> float:
    v = o[LAYOUT.slices["ego"]][0]
    wp = o[LAYOUT.slices["path"]].reshape(5, 3)
    path = [(0.0, 0.0)] + [(x, y) for (x, y, _), off in zip(wp, offsets, strict=True) if off >= 0]
    speed = max(v, c.min_plan_speed)
    targets = [t for t in o[LAYOUT.slices["targets_now"]].reshape(5, 4) if any(t != 0)]
    for k in range(round(c.horizon / c.time_step) + 1):
        t = k * c.time_step
        ex, ey = _ego_at(path, speed * t)
        for x, y, tv, h in targets:
            if math.hypot(x + tv * math.cos(h) * t - ex, y + tv * math.sin(h) * t - ey) < c.collision_radius:
                return t
    return math.inf


def action_by_hand(o: np.ndarray, offsets, c: TTCConfig, p=VEHICLE1) -> tuple[float, float]:
    v, _, steer, _ = o[LAYOUT.slices["ego"]]
    near = [w for w, off in zip(o[LAYOUT.slices["path"]].reshape(5, 3), offsets, strict=True) if 0 <= off <= 30]
    ld = min(max(c.lookahead_time * v, c.lookahead_min), c.lookahead_max)
    x, y, _ = min(near, key=lambda w: abs(math.hypot(w[0] + p.b, w[1]) - ld))  # seen from the rear axle
    x += p.b
    target = math.atan2(2 * p.wheelbase * math.sin(math.atan2(y, x)), max(math.hypot(x, y), 1e-3))
    rate = min(max((target - steer) / c.step_length, p.steer_rate_min), p.steer_rate_max)
    want = c.turn_speed if abs(near[-1][2]) > c.turn_heading else c.cruise_speed
    accel = min(max(c.accel_gain * (want - v), c.brake), c.max_accel)
    if ttc_by_hand(o, offsets, c) < c.ttc_threshold:
        accel = c.brake if v > 0.1 else -v / c.step_length
    return rate / p.steer_rate_max, accel / p.a_max


def random_observation(rng: np.random.Generator) -> np.ndarray:
    o = np.zeros(LAYOUT.size)
    o[LAYOUT.slices["ego"]] = [rng.choice([0.05, rng.uniform(0, 12)]), rng.normal(), rng.uniform(-0.05, 0.05), 0.0]
    heading = np.cumsum(rng.normal(0, 0.4, 5))
    xy = np.cumsum(np.column_stack([np.cos(heading), np.sin(heading)]) * rng.uniform(1, 15, (5, 1)), axis=0)
    o[LAYOUT.slices["path"]] = np.column_stack([xy, heading * rng.choice([1, 3])]).ravel()
    tg = np.column_stack([rng.uniform(-30, 30, (5, 2)), rng.uniform(0, 10, 5), rng.uniform(-np.pi, np.pi, 5)])
    tg[rng.uniform(size=5) < 0.3] = 0.0  # empty slots
    o[LAYOUT.slices["targets_now"]] = tg.ravel()
    return o


@pytest.mark.parametrize("cfg", [TTCConfig(), TTCConfig(cruise_speed=12.0, lookahead_min=1.0, lookahead_max=6.0)])
def test_ttc_and_actions_equal_the_rules_on_random_scenes(cfg):
    rng = np.random.default_rng(36)
    policy = TTCPolicy(cfg, waypoint_offsets=OFFSETS)
    obs = np.stack([random_observation(rng) for _ in range(150)])
    ttcs = [policy.time_to_collision(o) for o in obs]
    assert ttcs == pytest.approx([ttc_by_hand(o, OFFSETS, cfg) for o in obs], abs=1e-9)
    assert 0.3 < np.mean(np.isinf(ttcs)) < 0.8 and 0.2 < np.mean(np.array(ttcs) < cfg.ttc_threshold) < 0.7
    actions, state = policy.predict(obs)
    assert state is None and actions.dtype == np.float32 and actions.shape == (150, 2)
    want = np.array([action_by_hand(o, OFFSETS, cfg) for o in obs], dtype=np.float32)
    np.testing.assert_allclose(actions, want, rtol=0, atol=1e-6)
    # the scenes reach every rule, not one corner: unsaturated steering, braking at speed and from a crawl,
    # speeding up and slowing down without braking
    brake, crawl = np.float32(cfg.brake / VEHICLE1.a_max), np.float32(-0.05 / cfg.step_length / VEHICLE1.a_max)
    assert 10 < np.sum(np.abs(want[:, 0]) < 0.99) < 140
    assert np.sum(want[:, 1] == brake) > 10 and np.sum(want[:, 1] == crawl) > 5
    assert np.sum(want[:, 1] > 0) > 10 and np.sum((want[:, 1] < 0) & (want[:, 1] > brake) & (want[:, 1] != crawl)) > 5
    np.testing.assert_array_equal(policy.predict(obs[0].astype(np.float32))[0], actions[:1])


def test_ttc_counts_the_horizon_end_and_misses_beyond_it():
    c = TTCConfig()
    policy = TTCPolicy(c)
    o = np.zeros(LAYOUT.size)
    # every waypoint at the ego: it stays where it is, whatever its planning speed
    speed = c.time_step * 3  # [m/s] a target closing in along x from ahead, straight through the ego
    last = c.collision_radius + speed * c.horizon - 1e-6  # within the radius at the horizon's end only
    for start, want in ((last, c.horizon), (c.collision_radius + 1.6, math.inf)):
        o[LAYOUT.slices["targets_now"]][:4] = [start, 0.0, speed, math.pi]
        assert policy.time_to_collision(o) == pytest.approx(want)


def test_a_driver_without_a_near_waypoint_is_refused():
    with pytest.raises(ValueError, match=r"TTC needs a waypoint 0-30\.0 m ahead; offsets \(-2\.0, 31\.0\)"):
        TTCPolicy(waypoint_offsets=(-2.0, 31.0))
    assert TTCPolicy(TTCConfig(near_waypoints=31.0), waypoint_offsets=(-2.0, 31.0)).cfg.near_waypoints == 31.0


def test_random_policy_draws_seeded_uniform_actions():
    obs = np.zeros((4, LAYOUT.size))
    actions, state = RandomPolicy(action_dim=3, seed=7).predict(obs)
    want = np.random.default_rng(7).uniform(-1.0, 1.0, (4, 3)).astype(np.float32)
    assert state is None and actions.dtype == np.float32
    np.testing.assert_array_equal(actions, want)
    assert RandomPolicy().predict(obs[0])[0].shape == (1, 2)
