"""The paper's 129-value observation (Table I), declared once as named blocks.

Offsets, the Box space and dropout all derive from :data:`LAYOUT`. Empty target slots (fewer
than 5 targets, a target not yet departed or gone from the network) are all zeros, the same
value dropout writes: zero means "no information". A real target is never exactly at the
ego's position with zero speed and heading, so the two cannot be confused.

All functions work on arrays with a leading environment axis ``E``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Block:
    name: str
    size: int
    doc: str


N_FUTURE = 4
N_TARGETS = 5
TARGET_FIELDS = 4  # x, y, v, heading

BLOCKS: tuple[Block, ...] = (
    Block("ego", 4, "v [m/s], previous acceleration [m/s^2], steering angle [rad], heading from the start lane [rad]"),
    Block("path", 15, "5 reference-path waypoints (x [m], y [m], heading [rad]) in the ego frame"),
    Block("goal", 4, "heading error to the path [rad], longitudinal and lateral advancement [m], time remaining [s]"),
    Block("road", 6, "curvature [1/m], lane-centre offset [m], distance to left/right road and lane boundary [m]"),
    Block(
        "targets_now",
        N_TARGETS * TARGET_FIELDS,
        "5 nearest targets now: (x, y, v, heading) in the ego frame, heading in [-3pi/4, 5pi/4)",
    ),
    *(
        Block(f"targets_future_{i}", N_TARGETS * TARGET_FIELDS, f"the same targets {i} step(s) ahead (0.1 s each)")
        for i in range(1, N_FUTURE + 1)
    ),
)


class ObservationLayout:
    """Offsets of the named blocks in the flat observation vector."""

    def __init__(self, blocks: tuple[Block, ...] = BLOCKS):
        self.blocks = blocks
        self.slices: dict[str, slice] = {}
        start = 0
        for b in blocks:
            self.slices[b.name] = slice(start, start + b.size)
            start += b.size
        self.size = start
        futures = [self.slices[f"targets_future_{i}"] for i in range(1, N_FUTURE + 1)]
        self._future_start = futures[0].start
        assert all(a.stop == b.start for a, b in itertools.pairwise(futures)) and futures[-1].stop == start

    def view(self, obs: np.ndarray, name: str) -> np.ndarray:
        return obs[..., self.slices[name]]

    def drop_future(self, obs: np.ndarray, drop: np.ndarray) -> np.ndarray:
        """Zero, in place, future state i of every target where ``drop[e, i-1]`` (obs (E, size),
        drop (E, N) or (1, N) for all envs); returns ``obs``."""
        if drop.all():  # no curriculum, or evaluation: the future blocks end the vector
            obs[:, self._future_start :] = 0.0
            return obs
        for i, sel in enumerate(drop.T):
            if sel.all():
                obs[:, self.slices[f"targets_future_{i + 1}"]] = 0.0
            elif sel.any():
                obs[sel, self.slices[f"targets_future_{i + 1}"]] = 0.0
        return obs

    def observed(self, obs: np.ndarray) -> np.ndarray:
        """Which entries of ``obs`` (..., size) carry information: every ego, path, goal and road
        entry, and the 4 values of a target slot unless all four are zero (an empty slot or a
        dropped future state; see the module docstring). The normaliser of the training code
        leaves the others at exactly 0 (:mod:`train.normalize`)."""
        obs = np.asarray(obs)
        start = self.slices["targets_now"].start
        lead = obs.shape[:-1]
        slots = obs[..., start:].reshape(*lead, -1, TARGET_FIELDS)
        live = np.repeat(np.any(slots != 0.0, axis=-1), TARGET_FIELDS, axis=-1)
        return np.concatenate([np.ones((*lead, start), dtype=bool), live], axis=-1)

    def names(self) -> list[str]:
        """One name per entry, e.g. ``targets_future_2[3].v`` (for docs and debugging)."""
        fields = {
            "ego": ("v", "prev_accel", "prev_steer", "heading"),
            "goal": ("heading_error", "d_long", "d_lat", "time_remaining"),
            "road": ("curvature", "lane_offset", "road_left", "road_right", "lane_left", "lane_right"),
        }
        out = []
        for b in self.blocks:
            if b.name in fields:
                out += [f"{b.name}.{f}" for f in fields[b.name]]
            elif b.name == "path":
                out += [f"path[{k}].{f}" for k in range(5) for f in ("x", "y", "heading")]
            else:
                out += [f"{b.name}[{k}].{f}" for k in range(N_TARGETS) for f in ("x", "y", "v", "heading")]
        return out


LAYOUT = ObservationLayout()
assert LAYOUT.size == 129, LAYOUT.size
