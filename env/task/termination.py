"""Episode outcomes: plain values in, a reason out (no Gym, no SUMO).

This module owns the outcomes, their order and every test that decides one: the goal test, the
time-out, the friction check (collision and off-road are geometry, decided by their overlap
tests in ``env/physics/kernels.py`` and ``env/physics/collision.py``). The helpers take Python floats or numpy
arrays alike.
"""

from __future__ import annotations

import numpy as np

#: Outcome codes; a lower code wins when several happen in one step.
OUTCOMES = ("none", "collision", "off_road", "dynamics", "goal", "time_out")
CODE = {name: i for i, name in enumerate(OUTCOMES)}
#: [s] the clock sums step lengths in floating point; the time-out fires when it is this close
TIME_EPS = 1e-9


def outcome(
    collision: np.ndarray, off_road: np.ndarray, dynamics: np.ndarray, goal: np.ndarray, time_out: np.ndarray
) -> np.ndarray:
    """(E,) outcome codes: 0 = running, else the first true of collision, off-road, dynamics
    violation, goal, time-out (the order of :data:`OUTCOMES`)."""
    flags = np.stack([np.zeros_like(goal), collision, off_road, dynamics, goal, time_out], axis=-1)
    flags[..., 0] = ~flags[..., 1:].any(axis=-1)
    return np.argmax(flags, axis=-1)


def goal_reached(s, lat, heading_error, start, end, half_width, tolerance):
    """Inside the goal stretch (path arc length ``start`` .. ``end`` and lateral offset within
    ``half_width``) with the heading error within ``tolerance``; floats or (E,) arrays."""
    return (s >= start) & (s <= end) & (abs(lat) <= half_width) & (abs(heading_error) <= tolerance)


def timed_out(t, time_out: float, first: bool):
    """The clock ``t`` [s] has reached ``time_out``; never at reset (``first``). Floats or arrays."""
    return (not first) & (t >= time_out - TIME_EPS)


def dynamics_violated(accel, v, steer, params):
    """Friction circle: ``accel**2 + (v * yaw_rate)**2 > a_max**2`` with the KS yaw rate
    ``v / wheelbase * tan(steer)`` (as :func:`env.physics.dynamics.friction_violation`); floats or arrays.

    numpy's tan for floats too, so that a float and an array give the same answer.
    """
    lateral = v * (v / params.wheelbase * np.tan(steer))
    return accel * accel + lateral * lateral > params.a_max**2
