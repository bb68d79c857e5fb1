"""Footprints, separating-axis collision and the off-road test, batched over environments."""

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


def rectangles_overlap(a_pose: np.ndarray, a_size: np.ndarray, b_pose: np.ndarray, b_size: np.ndarray) -> np.ndarray:
    """Separating-axis test of rectangle a against rectangles b.

    Pairs whose bounding circles are apart are decided without the axis test.

    Args:
        a_pose: (E, 3) [x, y, yaw]; a_size: (2,) or (E, 2) [length, width].
        b_pose: (E, M, 3); b_size: (E, M, 2).

    Returns:
        (E, M) bool, True where the rectangles overlap (touching counts).
    """
    a_size = np.broadcast_to(a_size, (*a_pose.shape[:-1], 2))
    dx = b_pose[..., 0] - a_pose[:, None, 0]
    dy = b_pose[..., 1] - a_pose[:, None, 1]
    reach = 0.5 * (np.hypot(a_size[:, 0], a_size[:, 1])[:, None] + np.hypot(b_size[..., 0], b_size[..., 1]))
    near = dx * dx + dy * dy <= reach * reach
    if not near.any():
        return near
    ca, sa = np.cos(a_pose[:, None, 2]), np.sin(a_pose[:, None, 2])
    cb, sb = np.cos(b_pose[..., 2]), np.sin(b_pose[..., 2])
    la, wa = a_size[:, None, 0] / 2, a_size[:, None, 1] / 2
    lb, wb = b_size[..., 0] / 2, b_size[..., 1] / 2
    cab = np.abs(ca * cb + sa * sb)  # |cos(yb - ya)|
    sab = np.abs(sa * cb - ca * sb)  # |sin(yb - ya)|
    # on a's axes (u_a, v_a): a's half extents are la, wa; b's are lb*cab + wb*sab, lb*sab + wb*cab
    sep_ua = np.abs(dx * ca + dy * sa) > la + lb * cab + wb * sab
    sep_va = np.abs(-dx * sa + dy * ca) > wa + lb * sab + wb * cab
    sep_ub = np.abs(dx * cb + dy * sb) > lb + la * cab + wa * sab
    sep_vb = np.abs(-dx * sb + dy * cb) > wb + la * sab + wa * cab
    return near & ~(sep_ua | sep_va | sep_ub | sep_vb)


def outside(area, pts: np.ndarray) -> np.ndarray:
    """(E, K) True where points (E, K, 2) lie outside the (prepared) polygon ``area``."""
    return ~shapely.contains_xy(area, pts[..., 0], pts[..., 1])
