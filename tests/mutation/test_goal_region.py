"""The CommonRoad goal check (``JunctionCore._in_goal_region``) by hand: the ego's centre, not its rear
axle, inside the goal polygon, not merely its bounding box; the strict goal's time and speed windows
inclusive at both ends. Pure unit test of the core (no SUMO): the mutation run's survivors there.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from env.physics.dynamics import VEHICLE1
from env.task.config import EnvConfig
from env.task.core import JunctionCore

#: an L: its bounding box [0, 10] x [0, 10] holds the empty corner [5, 10] x [5, 10]
GOAL = Polygon([(0, 0), (10, 0), (10, 5), (5, 5), (5, 10), (0, 10)])
B = VEHICLE1.b  # [m] rear axle to centre


def _core(n: int) -> JunctionCore:
    return JunctionCore(n, EnvConfig(), box(-100, -100, 100, 100))


def _check(centres, headings, t=0.0, v=5.0, steer=0.3, windows=(None, None)) -> list[bool]:
    """Egos with their centres at ``centres`` [(x, y)] and ``headings`` [rad]; the rear axle is placed
    b behind each centre, the steering angle is ``steer`` (so the state's columns differ)."""
    n = len(centres)
    core = _core(n)
    for e in range(n):
        core.set_goal_region(e, GOAL, *windows)
        (cx, cy), h = centres[e], headings[e]
        core.x[e] = (cx - B * math.cos(h), cy - B * math.sin(h), steer, v, h)
        core.t[e] = t
    return core._in_goal_region(np.arange(n)).tolist()


def test_the_centre_decides_not_the_rear_axle():
    # heading north: the rear axle is b below the centre; centre inside, axle outside, and the reverse
    got = _check([(2.0, 0.5), (2.0, -0.5), (7.0, 4.5), (7.0, 6.0)], [math.pi / 2, math.pi / 2, 0.0, -math.pi / 2])
    assert got == [True, False, True, False]
    # heading east: the axle is b to the left of the centre
    assert _check([(0.5, 2.0), (-0.5, 2.0)], [0.0, 0.0]) == [True, False]


def test_the_polygon_not_its_bounding_box():
    got = _check([(7.5, 7.5), (2.5, 7.5), (7.5, 2.5), (9.99, 9.99), (10.01, 2.0), (2.0, 10.01)], [0.3] * 6)
    assert got == [False, True, True, False, False, False]


def test_the_bounding_box_edges_on_each_side():
    eps = 1e-6
    inside = [(eps, 2.0), (2.0, eps), (10 - eps, 2.0), (2.0, 10 - eps)]
    outside = [(-eps, 2.0), (2.0, -eps), (10 + eps, 2.0), (2.0, 10 + eps)]
    assert _check(inside + outside, [1.0] * 8) == [True] * 4 + [False] * 4


@pytest.mark.parametrize(
    ("t", "v", "want"),
    [
        (14.6, 5.0, True),  # the time window's start, inclusive
        (14.6 - 1e-9, 5.0, True),  # within the tolerance below it
        (14.6 - 1e-6, 5.0, False),
        (14.7, 5.0, True),  # its end, inclusive
        (14.7 + 1e-9, 5.0, True),
        (14.7 + 1e-6, 5.0, False),
        (14.65, 2.0, True),  # the speed window's ends, inclusive
        (14.65, 8.0, True),
        (14.65, 2.0 - 1e-9, False),
        (14.65, 8.0 + 1e-9, False),
    ],
)
def test_strict_windows_are_inclusive(t, v, want):
    got = _check([(2.0, 2.0)], [0.0], t=t, v=v, windows=((14.6, 14.7), (2.0, 8.0)))
    assert got == [want]


def test_the_windows_read_time_and_speed_not_other_state_columns():
    # speed 5 in the window [4, 6]; heading 7 and steering 0.3 outside it: only the speed column passes
    assert _check([(2.0, 2.0)], [7.0], t=1.0, v=5.0, windows=((0.5, 1.5), (4.0, 6.0))) == [True]
    assert _check([(2.0, 2.0)], [5.0], t=1.0, v=7.0, windows=((0.5, 1.5), (4.0, 6.0))) == [False]


def test_without_windows_any_time_and_speed_count():
    assert _check([(2.0, 2.0)] * 2, [0.0, 0.0], t=1e6, v=-13.9) == [True, True]


def test_envs_are_checked_each_against_its_own_region():
    core = _core(3)
    core.set_goal_region(0, GOAL)
    core.set_goal_region(1, box(50, 50, 60, 60), (0.0, 1.0), (0.0, 10.0))
    core.set_goal_region(2, GOAL, (5.0, 6.0), None)
    for e, (cx, cy) in enumerate([(2.0, 2.0), (55.0, 55.0), (2.0, 2.0)]):
        core.x[e] = (cx - B, cy, 0.0, 3.0, 0.0)
    core.t[:] = (0.5, 0.5, 0.5)
    assert core._in_goal_region(np.array([0, 1, 2])).tolist() == [True, True, False]
    assert core._in_goal_region(np.array([2, 1])).tolist() == [False, True]
    assert core.goal_bounds[1].tolist() == [50.0, 50.0, 60.0, 60.0]
    assert core.goal_window[2].tolist() == [5.0, 6.0, -np.inf, np.inf]
