"""Episode outcomes: plain values in, a reason out (no Gym, no SUMO)."""

from __future__ import annotations

import numpy as np

#: Outcome codes; a lower code wins when several happen in one step.
OUTCOMES = ("none", "collision", "off_road", "dynamics", "goal", "time_out")
CODE = {name: i for i, name in enumerate(OUTCOMES)}


def outcome(collision: np.ndarray, off_road: np.ndarray, dynamics: np.ndarray, goal: np.ndarray,
            time_out: np.ndarray) -> np.ndarray:
    """(E,) outcome codes: 0 = running, else the first true of collision, off-road, dynamics
    violation, goal, time-out."""
    flags = np.stack([np.zeros_like(goal), collision, off_road, dynamics, goal, time_out], axis=-1)
    flags[..., 0] = ~flags[..., 1:].any(axis=-1)
    return np.argmax(flags, axis=-1)


def goal_reached(s: np.ndarray, lat: np.ndarray, heading_error: np.ndarray, goal_s: np.ndarray,
                 goal_half_width: np.ndarray, tolerance: np.ndarray) -> np.ndarray:
    """Inside the goal stretch (path arc length and lane width) with heading within tolerance."""
    inside = (s >= goal_s[:, 0]) & (s <= goal_s[:, 1]) & (np.abs(lat) <= goal_half_width)
    return inside & (np.abs(heading_error) <= tolerance)
