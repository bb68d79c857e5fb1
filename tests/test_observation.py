"""Pure unit tests (no SUMO, no scenario files) of the env's batched math.

Covers :mod:`env.task.observation` (layout, target blocks), :mod:`env.physics.collision` (corners,
separating-axis overlap against shapely, off-road), :mod:`env.task.termination` (outcome priority,
goal region), :mod:`env.task.reward` and
:class:`env.physics.road.PathBatch` on synthetic straight and circular paths.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from kernel_calls import rectangles_overlap, target_blocks, to_frame
from shapely.geometry import Polygon, box

from env.physics import kernels
from env.physics.collision import corners, outside
from env.physics.coordinates import (
    centre_to_front,
    front_to_centre,
    heading_to_sumo_angle,
    sumo_angle_to_heading,
    sumo_to_centre,
    wrap_angle,
)
from env.physics.road import PathBatch, RoadGeometry
from env.task.config import RewardConfig
from env.task.observation import BLOCKS, LAYOUT, N_FUTURE, N_TARGETS
from env.task.reward import BONUS, REWARD_TERMS, TERMS, info, step_reward, terminal_table, total
from env.task.termination import CODE, OUTCOMES, dynamics_violated, goal_reached, outcome, timed_out

# ---------------------------------------------------------------- layout


def test_layout_blocks_are_contiguous_and_129_long():
    assert LAYOUT.size == 129
    start = 0
    for b in BLOCKS:
        sl = LAYOUT.slices[b.name]
        assert (sl.start, sl.stop) == (start, start + b.size)
        start = sl.stop
    assert start == 129
    assert [b.name for b in BLOCKS] == [
        "ego",
        "path",
        "goal",
        "road",
        "targets_now",
        *(f"targets_future_{i}" for i in range(1, N_FUTURE + 1)),
    ]
    names = LAYOUT.names()
    assert len(names) == len(set(names)) == 129
    assert names[LAYOUT.slices["road"].start + 2] == "road.road_left"
    assert names[LAYOUT.slices["targets_future_2"].start + 3 * 4 + 2] == "targets_future_2[3].v"


def test_layout_view_and_drop_future():
    obs = np.arange(1, 2 * 129 + 1, dtype=np.float32).reshape(2, 129)
    np.testing.assert_array_equal(LAYOUT.view(obs, "goal"), obs[:, 19:23])
    drop = np.array([[False, True, False, True], [True, True, True, True]])
    mask = LAYOUT.drop_future(np.ones((2, 129), np.float32), drop)
    for e in range(2):
        for i in range(1, N_FUTURE + 1):
            expected = 0.0 if drop[e, i - 1] else 1.0
            assert np.all(LAYOUT.view(mask, f"targets_future_{i}")[e] == expected)
        np.testing.assert_array_equal(mask[e, : LAYOUT.slices["targets_future_1"].start], 1.0)
    np.testing.assert_array_equal(LAYOUT.drop_future(obs.copy(), drop), obs * mask)


# ---------------------------------------------------------------- coordinates


def test_coordinates_round_trip():
    rng = np.random.default_rng(0)
    angle = rng.uniform(0, 360, 200)
    h = sumo_angle_to_heading(angle)
    assert np.all((h > -np.pi) & (h <= np.pi))
    np.testing.assert_allclose(heading_to_sumo_angle(h), angle, atol=1e-9)
    # compass: north (0 deg) = +y = pi/2, east (90 deg) = +x = 0, south = -pi/2, west = pi
    np.testing.assert_allclose(
        sumo_angle_to_heading(np.array([0.0, 90.0, 180.0, 270.0])), [np.pi / 2, 0.0, -np.pi / 2, np.pi], atol=1e-12
    )
    x, y, length = rng.normal(size=200), rng.normal(size=200), rng.uniform(1, 10, 200)
    cx, cy = front_to_centre(x, y, h, length)
    np.testing.assert_allclose(np.hypot(cx - x, cy - y), length / 2)
    np.testing.assert_allclose(centre_to_front(cx, cy, h, length), (x, y), atol=1e-12)
    assert wrap_angle(np.pi) == pytest.approx(np.pi) and wrap_angle(-np.pi) == pytest.approx(np.pi)
    fx, fy = to_frame(1.0, 0.0, np.pi / 2)  # +x in a frame heading north is to the right
    assert (fx, fy) == (pytest.approx(0.0), pytest.approx(-1.0))


def test_sumo_float_conversion_equals_the_array_one_bit_for_bit():
    """The per-vehicle float conversion of live SUMO frames (env/targets/traffic.py's fast path) performs
    the array functions' IEEE operations: equal results, not merely close."""
    rng = np.random.default_rng(1)
    angle, length = rng.uniform(0, 360, 2000), rng.uniform(1, 15, 2000)
    x, y = rng.uniform(-300, 300, 2000), rng.uniform(-300, 300, 2000)
    h = sumo_angle_to_heading(angle)
    cx, cy = front_to_centre(x, y, h, length)
    rows = zip(x.tolist(), y.tolist(), angle.tolist(), length.tolist(), strict=True)
    scalar = np.array([sumo_to_centre(*v) for v in rows])
    np.testing.assert_array_equal(scalar, np.column_stack([cx, cy, h]))


@pytest.mark.parametrize("wrap", [wrap_angle, kernels.wrap], ids=["array", "kernel"])
def test_wrap_angle_hand_values(wrap):
    """(-pi, pi]: pi stays, -pi becomes pi, whole turns vanish (to 1e-12 of a hand value)."""
    cases = [
        (0.0, 0.0),
        (np.pi, np.pi),
        (-np.pi, np.pi),
        (3 * np.pi, np.pi),
        (-3 * np.pi, np.pi),
        (0.5, 0.5),
        (0.5 + 2 * np.pi, 0.5),
        (-0.5 - 4 * np.pi, -0.5),
        (7.0, 7.0 - 2 * np.pi),
        (-4.0, 2 * np.pi - 4.0),
    ]
    for a, want in cases:
        got = float(wrap(a))
        assert -np.pi < got <= np.pi and got == pytest.approx(want, abs=1e-12), (a, got, want)
    assert kernels.wrap_from(-0.75 * np.pi - 1e-9, -0.75 * np.pi) == pytest.approx(1.25 * np.pi)


# ---------------------------------------------------------------- collision


def test_corners_order_and_rotation():
    c = corners(1.0, 2.0, 0.0, 4.0, 2.0)
    np.testing.assert_allclose(c, [[3, 3], [3, 1], [-1, 1], [-1, 3]])  # FL, FR, RR, RL
    c = corners(0.0, 0.0, np.pi / 2, 4.0, 2.0)
    np.testing.assert_allclose(c, [[-1, 2], [1, 2], [1, -2], [-1, -2]], atol=1e-12)
    # batched centres with per-rectangle sizes
    cx = np.zeros((3, 2))
    c = corners(cx, cx, cx, np.full((3, 2), 4.0), np.full((3, 2), 2.0))
    assert c.shape == (3, 2, 4, 2)
    np.testing.assert_allclose(c[2, 1], [[2, 1], [2, -1], [-2, -1], [-2, 1]])


def _poly(x, y, yaw, length, width) -> Polygon:
    return Polygon(corners(x, y, yaw, length, width))


def test_rectangles_overlap_matches_shapely_on_random_rectangles():
    rng = np.random.default_rng(1234)
    e, m = 6, 120  # 720 pairs
    a_pose = np.column_stack([rng.uniform(-3, 3, e), rng.uniform(-3, 3, e), rng.uniform(-np.pi, np.pi, e)])
    a_size = np.column_stack([rng.uniform(1, 6, e), rng.uniform(0.5, 2.5, e)])
    b_pose = np.stack([rng.uniform(-8, 8, (e, m)), rng.uniform(-8, 8, (e, m)), rng.uniform(-np.pi, np.pi, (e, m))], -1)
    b_size = np.stack([rng.uniform(1, 6, (e, m)), rng.uniform(0.3, 2.5, (e, m))], -1)
    got = rectangles_overlap(a_pose, a_size, b_pose, b_size)
    assert got.shape == (e, m) and got.dtype == bool
    want = np.array(
        [
            [_poly(*a_pose[i], *a_size[i]).intersects(_poly(*b_pose[i, j], *b_size[i, j])) for j in range(m)]
            for i in range(e)
        ]
    )
    np.testing.assert_array_equal(got, want)
    assert 0.1 < want.mean() < 0.9  # both outcomes well represented


def test_rectangles_overlap_special_cases():
    a = np.array([[0.0, 0.0, 0.0]])
    size = np.array([4.0, 2.0])  # (2,) broadcast to every env
    sizes = np.full((1, 5, 2), [4.0, 2.0])
    b = np.array(
        [
            [
                [100.0, 0.0, 0.0],  # far: decided by the bounding circles
                [3.9, 0.0, 0.0],  # nose to tail, overlapping by 0.1 m
                [4.1, 0.0, 0.0],  # 0.1 m apart
                [0.0, 0.0, np.pi / 2],  # crossing
                [2.0 + 1.0 + 0.01, 2.0 + 1.0 + 0.01, np.pi / 4],  # diagonal, corners circles overlap, SAT separates
            ]
        ]
    )
    got = rectangles_overlap(a, size, b, sizes)
    np.testing.assert_array_equal(got, [[False, True, False, True, False]])
    # every pair far apart: the early return
    assert not rectangles_overlap(a, size, b[:, :1], sizes[:, :1]).any()
    # exactly touching edges count as overlap
    assert rectangles_overlap(a, size, np.array([[[4.0, 0.0, 0.0]]]), sizes[:, :1])[0, 0]


def test_outside_polygon():
    area = box(0, 0, 10, 5)
    shapely.prepare(area)
    pts = np.array([[[1.0, 1.0], [11.0, 1.0], [5.0, -0.1]], [[9.9, 4.9], [5.0, 2.5], [-1.0, -1.0]]])
    np.testing.assert_array_equal(outside(area, pts), [[False, True, True], [False, False, True]])


# ---------------------------------------------------------------- termination and reward


def test_outcome_priority_all_combinations():
    combos = np.array(list(itertools.product([False, True], repeat=5)))
    code = outcome(*combos.T)
    for flags, c in zip(combos, code, strict=True):
        expected = next((i + 1 for i, f in enumerate(flags) if f), 0)
        assert c == expected, (flags, c)
    assert OUTCOMES[outcome(*[np.array([True])] * 5)[0]] == "collision"
    assert CODE == {"none": 0, "collision": 1, "off_road": 2, "dynamics": 3, "goal": 4, "time_out": 5}


def test_goal_reached_boundaries():
    s = np.array([10.0, 30.0, 9.99, 30.01, 20.0, 20.0, 20.0, 20.0])
    lat = np.array([0.0, 0.0, 0.0, 0.0, 1.75, 1.76, 0.0, 0.0])
    herr = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.2, 0.21])
    goal = np.tile([10.0, 30.0], (8, 1))
    got = goal_reached(s, lat, herr, goal[:, 0], goal[:, 1], np.full(8, 1.75), np.full(8, 0.2))
    np.testing.assert_array_equal(got, [True, True, False, False, True, False, True, False])
    one = [goal_reached(*v, 10.0, 30.0, 1.75, 0.2) for v in zip(s.tolist(), lat.tolist(), herr.tolist(), strict=True)]
    assert one == got.tolist()  # on Python floats: the same answers, plain bools


def test_timed_out_fires_at_the_limit_and_never_at_reset():
    t = np.array([14.8, 15.0 - 1e-10, 15.0, 15.1])
    np.testing.assert_array_equal(timed_out(t, 15.0, first=False), [False, True, True, True])
    np.testing.assert_array_equal(timed_out(t, 15.0, first=True), [False] * 4)
    assert [timed_out(v, 15.0, False) for v in t.tolist()] == [False, True, True, True]
    assert timed_out(15.0, 15.0, True) is False


def test_dynamics_violated_is_the_friction_circle():
    """a_max 11.5 m/s^2 (VEHICLE1): 121 + 0 < 132.25, but 121 + 17.6 (10 m/s, 0.1 rad) and 134.6 exceed it."""
    from env.physics.dynamics import VEHICLE1, friction_violation

    accel = np.array([11.0, 11.0, -11.6, 0.0])
    v = np.array([0.0, 10.0, 0.0, 10.0])
    steer = np.array([0.5, 0.1, 0.0, 0.0])
    got = dynamics_violated(accel, v, steer, VEHICLE1)
    np.testing.assert_array_equal(got, [False, True, True, False])
    x = np.zeros((4, 5))
    x[:, 2], x[:, 3] = steer, v
    np.testing.assert_array_equal(got, friction_violation(x, accel, VEHICLE1))
    assert [bool(dynamics_violated(*a, VEHICLE1)) for a in zip(accel, v, steer, strict=True)] == got.tolist()


def test_reward_terms_and_terminal_table():
    cfg = RewardConfig()
    table = terminal_table(cfg)
    assert dict(zip(OUTCOMES, table, strict=True)) == {
        "none": 0.0,
        "collision": -1000.0,
        "off_road": -1000.0,
        "dynamics": -1000.0,
        "goal": 2000.0,
        "time_out": -100.0,
    }
    d_long, d_lat, code = np.array([0.5, 1.0]), np.array([-0.1, 0.2]), np.array([0, CODE["goal"]])
    psi = np.array([0.25, 0.0])
    values, bonus, reward = step_reward(cfg, table, d_long, d_lat, code, np.array([0.0, 5.0]), psi)
    assert TERMS == ("advance_long", "advance_lat", "terminal")
    np.testing.assert_allclose(np.stack(values, axis=-1), [[2.5, -0.5, 0.0], [5.0, 1.0, 2000.0]])
    # the reward for motion (a setting, on by default) joins psi in the bonus where the ego moves
    moving = cfg.moving if 5.0 >= cfg.moving_speed else 0.0
    np.testing.assert_array_equal(bonus, [0.25, moving])
    np.testing.assert_array_equal(reward, np.stack(values, axis=-1).sum(axis=1) + bonus)
    off = RewardConfig(moving=0.0)
    np.testing.assert_array_equal(step_reward(off, table, d_long, d_lat, code, np.array([9.0, 9.0]), psi)[1], psi)
    assert (*TERMS, BONUS) == REWARD_TERMS == ("advance_long", "advance_lat", "terminal", "dropout_bonus")
    assert info([2.5, -0.5, 0.0], 0.25) == {
        "advance_long": 2.5,
        "advance_lat": -0.5,
        "terminal": 0.0,
        "dropout_bonus": 0.25,
    }


def test_total_sums_the_terms_in_numpys_order():
    """total() on term columns and on one env's floats equals terms.sum(axis=1) + bonus bit for bit."""
    rng = np.random.default_rng(0)
    terms = rng.normal(size=(500, 3)) * rng.choice([1e-3, 1.0, 1e3], size=(500, 3))
    bonus = rng.choice([0.0, 0.1, 0.3], size=500)
    want = terms.sum(axis=1) + bonus
    np.testing.assert_array_equal(total(tuple(terms.T), bonus), want)
    assert [total(row, b) for row, b in zip(terms.tolist(), bonus.tolist(), strict=True)] == want.tolist()


# ---------------------------------------------------------------- target blocks


def test_target_blocks_order_frame_and_padding():
    ego_xy = np.array([[10.0, 20.0], [0.0, 0.0]])
    ego_yaw = np.array([np.pi / 2, 0.0])
    h, m = N_FUTURE + 1, 3
    states = np.zeros((2, h, m, 4))
    present = np.ones((2, h, m), dtype=bool)
    # env 0: targets at distances 30, 5, 12 now (ego heading north)
    for k in range(h):
        states[0, k, 0] = (10.0 + 30.0, 20.0 + k, 7.0, 0.0)  # 30 m east
        states[0, k, 1] = (10.0, 25.0 + k, 5.0, np.pi)  # 5 m north
        states[0, k, 2] = (10.0 - 12.0, 20.0, 3.0, -np.pi / 2)  # 12 m west
    present[0, 3:, 1] = False  # target 1 gone in the last two future states
    present[1, :, 2] = False  # env 1: one slot never present
    states[1, :, 2] = 99.0  # garbage in an absent slot must not leak
    states[1, :, 0] = (3.0, 4.0, 1.0, 0.5)
    states[1, :, 1] = (-1.0, 0.0, 2.0, -0.5)
    out = target_blocks(ego_xy, ego_yaw, states, present)
    assert out.shape == (2, h, N_TARGETS, 4)
    # env 0: nearest first: target 1 (5 m), target 2 (12 m), target 0 (30 m); then zero padding
    np.testing.assert_allclose(out[0, 0, 0], [5.0, 0.0, 5.0, np.pi / 2], atol=1e-12)  # ahead, heading south
    np.testing.assert_allclose(out[0, 0, 1], [0.0, 12.0, 3.0, np.pi], atol=1e-12)  # west = to the left
    np.testing.assert_allclose(out[0, 0, 2], [0.0, -30.0, 7.0, -np.pi / 2], atol=1e-12)  # east = to the right
    np.testing.assert_allclose(out[0, 2, 0], [7.0, 0.0, 5.0, np.pi / 2], atol=1e-12)  # future keeps now's order
    np.testing.assert_array_equal(out[0, 3:, 0], 0.0)  # gone in the future: zeros, slot kept
    np.testing.assert_allclose(out[0, 4, 2], [4.0, -30.0, 7.0, -np.pi / 2], atol=1e-12)
    np.testing.assert_array_equal(out[0, :, 3:], 0.0)
    # env 1: nearest first, absent and padding slots all zero
    np.testing.assert_allclose(out[1, 0, 0], [-1.0, 0.0, 2.0, -0.5])
    np.testing.assert_allclose(out[1, 0, 1], [3.0, 4.0, 1.0, 0.5])
    np.testing.assert_array_equal(out[1, :, 2:], 0.0)


def test_target_blocks_keeps_the_five_nearest():
    rng = np.random.default_rng(7)
    m = 8
    states = np.zeros((1, N_FUTURE + 1, m, 4))
    dist = rng.permutation(np.arange(1, m + 1) * 3.0)
    states[0, :, :, 0] = dist
    states[0, :, :, 2] = dist  # speed tags the target
    present = np.ones((1, N_FUTURE + 1, m), dtype=bool)
    out = target_blocks(np.zeros((1, 2)), np.zeros(1), states, present)
    np.testing.assert_array_equal(out[0, 0, :, 2], np.sort(dist)[:N_TARGETS])
    np.testing.assert_array_equal(out[0, 0, :, 0], np.sort(dist)[:N_TARGETS])


# ---------------------------------------------------------------- PathBatch


def _road(xy: np.ndarray, heading: np.ndarray, curvature: np.ndarray, ds: float, half=1.75, left=5.25, right=1.75):
    n = len(xy)
    return RoadGeometry(
        lanes=("a", "b"),
        ds=ds,
        xy=xy,
        heading=heading,
        curvature=curvature,
        half_width=np.full(n, half),
        clear_left=np.full(n, left),
        clear_right=np.full(n, right),
        boundary=np.full(n, min(left, right)),
        goal_s=(10.0, 20.0),
        goal_half_width=half,
    )


DS = 0.25


def _straight(length=50.0, y0=0.0):
    s = np.arange(0.0, length + 1e-9, DS)
    return _road(np.column_stack([s, np.full_like(s, y0)]), np.zeros_like(s), np.zeros_like(s), DS)


R = 20.0


def _circle(angle=np.pi):
    """CCW quarter-to-half circle of radius R about the origin, starting at (R, 0)."""
    s = np.arange(0.0, R * angle + 1e-9, DS)
    th = s / R
    xy = R * np.column_stack([np.cos(th), np.sin(th)])
    return _road(xy, th + np.pi / 2, np.full_like(s, 1 / R), DS, left=3.0, right=2.0)


def test_pathbatch_straight_project_and_sample():
    pb = PathBatch(1, DS)
    pb.set(0, _straight())
    np.testing.assert_array_equal(pb.goal, [[10.0, 20.0]])
    for x, y in [(0.0, 0.0), (12.3, 1.2), (30.01, -0.7), (49.9, 0.3)]:
        s, lat = pb.project(np.array([[x, y]]))
        assert s[0] == pytest.approx(x, abs=1e-12) and lat[0] == pytest.approx(y, abs=1e-12)
    # the windowed search follows the point along the path
    for x in np.arange(0.0, 50.0, 3.7):
        s, lat = pb.project(np.array([[x, -0.5]]))
        assert s[0] == pytest.approx(x, abs=1e-12) and lat[0] == pytest.approx(-0.5)
    # clipped to the path's ends
    pb.set(0, _straight())
    assert pb.project(np.array([[-3.0, 0.0]]))[0][0] == 0.0
    pb.set(0, _straight())
    assert pb.project(np.array([[60.0, 0.0]]))[0][0] == pytest.approx(50.0)
    at = pb.sample(np.array([[0.0, 2.0, 7.125, 50.0, 80.0, -5.0]]))
    assert at.shape == (1, 6, len(PathBatch.FIELDS))
    np.testing.assert_allclose(at[0, :, 0], [0.0, 2.0, 7.125, 50.0, 50.0, 0.0])
    np.testing.assert_allclose(at[0, :, 1:4], 0.0)
    np.testing.assert_allclose(at[0, :, 4:7], np.tile([1.75, 5.25, 1.75], (6, 1)))


def test_pathbatch_circle_project_and_sample():
    pb = PathBatch(1, DS)
    road = _circle()
    pb.set(0, road)
    rng = np.random.default_rng(3)
    for _ in range(50):
        pb.set(0, road)  # whole-path search
        phi = rng.uniform(0.05, np.pi - 0.05)
        r = R + rng.uniform(-3, 3)
        s, lat = pb.project(np.array([[r * np.cos(phi), r * np.sin(phi)]]))
        assert lat[0] == pytest.approx(R - r, abs=1e-3)  # left (towards the centre) is positive
        assert s[0] == pytest.approx(R * phi, abs=abs(R - r) * DS / (2 * R) + 1e-3)
    s = np.array([[0.0, 1.0, 10.3, 33.33, 62.5]])
    at = pb.sample(s)
    th = s[0] / R
    np.testing.assert_allclose(at[0, :, 0], R * np.cos(th), atol=DS**2 / (8 * R) + 1e-9)
    np.testing.assert_allclose(at[0, :, 1], R * np.sin(th), atol=DS**2 / (8 * R) + 1e-9)
    np.testing.assert_allclose(at[0, :, 2], th + np.pi / 2, atol=1e-12)  # heading is linear in s
    np.testing.assert_allclose(at[0, :, 3], 1 / R)
    np.testing.assert_allclose(at[0, :, 5:7], np.tile([3.0, 2.0], (5, 1)))


def test_pathbatch_several_envs_of_different_length():
    pb = PathBatch(2, DS, capacity=8)  # grows to the longest path
    pb.set(0, _circle(np.pi / 2))
    pb.set(1, _straight(length=60.0, y0=2.0))
    assert pb.data.shape[1] >= 241
    assert pb.n.tolist() == [len(_circle(np.pi / 2).xy), 241]
    s, lat = pb.project(np.array([[(R - 1.0) * np.cos(1.2), (R - 1.0) * np.sin(1.2)], [30.0, 1.0]]))
    assert s[0] == pytest.approx(R * 1.2, abs=1e-2) and lat[0] == pytest.approx(1.0, abs=1e-3)
    assert s[1] == pytest.approx(30.0) and lat[1] == pytest.approx(-1.0)
    # beyond its own end env 0 holds its last sample, though env 1's grid goes further
    at = pb.sample(np.array([[50.0], [50.0]]))
    np.testing.assert_allclose(at[0, 0, :2], pb.data[0, pb.n[0] - 1, :2])
    np.testing.assert_allclose(at[1, 0, :2], [50.0, 2.0])
    assert math.isclose(at[0, 0, 2], np.pi, abs_tol=DS / R)


def test_relative_target_headings_do_not_jump_for_oncoming_traffic():
    """Pure unit test: relative headings lie in [-3pi/4, 5pi/4), so oncoming (pi) and crossing
    (+-pi/2) targets never flip sign between steps as the ego's yaw wobbles."""
    ego_yaw = np.pi / 2 + np.array([-1e-4, 0.0, 1e-4])  # heading north, wobbling
    states = np.zeros((3, 5, 2, 4))
    states[..., 0, 1], states[..., 0, 3] = 10.0, -np.pi / 2  # oncoming, heading south
    states[..., 1, 0], states[..., 1, 3] = 10.0, np.pi  # from the east, heading west
    present = np.ones((3, 5, 2), dtype=bool)
    out = target_blocks(np.zeros((3, 2)), ego_yaw, states, present)
    np.testing.assert_allclose(out[:, 0, 0, 3], np.pi - (ego_yaw - np.pi / 2), atol=1e-12)  # no 2 pi jump
    np.testing.assert_allclose(out[:, 0, 1, 3], np.pi / 2 - (ego_yaw - np.pi / 2), atol=1e-12)
    h = out[..., 3]
    assert np.all((h >= -0.75 * np.pi) & (h < 1.25 * np.pi))


def test_layout_offsets_names_and_mask_from_the_blocks() -> None:
    """A layout built afresh from the blocks (the module's is built at import): offsets, the 129 names
    of ``names()`` in block order, and the dropout of named future blocks."""
    from env.task.observation import BLOCKS, ObservationLayout

    lay = ObservationLayout(BLOCKS)
    sizes = {
        "ego": 4,
        "path": 15,
        "goal": 4,
        "road": 6,
        "targets_now": 20,
        **{f"targets_future_{i}": 20 for i in range(1, 5)},
    }
    starts = np.cumsum([0, *sizes.values()])[:-1]
    assert lay.slices == {n: slice(int(s), int(s) + z) for (n, z), s in zip(sizes.items(), starts, strict=True)}
    assert lay.size == 129
    names = lay.names()
    assert names[:8] == [
        "ego.v", "ego.prev_accel", "ego.prev_steer", "ego.heading", "path[0].x", "path[0].y", "path[0].heading",
        "path[1].x",
    ]  # fmt: skip
    assert names[19:29] == [
        "goal.heading_error", "goal.d_long", "goal.d_lat", "goal.time_remaining", "road.curvature",
        "road.lane_offset", "road.road_left", "road.road_right", "road.lane_left", "road.lane_right",
    ]  # fmt: skip
    assert names[29:33] == ["targets_now[0].x", "targets_now[0].y", "targets_now[0].v", "targets_now[0].heading"]
    assert names[-1] == "targets_future_4[4].heading" and len(set(names)) == 129
    mask = lay.drop_future(np.ones((2, 129), np.float32), np.array([[True, False, False, True], [False] * 4]))
    assert mask.dtype == np.float32 and mask.shape == (2, 129)
    assert mask[0, lay.slices["targets_future_1"]].sum() == 0 and mask[0, lay.slices["targets_future_4"]].sum() == 0
    assert mask[0].sum() == 129 - 40 and mask[1].sum() == 129
    everyone = lay.drop_future(np.ones((2, 129), np.float32), np.ones((1, 4), dtype=bool))  # one row for all envs
    assert everyone[:, lay.slices["targets_future_1"].start :].sum() == 0 and everyone.sum() == 2 * 49
