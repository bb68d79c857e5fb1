"""Array-level calls of single compiled kernels, for tests only (the product calls them inside
the fused kernels): a rectangle against rectangles, the target blocks of E envs, and the rotation
into a frame that the observation's target and waypoint values use."""

from __future__ import annotations

import numpy as np

from env.physics import kernels
from env.task.observation import N_TARGETS, TARGET_FIELDS


def rectangles_overlap(a_pose: np.ndarray, a_size: np.ndarray, b_pose: np.ndarray, b_size: np.ndarray) -> np.ndarray:
    """(E, M) :func:`env.physics.kernels.overlap_one` of rectangle a (E, 3) [x, y, yaw] of size (2,) or
    (E, 2) [length, width] against rectangles b (E, M, 3) of sizes (E, M, 2); touching counts."""
    a_size = np.broadcast_to(a_size, (*np.shape(a_pose)[:-1], 2))
    out = np.empty(np.shape(b_pose)[:-1], dtype=bool)
    for e, j in np.ndindex(out.shape):
        out[e, j] = kernels.overlap_one(*map(float, (*a_pose[e], *a_size[e], *b_pose[e, j], *b_size[e, j])))
    return out


def target_blocks(ego_xy: np.ndarray, ego_yaw: np.ndarray, states: np.ndarray, present: np.ndarray) -> np.ndarray:
    """(E, N+1, 5, 4) :func:`env.physics.kernels.target_block_one` of each env: per time the 5 nearest
    (by current distance) targets in the ego frame, absent entries zero."""
    states = np.ascontiguousarray(states, dtype=np.float64)
    present = np.ascontiguousarray(present, dtype=np.bool_)
    out = np.empty((*states.shape[:2], N_TARGETS, TARGET_FIELDS))
    d2 = np.empty(states.shape[2])
    for e in range(states.shape[0]):
        kernels.target_block_one(
            float(ego_xy[e, 0]), float(ego_xy[e, 1]), float(ego_yaw[e]), states[e], present[e], out[e], d2
        )
    return out


def to_frame(dx, dy, yaw):
    """Rotate world offsets (dx, dy) into a frame with heading ``yaw`` (broadcasting)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return c * dx + s * dy, -s * dx + c * dy
