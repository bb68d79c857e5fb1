"""JunctionCore on real road geometry (sumolib, shapely; no simulation)."""

from __future__ import annotations

import numpy as np

from env.collision import corners, outside
from env.config import EnvConfig
from env.core import _BOUND, JunctionCore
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
