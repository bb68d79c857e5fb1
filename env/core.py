"""The per-step math of the co-simulation, batched over a leading environment axis.

:class:`JunctionCore` holds the egos (KS1 state), their reference paths and clocks. Given the
targets' look-ahead windows it computes observation, reward and termination for all
environments at once, with no per-vehicle Python loops. The Gymnasium adapter uses it with
E = 1; a vector env can use it with many.

``observe`` is a chain of pure functions: :func:`project` (centre pose onto the reference
path), :func:`observation`, ``_termination`` (the geometry here, the decisions and their order in
``env/termination.py``) and the reward of ``env/reward.py``; it returns a :class:`StepResult`.

For one env (E = 1, or a single ``idx``) ``observe`` and ``apply`` take a path on Python floats
that performs the batched path's IEEE operations: at E = 1 numpy's per-call overhead, not the
arithmetic, would set the step's cost. Its termination and reward call the same helpers as the
batched path. ``tests/test_core.py`` compares the two bit for bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import shapely

from env.collision import corners, outside, rectangles_overlap
from env.config import EnvConfig
from env.coordinates import to_frame, wrap_angle, wrap_angle_float
from env.dynamics import (
    VEHICLE1,
    center_pose,
    constrain_input,
    constrain_input_float,
    scale_action,
    scale_action_float,
    step_ks,
    step_ks_float,
)
from env.observation import LAYOUT, target_blocks, target_blocks_one
from env.reward import terminal_table, total
from env.reward import terms as reward_values
from env.road import PathBatch, RoadGeometry
from env.termination import dynamics_violated, goal_reached, outcome, outcome_one, timed_out

_X, _Y, _HEAD, _CURV, _HALF, _CL, _CR, _BOUND = range(8)  # PathBatch.FIELDS
# where each observation block starts (the layout is declared once, in env/observation.py)
_EGO, _PATH, _GOAL, _ROAD = (LAYOUT.slices[name].start for name in ("ego", "path", "goal", "road"))
_TARGETS = LAYOUT.slices["targets_now"].start
assert [LAYOUT.slices[f"targets_future_{i}"].start for i in range(1, 5)] == [_TARGETS + 20 * i for i in range(1, 5)]


class StepResult(NamedTuple):
    """What :meth:`JunctionCore.observe` returns for E' envs."""

    obs: np.ndarray  #: (E', 129) float32, every future state present
    code: np.ndarray  #: (E',) outcome codes (:data:`env.termination.OUTCOMES`)
    terms: np.ndarray  #: (E', 3) float64 reward terms (:data:`env.reward.TERMS`)
    total: np.ndarray  #: (E',) float64 reward: :func:`env.reward.total` of the terms and the bonus


class Projection(NamedTuple):
    """The egos' centre poses and their projection on the reference path, (E,) each."""

    cx: np.ndarray
    cy: np.ndarray
    yaw: np.ndarray
    s: np.ndarray  #: [m] path arc length of the projection
    lat: np.ndarray  #: [m] lateral offset, left positive
    heading_err: np.ndarray  #: [rad] ego heading minus the path's at the projection, wrapped
    at: np.ndarray  #: (E, 6, F) path samples (PathBatch.FIELDS) at the projection, then the waypoints


def project(paths: PathBatch, x: np.ndarray, e: np.ndarray, offsets: np.ndarray, params) -> Projection:
    """Centre pose of the KS states ``x`` (E, 5) of envs ``e`` and their projection on their paths."""
    cx, cy, yaw = center_pose(x, params)
    s, lat = paths.project(np.stack([cx, cy], axis=-1), e)
    at = paths.sample(s[:, None] + offsets, e)
    return Projection(cx, cy, yaw, s, lat, wrap_angle(yaw - at[:, 0, _HEAD]), at)


def observation(x: np.ndarray, prev_accel: np.ndarray, yaw0: np.ndarray, p: Projection, d_long: np.ndarray,
                d_lat: np.ndarray, time_left: np.ndarray, states: np.ndarray, present: np.ndarray) -> np.ndarray:
    """(E, 129) float32 observation (the layout of :data:`env.observation.LAYOUT`), every future
    state present."""
    cx, cy, yaw, lat, at = p.cx, p.cy, p.yaw, p.lat, p.at
    n_e = len(cx)
    obs = np.empty((n_e, LAYOUT.size), dtype=np.float32)
    obs[:, _EGO] = x[:, 3]
    obs[:, _EGO + 1] = prev_accel
    obs[:, _EGO + 2] = x[:, 2]
    obs[:, _EGO + 3] = wrap_angle(yaw - yaw0)  # relative to the start lane: the cut is a U-turn
    wp = obs[:, _PATH:_PATH + 15].reshape(n_e, 5, 3)
    wp[..., 0], wp[..., 1] = to_frame(at[:, 1:, _X] - cx[:, None], at[:, 1:, _Y] - cy[:, None], yaw[:, None])
    wp[..., 2] = wrap_angle(at[:, 1:, _HEAD] - yaw[:, None])
    half = at[:, 0, _HALF]
    obs[:, _GOAL] = p.heading_err
    obs[:, _GOAL + 1] = d_long
    obs[:, _GOAL + 2] = d_lat
    obs[:, _GOAL + 3] = time_left
    obs[:, _ROAD] = at[:, 0, _CURV]
    obs[:, _ROAD + 1] = lat
    obs[:, _ROAD + 2] = at[:, 0, _CL] - lat
    obs[:, _ROAD + 3] = at[:, 0, _CR] + lat
    obs[:, _ROAD + 4] = half - lat
    obs[:, _ROAD + 5] = half + lat
    obs[:, _TARGETS:] = target_blocks(np.stack([cx, cy], axis=-1), yaw, states, present).reshape(n_e, -1)
    return obs


class JunctionCore:
    def __init__(self, n_envs: int, config: EnvConfig, area, params=VEHICLE1):
        self.cfg, self.params, self.n = config, params, n_envs
        self.area = area
        shapely.prepare(area)
        self.paths = PathBatch(n_envs, config.path_resolution)
        self.x = np.zeros((n_envs, 5))  # KS state at the rear axle
        self.prev_accel = np.zeros(n_envs)
        self.t = np.zeros(n_envs)  # [s] since the episode began
        self.prev_s = np.zeros(n_envs)
        self.prev_lat = np.zeros(n_envs)
        self.tolerance = np.zeros(n_envs)
        self.yaw0 = np.zeros(n_envs)  # [rad] heading of the ego's start lane
        self.size = np.array([params.length, params.width])
        self.offsets = np.concatenate([[0.0], config.waypoint_offsets])
        self._offsets = tuple(self.offsets.tolist())
        self._ego_diag = np.hypot(self.size[0], self.size[1])
        self.table = terminal_table(config.reward)
        self._table = tuple(self.table.tolist())  # the one-env path's: Python floats
        # a footprint corner is at most this far from the centre; with the path-sample spacing and a
        # margin for the projection, envs farther from the road boundary skip the polygon test
        self.offroad_safe = 0.5 * np.hypot(params.length, params.width) + config.path_resolution / 2 + 0.1

    # ------------------------------------------------------------ episodes
    def reset(self, e: int, road: RoadGeometry, ego_s: float, ego_speed: float, tolerance: float) -> None:
        """Start env ``e``'s ego at rest at arc length ``ego_s`` of its reference path."""
        self.paths.set(e, road)
        x, y, h = self.paths.sample(np.array([[ego_s]]), np.array([e]))[0, 0, :3]
        b = self.params.b
        self.x[e] = (x - b * np.cos(h), y - b * np.sin(h), 0.0, ego_speed, wrap_angle(h))
        self.yaw0[e] = self.x[e, 4]
        self.prev_accel[e] = 0.0
        self.t[e] = 0.0
        self.tolerance[e] = tolerance
        self.prev_s[e], self.prev_lat[e] = ego_s, 0.0

    # ------------------------------------------------------------ dynamics
    def apply(self, action: np.ndarray) -> None:
        """Advance every ego by one step; ``action`` (E, 2) in [-1, 1] (clipped; NaN raises)."""
        p = self.params
        if self.n == 1:  # one state: the float paths (numpy call overhead would dominate)
            a = action[0, :2].tolist()
            if len(a) != 2:
                raise ValueError(f"action must have shape (..., 2), got {np.shape(action)}: {action!r}")
            sv, acc = scale_action_float(a[0], a[1], params=p)
            px, py, delta, v, yaw = self.x[0].tolist()
            self.prev_accel[0] = constrain_input_float(delta, v, sv, acc, p)[1]
            self.x[0] = step_ks_float(px, py, delta, v, yaw, sv, acc, self.cfg.step_length, p)
        else:
            u = scale_action(action[:, :2], p)
            self.prev_accel = constrain_input(self.x, u, p)[:, 1]
            self.x = step_ks(self.x, u, self.cfg.step_length, p)
        self.t = self.t + self.cfg.step_length

    def off_road(self, cx, cy, yaw, boundary, lat) -> np.ndarray:
        """True where a corner of the ego's footprint lies outside the drivable area.

        ``boundary`` is the path's distance to the road boundary at the ego's projection and
        ``lat`` the ego's lateral offset. That distance is 1-Lipschitz along the path, so the centre
        is at least ``boundary - ds/2 - |lat|`` from the boundary; envs farther away than the
        footprint's half-diagonal cannot be off the road and skip the polygon test.
        """
        near_edge = boundary - np.abs(lat) <= self.offroad_safe
        result = np.zeros(len(cx), dtype=bool)
        if near_edge.any():
            c = corners(cx[near_edge], cy[near_edge], yaw[near_edge], self.params.length, self.params.width)
            result[near_edge] = np.any(outside(self.area, c), axis=1)
        return result

    # ------------------------------------------------------------ observation
    def observe(self, states: np.ndarray, present: np.ndarray, sizes: np.ndarray, first: bool = False,
                idx: np.ndarray | None = None, bonus: np.ndarray | None = None) -> StepResult:
        """Observation, outcome and reward of the envs ``idx`` (default: all) after a step, or at
        reset (``first``: advancement is zero and time-out cannot fire).

        Args:
            states: (E', N+1, M, 4) targets [x, y, v, heading], now first; present: (E', N+1, M).
            sizes: (E', M, 2) target [length, width].
            bonus: (E',) the curriculum's dropout bonus, added to the total (default: zero).
        """
        if (idx is None and self.n == 1) or (idx is not None and len(idx) == 1):
            k = 0 if idx is None else int(idx[0])
            b = 0.0 if bonus is None else float(bonus[0])
            return self._observe_one(k, states[0], present[0], sizes[0], first, b)
        e = np.arange(self.n) if idx is None else idx
        if bonus is None:
            bonus = np.zeros(len(e))
        x = self.x[e]
        p = project(self.paths, x, e, self.offsets, self.params)
        if first:
            d_long = d_lat = np.zeros(len(e))
        else:
            d_long, d_lat = p.s - self.prev_s[e], np.abs(self.prev_lat[e]) - np.abs(p.lat)
        self.prev_s[e], self.prev_lat[e] = p.s, p.lat
        t = self.t[e]
        obs = observation(x, self.prev_accel[e], self.yaw0[e], p, d_long, d_lat, self.cfg.time_out - t,
                          states, present)
        code = self._termination(e, x, p, t, states, present, sizes, first)
        values = reward_values(self.cfg.reward, self.table, d_long, d_lat, code)
        return StepResult(obs, code, np.stack(values, axis=-1), total(values, bonus))

    def _termination(self, e: np.ndarray, x: np.ndarray, p: Projection, t: np.ndarray, states: np.ndarray,
                     present: np.ndarray, sizes: np.ndarray, first: bool) -> np.ndarray:
        """(E',) outcome codes of envs ``e`` (:func:`env.termination.outcome`); reads, never writes."""
        ego_pose = np.stack([p.cx, p.cy, p.yaw], axis=-1)
        hit = rectangles_overlap(ego_pose, self.size, states[:, 0][..., [0, 1, 3]], sizes)
        collision = np.any(hit & present[:, 0], axis=1)
        off_road = self.off_road(p.cx, p.cy, p.yaw, p.at[:, 0, _BOUND], p.lat)
        dynamics = dynamics_violated(self.prev_accel[e], x[:, 3], x[:, 2], self.params)
        goal_s = self.paths.goal[e]
        goal = goal_reached(p.s, p.lat, p.heading_err, goal_s[:, 0], goal_s[:, 1], self.paths.goal_half_width[e],
                            self.tolerance[e])
        return outcome(collision, off_road, dynamics, goal, timed_out(t, self.cfg.time_out, first))

    def _observe_one(self, k: int, states: np.ndarray, present: np.ndarray, sizes: np.ndarray, first: bool,
                     bonus: float) -> StepResult:
        """:meth:`observe` of env ``k`` alone: the same IEEE operations on Python floats, since at
        E = 1 numpy's per-call overhead would dominate the step. Termination and reward call the
        same helpers of env/termination.py and env/reward.py as the batched path.
        ``tests/test_core.py`` checks that it equals the batched path bit for bit."""
        p, cfg = self.params, self.cfg
        px, py, steer, v, yaw = self.x[k].tolist()
        c, s_ = math.cos(yaw), math.sin(yaw)
        cx, cy = px + p.b * c, py + p.b * s_
        s, lat = self.paths.project_point(cx, cy, k)
        at = self.paths.sample_point(s, self._offsets, k)  # the projection, then the waypoints
        here = at[0]
        heading_err = wrap_angle_float(yaw - here[_HEAD])
        if first:
            d_long = d_lat = 0.0
        else:
            d_long, d_lat = s - float(self.prev_s[k]), abs(float(self.prev_lat[k])) - abs(lat)
        self.prev_s[k], self.prev_lat[k] = s, lat
        t = float(self.t[k])
        accel = float(self.prev_accel[k])
        head = [v, accel, steer, wrap_angle_float(yaw - float(self.yaw0[k]))]
        for w in at[1:]:
            dx, dy = w[_X] - cx, w[_Y] - cy
            head += (c * dx + s_ * dy, -s_ * dx + c * dy, wrap_angle_float(w[_HEAD] - yaw))
        half = here[_HALF]
        head += (heading_err, d_long, d_lat, cfg.time_out - t,
                 here[_CURV], lat, here[_CL] - lat, here[_CR] + lat, half - lat, half + lat)
        blocks, d2 = target_blocks_one(cx, cy, yaw, c, s_, states, present)
        obs = np.empty((1, LAYOUT.size), dtype=np.float32)
        obs[0, :_TARGETS] = head
        obs[0, _TARGETS:] = blocks.reshape(-1)

        # termination: the geometry here, the decisions in env/termination.py
        reach = 0.5 * (self._ego_diag + np.hypot(sizes[:, 0], sizes[:, 1]))
        collision = False
        if ((d2 <= reach * reach) & present[0]).any():  # bounding circles meet: the axis test
            ego_pose = np.array([[cx, cy, yaw]])
            hit = rectangles_overlap(ego_pose, self.size, states[None, 0][..., [0, 1, 3]], sizes[None])
            collision = bool(np.any(hit[0] & present[0]))
        off_road = False
        if here[_BOUND] - abs(lat) <= self.offroad_safe:
            hl, hw = p.length / 2.0, p.width / 2.0
            xs, ys = [], []
            for lx, ly in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)):  # the order of corners()
                xs.append(cx + c * lx - s_ * ly)
                ys.append(cy + s_ * lx + c * ly)
            off_road = not shapely.contains_xy(self.area, xs, ys).all()
        goal_s = self.paths.goal[k].tolist()
        goal = goal_reached(s, lat, heading_err, goal_s[0], goal_s[1], float(self.paths.goal_half_width[k]),
                            float(self.tolerance[k]))
        code = outcome_one(collision, off_road, dynamics_violated(accel, v, steer, p), goal,
                           timed_out(t, cfg.time_out, first))
        values = reward_values(cfg.reward, self._table, d_long, d_lat, code)
        return StepResult(obs, np.array([code]), np.array([values]), np.array([total(values, bonus)]))
