"""Footprints, separating-axis collision and the off-road test, batched over environments.

The overlap test is the kernel :func:`env.physics.kernels.overlap_one`; the off-road test is shapely's
point-in-polygon against the drivable area.
"""

from __future__ import annotations

import numpy as np
import shapely


def corners(cx, cy, yaw, length, width) -> np.ndarray:
    """Corners (..., 4, 2) of rectangles centred at (cx, cy) with heading ``yaw`` [rad]."""
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = np.asarray(length) / 2.0, np.asarray(width) / 2.0
    sx = np.array([1.0, 1.0, -1.0, -1.0])
    sy = np.array([1.0, -1.0, -1.0, 1.0])
    lx = np.multiply.outer(hl, sx) if np.ndim(hl) else hl * sx
    ly = np.multiply.outer(hw, sy) if np.ndim(hw) else hw * sy
    x = np.asarray(cx)[..., None] + np.asarray(c)[..., None] * lx - np.asarray(s)[..., None] * ly
    y = np.asarray(cy)[..., None] + np.asarray(s)[..., None] * lx + np.asarray(c)[..., None] * ly
    return np.stack([x, y], axis=-1)


def outside(area, pts: np.ndarray) -> np.ndarray:
    """(E, K) True where points (E, K, 2) lie outside the (prepared) polygon ``area``."""
    return ~shapely.contains_xy(area, pts[..., 0], pts[..., 1])
