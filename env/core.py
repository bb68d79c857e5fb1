"""The per-step math of the co-simulation, batched over a leading environment axis.

:class:`JunctionCore` holds the egos (KS1 state), their reference paths and clocks. Given the
targets' look-ahead windows it computes observation, reward and termination for all
environments at once, with no per-vehicle Python loops. The Gymnasium adapter uses it with
E = 1; a vector env can use it with many.

For one env (E = 1, or a single ``idx``) ``observe`` and ``apply`` take a path on Python floats
that performs the batched path's IEEE operations: at E = 1 numpy's per-call overhead, not the
arithmetic, would set the step's cost. ``tests/test_core.py`` compares the two bit for bit.
"""

from __future__ import annotations

import math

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
    friction_violation,
    scale_action,
    scale_action_float,
    step_ks,
    step_ks_float,
)
from env.observation import LAYOUT, target_blocks, target_blocks_one
from env.reward import reward_terms, terminal_table
from env.road import PathBatch, RoadGeometry
from env.termination import goal_reached, outcome

_X, _Y, _HEAD, _CURV, _HALF, _CL, _CR, _BOUND = range(8)  # PathBatch.FIELDS
# where each observation block starts (the layout is declared once, in env/observation.py)
_EGO, _PATH, _GOAL, _ROAD = (LAYOUT.slices[name].start for name in ("ego", "path", "goal", "road"))
_TARGETS = LAYOUT.slices["targets_now"].start
assert [LAYOUT.slices[f"targets_future_{i}"].start for i in range(1, 5)] == [_TARGETS + 20 * i for i in range(1, 5)]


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
                idx: np.ndarray | None = None):
        """Observation, outcome and reward terms of the envs ``idx`` (default: all) after a step,
        or at reset (``first``: advancement is zero and time-out cannot fire).

        Args:
            states: (E', N+1, M, 4) targets [x, y, v, heading], now first; present: (E', N+1, M).
            sizes: (E', M, 2) target [length, width].

        Returns:
            obs (E', 129) float32 with every future state present, code (E',) outcome codes,
            terms (E', 3) reward terms.
        """
        if idx is None and self.n == 1:
            return self._observe_one(0, states[0], present[0], sizes[0], first)
        if idx is not None and len(idx) == 1:
            return self._observe_one(int(idx[0]), states[0], present[0], sizes[0], first)
        e = np.arange(self.n) if idx is None else idx
        x = self.x[e]
        n_e = len(e)
        cx, cy, yaw = center_pose(x, self.params)
        xy = np.stack([cx, cy], axis=-1)
        s, lat = self.paths.project(xy, e)
        at = self.paths.sample(s[:, None] + self.offsets, e)  # (E, 6, F): the projection, then waypoints
        head_s, curv, half, cl, cr = at[:, 0, _HEAD], at[:, 0, _CURV], at[:, 0, _HALF], at[:, 0, _CL], at[:, 0, _CR]
        heading_err = wrap_angle(yaw - head_s)
        if first:
            d_long = d_lat = np.zeros(n_e)
        else:
            d_long, d_lat = s - self.prev_s[e], np.abs(self.prev_lat[e]) - np.abs(lat)
        self.prev_s[e], self.prev_lat[e] = s, lat
        t = self.t[e]

        obs = np.empty((n_e, LAYOUT.size), dtype=np.float32)
        obs[:, _EGO] = x[:, 3]
        obs[:, _EGO + 1] = self.prev_accel[e]
        obs[:, _EGO + 2] = x[:, 2]
        obs[:, _EGO + 3] = wrap_angle(yaw - self.yaw0[e])  # relative to the start lane: the cut is a U-turn
        wp = obs[:, _PATH:_PATH + 15].reshape(n_e, 5, 3)
        wp[..., 0], wp[..., 1] = to_frame(at[:, 1:, _X] - cx[:, None], at[:, 1:, _Y] - cy[:, None], yaw[:, None])
        wp[..., 2] = wrap_angle(at[:, 1:, _HEAD] - yaw[:, None])
        obs[:, _GOAL] = heading_err
        obs[:, _GOAL + 1] = d_long
        obs[:, _GOAL + 2] = d_lat
        obs[:, _GOAL + 3] = self.cfg.time_out - t
        obs[:, _ROAD] = curv
        obs[:, _ROAD + 1] = lat
        obs[:, _ROAD + 2] = cl - lat
        obs[:, _ROAD + 3] = cr + lat
        obs[:, _ROAD + 4] = half - lat
        obs[:, _ROAD + 5] = half + lat
        obs[:, _TARGETS:] = target_blocks(xy, yaw, states, present).reshape(n_e, -1)

        # termination
        ego_pose = np.stack([cx, cy, yaw], axis=-1)
        hit = rectangles_overlap(ego_pose, self.size, states[:, 0][..., [0, 1, 3]], sizes)
        collision = np.any(hit & present[:, 0], axis=1)
        off_road = self.off_road(cx, cy, yaw, at[:, 0, _BOUND], lat)
        dynamics = friction_violation(x, self.prev_accel[e], self.params)
        goal = goal_reached(s, lat, heading_err, self.paths.goal[e], self.paths.goal_half_width[e], self.tolerance[e])
        time_out = np.full(n_e, False) if first else t >= self.cfg.time_out - 1e-9
        code = outcome(collision, off_road, dynamics, goal, time_out)
        return obs, code, reward_terms(self.cfg.reward, self.table, d_long, d_lat, code)

    def _observe_one(self, k: int, states: np.ndarray, present: np.ndarray, sizes: np.ndarray, first: bool):
        """:meth:`observe` of env ``k`` alone: the same IEEE operations on Python floats, since at
        E = 1 numpy's per-call overhead would dominate the step. ``tests/test_core.py`` checks
        that it equals the batched path bit for bit."""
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

        # termination (the same tests as observe(), in the same order)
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
        # numpy's tan, not math.tan: with numpy's SIMD loops they differ in the last bit (sin, cos
        # and sqrt agree; tests/test_observation.py checks the conversions that rely on it)
        lateral = v * (v / p.wheelbase * float(np.tan(steer)))
        dynamics = accel * accel + lateral * lateral > p.a_max**2
        goal_s = self.paths.goal[k]
        goal = (float(goal_s[0]) <= s <= float(goal_s[1]) and abs(lat) <= float(self.paths.goal_half_width[k])
                and abs(heading_err) <= float(self.tolerance[k]))
        time_out = not first and t >= cfg.time_out - 1e-9
        code = next((i for i, flag in enumerate((collision, off_road, dynamics, goal, time_out), 1) if flag), 0)
        r = cfg.reward
        terms = np.array([[r.rho_long * d_long, r.rho_lat * d_lat, self.table[code]]])
        return obs, np.array([code]), terms
