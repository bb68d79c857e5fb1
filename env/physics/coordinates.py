"""The one place where SUMO's frame meets ours.

SUMO reports a vehicle's position at its front bumper and its angle in compass degrees
(0 = north, clockwise). We use the vehicle's centre and radians counter-clockwise from +x.
"""

from __future__ import annotations

import math

import numpy as np

from env.physics import kernels


def sumo_angle_to_heading(angle_deg: np.ndarray | float) -> np.ndarray | float:
    """Compass degrees (clockwise from north) -> radians CCW from +x, wrapped to (-pi, pi]."""
    return wrap_angle(np.pi / 2 - np.deg2rad(angle_deg))


def sumo_to_centre(x: float, y: float, angle_deg: float, length: float) -> tuple[float, float, float]:
    """One vehicle, on Python floats: SUMO's front bumper and compass angle -> centre [m] and
    heading [rad], with the same IEEE operations as :func:`sumo_angle_to_heading` and
    :func:`front_to_centre` (numpy's per-call overhead would dominate for a few vehicles)."""
    heading = kernels.wrap(math.pi / 2 - math.radians(angle_deg))
    half = 0.5 * length
    return x - half * math.cos(heading), y - half * math.sin(heading), heading


def heading_to_sumo_angle(heading: np.ndarray | float) -> np.ndarray | float:
    """Radians CCW from +x -> compass degrees in [0, 360)."""
    return np.mod(90.0 - np.rad2deg(heading), 360.0)


def front_to_centre(x, y, heading, length):
    """SUMO's front-bumper position -> the vehicle centre [m]."""
    return x - 0.5 * length * np.cos(heading), y - 0.5 * length * np.sin(heading)


def centre_to_front(x, y, heading, length):
    """The vehicle centre -> SUMO's front-bumper position [m]."""
    return x + 0.5 * length * np.cos(heading), y + 0.5 * length * np.sin(heading)


def wrap_angle(a):
    """Wrap to (-pi, pi] (arrays of any shape; the kernels' scalar form is :func:`env.physics.kernels.wrap`)."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


#: Lower end of the range target headings relative to the ego are reported in, [-3pi/4, 5pi/4):
#: the cut of the angle sits away from oncoming (pi) and crossing (+-pi/2) traffic, so that the
#: most common relative headings never jump by 2 pi between steps.
RELATIVE_HEADING_MIN = kernels.RELATIVE_HEADING_MIN


def wrap_from(a, lo):
    """Wrap to [lo, lo + 2 pi)."""
    return lo + np.mod(a - lo, 2 * np.pi)
