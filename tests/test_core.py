"""JunctionCore on real road geometry (sumolib, shapely; no simulation) and on hand-computed
scenes (pure unit tests: a straight synthetic road, no SUMO)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from env.physics.collision import corners, outside
from env.physics.kernels import F_BOUND
from env.physics.road import RoadGeometry, scenario_road
from env.task.config import EnvConfig
from env.task.core import JunctionCore
from env.task.observation import LAYOUT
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
        bound = core.paths.sample(s[:, None])[:, 0, F_BOUND]
        fast = core.off_road(cx, cy, yaw, bound, lat_p)
        full = np.any(outside(area, corners(cx, cy, yaw, core.params.length, core.params.width)), axis=1)
        np.testing.assert_array_equal(fast, full)
        checked += n
        flagged += int(full.sum())
    assert 0.1 * checked < flagged < 0.9 * checked  # both answers were exercised


DS = 0.25


def _straight_road(length: float = 50.0) -> RoadGeometry:
    """A straight road along +x: lane half-width 1.75 m, 5.25 m to the road edge on the left,
    1.75 m on the right; goal stretch s in [30, 40]."""
    s = np.arange(0.0, length + 1e-9, DS)
    n = len(s)
    return RoadGeometry(
        lanes=("a", "b"),
        ds=DS,
        xy=np.column_stack([s, np.zeros(n)]),
        heading=np.zeros(n),
        curvature=np.zeros(n),
        half_width=np.full(n, 1.75),
        clear_left=np.full(n, 5.25),
        clear_right=np.full(n, 1.75),
        boundary=np.full(n, 1.75),
        goal_s=(30.0, 40.0),
        goal_half_width=1.75,
    )


def _hand_scene(n_envs: int):
    """Pure unit test geometry (no SUMO): ``n_envs`` egos on the straight road, centre at
    (10 + e, lat_e), heading 0, speed 3 m/s; the drivable area is the road's rectangle."""
    cfg = EnvConfig()
    area = shapely.box(-5.0, -1.75, 55.0, 5.25)
    core = JunctionCore(n_envs, cfg, area)
    for e in range(n_envs):
        core.reset(e, _straight_road(), 10.0 + e, 3.0, 0.5)
    return core, cfg


@pytest.mark.parametrize("n_envs", [1, 3])
def test_observe_a_hand_computed_scene(n_envs: int):
    """A target at a known pose relative to the ego, the waypoints, the road block and the
    outcome of every env, against values computed by hand (to 1e-6, the observation is float32)."""
    core, cfg = _hand_scene(n_envs)
    m = 2
    states = np.zeros((n_envs, 5, m, 4))
    present = np.zeros((n_envs, 5, m), dtype=bool)
    for e in range(n_envs):  # target 0: 10 m ahead, 3 m left, heading north at 5 m/s, now and later
        cx = 10.0 + e
        states[e, :, 0] = [[cx + 10.0, 3.0 + 0.5 * h, 5.0, np.pi / 2] for h in range(5)]
        present[e, :, 0] = True
    sizes = np.tile([4.5, 1.8], (n_envs, m, 1))
    res = core.observe(states, present, sizes, first=True)
    obs = res.obs.astype(np.float64)
    assert res.code.tolist() == [0] * n_envs
    for e in range(n_envs):
        lay = {name: obs[e, sl] for name, sl in LAYOUT.slices.items()}
        np.testing.assert_allclose(lay["ego"], [3.0, 0.0, 0.0, 0.0], atol=1e-6)
        wp = lay["path"].reshape(5, 3)
        np.testing.assert_allclose(wp[:, 0], cfg.waypoint_offsets, atol=1e-5)  # along the road ahead
        np.testing.assert_allclose(wp[:, 1:], 0.0, atol=1e-6)
        np.testing.assert_allclose(lay["goal"], [0.0, 0.0, 0.0, cfg.time_out], atol=1e-6)
        np.testing.assert_allclose(lay["road"], [0.0, 0.0, 5.25, 1.75, 1.75, 1.75], atol=1e-6)
        for h in range(5):
            block = lay["targets_now" if h == 0 else f"targets_future_{h}"].reshape(5, 4)
            np.testing.assert_allclose(block[0], [10.0, 3.0 + 0.5 * h, 5.0, np.pi / 2], atol=1e-6)
            np.testing.assert_array_equal(block[1:], 0.0)  # the absent slot and the padding
    np.testing.assert_allclose(res.terms, np.tile([0.0, 0.0, 0.0], (n_envs, 1)), atol=1e-12)

    # one step straight ahead at 3 m/s: 0.3 m of advancement, time-left 0.1 s less
    core.apply(np.zeros((n_envs, 2)))
    res = core.observe(states, present, sizes)
    np.testing.assert_allclose(
        res.obs[:, LAYOUT.slices["goal"]], np.tile([0.0, 0.3, 0.0, cfg.time_out - 0.1], (n_envs, 1)), atol=1e-5
    )
    np.testing.assert_allclose(res.terms[:, 0], cfg.reward.rho_long * 0.3, atol=1e-9)


@pytest.mark.parametrize("n_envs", [1, 3])
def test_outcomes_of_hand_computed_scenes(n_envs: int):
    """A target overlapping the ego collides, one 10 cm beyond touching does not; an ego 1.5 m
    right of the centre pokes 0.59 m over the right road edge (off-road); at s = 35 with heading
    error 0 the goal is reached; the last env is left running."""
    core, _ = _hand_scene(n_envs)
    half_l, half_w = core.params.length / 2, core.params.width / 2
    states = np.zeros((n_envs, 5, 1, 4))
    present = np.ones((n_envs, 5, 1), dtype=bool)
    sizes = np.tile([4.0, 2.0], (n_envs, 1, 1))
    cx = 10.0 + np.arange(n_envs)
    # touching along x would be at cx + half_l + 2.0: env 0 overlaps by 0.1 m, the others are 0.1 m clear
    gap = np.where(np.arange(n_envs) == 0, -0.1, 0.1)
    states[:, :, 0, 0] = (cx + half_l + 2.0 + gap)[:, None]
    assert core.observe(states, present, sizes, first=True).code.tolist() == [1] + [0] * (n_envs - 1)
    if n_envs == 1:
        return
    # env 1 off the road on the right (the footprint's corner at y = -1.5 - half_w), env 2 at the goal
    b = core.params.b
    core.x[1, :2] = (11.0 - b, -1.5)
    core.x[2, :2] = (35.0 - b, 0.0)
    states[2, :, 0, 0] = 100.0  # far away
    assert -1.5 - half_w < -1.75
    assert core.observe(states, present, sizes).code.tolist() == [1, 2, 4]
    states[0, :, 0, 0] += 0.2  # now clear of env 0 as well
    assert core.observe(states, present, sizes).code[0] == 0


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


def test_the_kernel_writes_each_block_where_the_layout_says(monkeypatch):
    """The observation kernel reads the blocks' starts from the layout (``BLOCK_STARTS``), not from
    numbers of its own: blocks moved there move in the observation, value for value."""
    import env.task.core as core_module

    def observe():
        core, _ = _hand_scene(2)
        states = np.zeros((2, 5, 2, 4))
        states[:, :, 0] = [15.0, 2.0, 4.0, 1.0]
        present = np.zeros((2, 5, 2), dtype=bool)
        present[:, :, 0] = True
        core.apply(np.full((2, 2), 0.3))
        return core.observe(states, present, np.tile([4.5, 1.8], (2, 2, 1))).obs

    want = observe()
    blocks = ("ego", "path", "goal", "road")
    moved = {"path": 0, "road": 15, "goal": 21, "ego": 25}  # another order of the first 29 values
    monkeypatch.setattr(core_module, "BLOCK_STARTS", np.array([*(moved[b] for b in blocks), 29]))
    got = observe()
    for b in blocks:
        size = LAYOUT.slices[b].stop - LAYOUT.slices[b].start
        np.testing.assert_array_equal(got[:, moved[b] : moved[b] + size], want[:, LAYOUT.slices[b]])
    np.testing.assert_array_equal(got[:, 29:], want[:, 29:])
