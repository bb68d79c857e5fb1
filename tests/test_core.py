"""JunctionCore on real road geometry (sumolib, shapely; no simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from env.collision import corners, outside
from env.config import EnvConfig
from env.core import _BOUND, JunctionCore
from env.dynamics import center_pose
from env.road import scenario_road
from generate.scenario import load_scenario_set
from sumo_net.geometry import drivable_area


def test_off_road_shortcut_equals_the_polygon_test(fourway_set):
    """Skipping the polygon test far from the boundary never changes the answer."""
    sset = load_scenario_set(fourway_set)
    area = drivable_area(sset.net_file)
    cfg = EnvConfig()
    rng = np.random.default_rng(0)
    checked = flagged = 0
    for sc in sset.scenarios[:12]:
        road = scenario_road(sset.net_file, sc, cfg.path_resolution)
        n = 400
        core = JunctionCore(n, cfg, area)
        for e in range(n):
            core.paths.set(e, road)
        s0 = rng.uniform(0, road.length, n)
        base = core.paths.sample(s0[:, None])[:, 0]
        lat = rng.uniform(-7, 7, n)
        cx = base[:, 0] - np.sin(base[:, 2]) * lat
        cy = base[:, 1] + np.cos(base[:, 2]) * lat
        yaw = base[:, 2] + rng.normal(scale=0.8, size=n)
        s, lat_p = core.paths.project(np.column_stack([cx, cy]))
        bound = core.paths.sample(s[:, None])[:, 0, _BOUND]
        fast = core.off_road(cx, cy, yaw, bound, lat_p)
        full = np.any(outside(area, corners(cx, cy, yaw, core.params.length, core.params.width)), axis=1)
        np.testing.assert_array_equal(fast, full)
        checked += n
        flagged += int(full.sum())
    assert 0.1 * checked < flagged < 0.9 * checked  # both answers were exercised


def _random_scene(core: JunctionCore, sset, rng, cfg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Egos on random roads near their path (some at the goal, some at the time-out) and
    targets scattered around them, some absent: every outcome shows up in one batch."""
    n = core.n
    for e in range(n):
        sc = sset.scenarios[e % len(sset.scenarios)]
        road = scenario_road(sset.net_file, sc, cfg.path_resolution)
        s0 = rng.uniform(0, road.length)
        core.reset(e, road, s0, rng.uniform(0, 12), sc.goal.heading_tolerance)
        base = core.paths.sample(np.array([[s0]]), np.array([e]))[0, 0]
        lat = rng.normal(scale=1.5)
        yaw = base[2] + rng.normal(scale=0.3 if e % 3 else 0.02)
        core.x[e] = (base[0] - np.sin(base[2]) * lat - core.params.b * np.cos(yaw),
                     base[1] + np.cos(base[2]) * lat - core.params.b * np.sin(yaw),
                     rng.uniform(-0.9, 0.9) if e % 4 == 0 else rng.normal(scale=0.05), core.x[e, 3], yaw)
        core.t[e] = cfg.time_out if e % 7 == 0 else rng.uniform(0, cfg.time_out - 1)
    states = np.zeros((n, 5, 5, 4))
    cx, cy, _ = center_pose(core.x, core.params)
    states[..., 0] = cx[:, None, None] + rng.normal(scale=6, size=(n, 1, 5)) + rng.normal(scale=0.5, size=(n, 5, 5))
    states[..., 1] = cy[:, None, None] + rng.normal(scale=6, size=(n, 1, 5)) + rng.normal(scale=0.5, size=(n, 5, 5))
    states[..., 2] = rng.uniform(0, 14, (n, 5, 5))
    states[..., 3] = rng.uniform(-4, 4, (n, 5, 5))
    present = rng.random((n, 5, 5)) < 0.8
    states[~present] = 0.0
    sizes = np.where(rng.random((n, 5, 1)) < 0.9, [4.5, 1.8], [12.0, 2.5])
    return states, present, sizes


def test_one_env_observe_equals_the_batched_path_bit_for_bit(fourway_set):
    """JunctionCore.observe's one-env fast path (Python floats) against the batched numpy path,
    on scenes where every outcome happens: observation, outcome and float64 reward terms."""
    sset = load_scenario_set(fourway_set)
    area = drivable_area(sset.net_file)
    cfg = EnvConfig()
    n = 120
    seen = set()
    for seed in range(3):
        batched, single = JunctionCore(n, cfg, area), JunctionCore(n, cfg, area)
        scene = _random_scene(batched, sset, np.random.default_rng(seed), cfg)
        _random_scene(single, sset, np.random.default_rng(seed), cfg)
        actions = np.random.default_rng(seed).uniform(-1, 1, (n, 2))
        for first in (True, False):
            if not first:  # one step on: windowed projection, nonzero advancement
                batched.apply(actions)
                single.apply(actions)
            obs, code, terms, tot = batched.observe(*scene, first=first)
            for e in range(n):
                o, c, t, r = single.observe(*(a[e:e + 1] for a in scene), first=first, idx=np.array([e]))
                np.testing.assert_array_equal(o[0], obs[e], err_msg=f"seed {seed} env {e} first={first}")
                assert c[0] == code[e], (seed, e, first)
                np.testing.assert_array_equal(t[0], terms[e])
                assert r[0] == tot[e], (seed, e, first)
            seen |= set(code.tolist())
    assert seen == {0, 1, 2, 3, 4, 5}, seen  # running and every outcome were compared


def test_apply_rejects_bad_actions_with_their_values(fourway_set):
    """Both the one-env and the batched path of JunctionCore.apply (pure unit, no SUMO)."""
    sset = load_scenario_set(fourway_set)
    area = drivable_area(sset.net_file)
    for n in (1, 3):
        core = JunctionCore(n, EnvConfig(), area)
        with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
            core.apply(np.zeros((n, 1)))
        bad = np.zeros((n, 2))
        bad[0, 0] = np.nan
        with pytest.raises(ValueError, match="nan"):
            core.apply(bad)
