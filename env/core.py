"""The per-step math of the co-simulation, batched over a leading environment axis.

:class:`JunctionCore` holds the egos (KS1 state), their reference paths and clocks. Given the
targets' look-ahead windows it computes observation, reward and termination for all
environments at once, with no per-vehicle Python loops. The Gymnasium adapter uses it with
E = 1; a vector env can use it with many.
"""

from __future__ import annotations

import numpy as np
import shapely

from env.collision import corners, outside, rectangles_overlap
from env.config import EnvConfig
from env.coordinates import to_frame, wrap_angle
from env.dynamics import VEHICLE1, center_pose, scale_action, step_ks
from env.observation import LAYOUT, N_FUTURE, target_blocks
from env.reward import reward_terms, terminal_table
from env.road import PathBatch, RoadGeometry
from env.termination import CODE, goal_reached, outcome

_X, _Y, _HEAD, _CURV, _HALF, _CL, _CR = range(7)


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
        self.size = np.array([params.length, params.width])
        self.offsets = np.concatenate([[0.0], config.waypoint_offsets])
        self.table = terminal_table(config.reward)

    # ------------------------------------------------------------ episodes
    def reset(self, e: int, road: RoadGeometry, ego_s: float, ego_speed: float, tolerance: float) -> None:
        """Start env ``e``'s ego at rest at arc length ``ego_s`` of its reference path."""
        self.paths.set(e, road)
        x, y, h = self.paths.sample(np.full((self.n, 1), ego_s))[e, 0, :3]
        b = self.params.b
        self.x[e] = (x - b * np.cos(h), y - b * np.sin(h), 0.0, ego_speed, wrap_angle(h))
        self.prev_accel[e] = 0.0
        self.t[e] = 0.0
        self.tolerance[e] = tolerance
        self.prev_s[e], self.prev_lat[e] = ego_s, 0.0

    # ------------------------------------------------------------ dynamics
    def apply(self, action: np.ndarray) -> None:
        """Advance every ego by one step; ``action`` (E, 2) in [-1, 1] (clipped; NaN raises)."""
        u = scale_action(action[:, :2], self.params)
        v0 = self.x[:, 3].copy()
        if self.n == 1:  # step_ks has a scalar fast path for one state
            self.x = step_ks(self.x[0], u[0], self.cfg.step_length, self.params)[None]
        else:
            self.x = step_ks(self.x, u, self.cfg.step_length, self.params)
        self.prev_accel = (self.x[:, 3] - v0) / self.cfg.step_length  # effective, after constraints
        self.t = self.t + self.cfg.step_length

    # ------------------------------------------------------------ observation
    def observe(self, states: np.ndarray, present: np.ndarray, sizes: np.ndarray, first: np.ndarray | None = None):
        """Observation, outcome and reward terms of every env after a step (or at reset).

        Args:
            states: (E, N+1, M, 4) targets [x, y, v, heading], now first; present: (E, N+1, M).
            sizes: (E, M, 2) target [length, width].
            first: (E,) bool, True at reset (advancement is zero).

        Returns:
            obs (E, 129) float32 with every future state present, code (E,) outcome codes,
            terms (E, 3) reward terms, info dict of arrays.
        """
        cx, cy, yaw = center_pose(self.x, self.params)
        xy = np.stack([cx, cy], axis=-1)
        s, lat = self.paths.project(xy)
        at = self.paths.sample(s[:, None] + self.offsets)  # (E, 6, F): the projection, then waypoints
        head_s, curv, half, cl, cr = at[:, 0, _HEAD], at[:, 0, _CURV], at[:, 0, _HALF], at[:, 0, _CL], at[:, 0, _CR]
        heading_err = wrap_angle(yaw - head_s)
        if first is None:
            d_long, d_lat = s - self.prev_s, np.abs(self.prev_lat) - np.abs(lat)
        else:
            d_long = np.where(first, 0.0, s - self.prev_s)
            d_lat = np.where(first, 0.0, np.abs(self.prev_lat) - np.abs(lat))
        self.prev_s, self.prev_lat = s, lat

        obs = np.empty((self.n, LAYOUT.size), dtype=np.float32)
        obs[:, 0] = self.x[:, 3]
        obs[:, 1] = self.prev_accel
        obs[:, 2] = self.x[:, 2]
        obs[:, 3] = wrap_angle(yaw)
        wp = obs[:, 4:19].reshape(self.n, 5, 3)
        wp[..., 0], wp[..., 1] = to_frame(at[:, 1:, _X] - cx[:, None], at[:, 1:, _Y] - cy[:, None], yaw[:, None])
        wp[..., 2] = wrap_angle(at[:, 1:, _HEAD] - yaw[:, None])
        obs[:, 19] = heading_err
        obs[:, 20] = d_long
        obs[:, 21] = d_lat
        obs[:, 22] = self.cfg.time_out - self.t
        obs[:, 23] = curv
        obs[:, 24] = lat
        obs[:, 25] = cl - lat
        obs[:, 26] = cr + lat
        obs[:, 27] = half - lat
        obs[:, 28] = half + lat
        obs[:, 29:] = target_blocks(xy, yaw, states, present).reshape(self.n, -1)

        # termination
        ego_pose = np.stack([cx, cy, yaw], axis=-1)
        hit = rectangles_overlap(ego_pose, self.size, states[:, 0][..., [0, 1, 3]], sizes)
        collision = np.any(hit & present[:, 0], axis=1)
        off_road = np.any(outside(self.area, corners(cx, cy, yaw, self.params.length, self.params.width)), axis=1)
        v = self.x[:, 3]
        yaw_rate = v / self.params.wheelbase * np.tan(self.x[:, 2])
        dynamics = self.prev_accel**2 + (v * yaw_rate) ** 2 > self.params.a_max**2
        goal = goal_reached(s, lat, heading_err, self.paths.goal, self.paths.goal_half_width, self.tolerance)
        time_out = self.t >= self.cfg.time_out - 1e-9
        code = outcome(collision, off_road, dynamics, goal, time_out)
        if first is not None:
            code = np.where(first & (code == CODE["time_out"]), 0, code)
        terms = reward_terms(self.cfg.reward, self.table, d_long, d_lat, code)
        info = {"s": s, "lateral_offset": lat, "heading_error": heading_err}
        return obs, code, terms, info


assert N_FUTURE == 4
