"""The per-step math of the co-simulation, batched over a leading environment axis.

:class:`JunctionCore` holds the egos (KS1 state), their reference paths and clocks. Given the
targets' look-ahead windows it computes observation, reward and termination for all
environments at once. The Gymnasium adapter uses it with E = 1; a vector env with many.

One implementation serves every E: ``apply`` is one call of the compiled kernel
:func:`env.physics.kernels.apply_actions` (action scaling, CommonRoad constraints, KS1 step), and
``observe`` one call of :func:`env.physics.kernels.observe_geometry` (centre pose, projection on the
reference path, the 129 observation values, collision, the footprints near the road edge),
then the off-road test (shapely), the decisions and their order of ``env/task/termination.py`` and
the reward of ``env/task/reward.py``; it returns a :class:`StepResult`.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import shapely

from env.physics import kernels
from env.physics.collision import outside
from env.physics.dynamics import TABLES, VEHICLE1
from env.physics.road import PathBatch, RoadGeometry
from env.task.config import EnvConfig
from env.task.observation import LAYOUT
from env.task.reward import step_reward, terminal_table
from env.task.termination import dynamics_violated, goal_reached, outcome, timed_out

#: Where the blocks the observation kernel writes begin, read from the one declaration of the layout
#: (env/task/observation.py); the target blocks follow one another from targets_now on.
BLOCK_STARTS = np.array([LAYOUT.slices[b].start for b in ("ego", "path", "goal", "road", "targets_now")])
assert LAYOUT.slices["targets_now"].stop == LAYOUT.slices["targets_future_1"].start


class StepResult(NamedTuple):
    """What :meth:`JunctionCore.observe` returns for E' envs."""

    obs: np.ndarray  #: (E', 129) float32, every future state present
    code: np.ndarray  #: (E',) outcome codes (:data:`env.task.termination.OUTCOMES`)
    terms: np.ndarray  #: (E', 3) float64 reward terms (:data:`env.task.reward.TERMS`)
    total: np.ndarray  #: (E',) float64 reward: :func:`env.task.reward.total` of the terms and the bonus
    bonus: np.ndarray  #: (E',) float64 the step's :data:`env.task.reward.BONUS` (dropout bonus + motion)


class JunctionCore:
    def __init__(self, n_envs: int, config: EnvConfig, area, params=VEHICLE1):
        # the config decides the ego's speed floor (KS1's -13.9 m/s by default), whatever params says
        if params.v_min != config.ego_v_min:
            params = dataclasses.replace(params, v_min=config.ego_v_min)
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
        self.goal_area: list = [None] * n_envs  # a goal region per env (CommonRoad), else the goal stretch
        self.goal_bounds = np.zeros((n_envs, 4))  # [x0, y0, x1, y1] of each env's goal region
        self.goal_window = np.tile([-np.inf, np.inf, -np.inf, np.inf], (n_envs, 1))  # [t0, t1] s, [v0, v1] m/s
        self.size = np.array([params.length, params.width])
        self.offsets = np.concatenate([[0.0], config.waypoint_offsets])
        self.table = terminal_table(config.reward)
        self._all = np.arange(n_envs)
        # a footprint corner is at most this far from the centre; with the path-sample spacing and a
        # margin for the projection, envs farther from the road boundary skip the polygon test
        self.offroad_safe = 0.5 * np.hypot(params.length, params.width) + config.path_resolution / 2 + 0.1

    # ------------------------------------------------------------ episodes
    def reset(self, e: int, road: RoadGeometry, ego_s: float, ego_speed: float, tolerance: float) -> None:
        """Start env ``e``'s ego at arc length ``ego_s`` of its reference path, heading along it at ``ego_speed``."""
        self.paths.set(e, road)
        x, y, h = self.paths.sample(np.array([[ego_s]]), np.array([e]))[0, 0, :3]
        b = self.params.b
        self.x[e] = (x - b * np.cos(h), y - b * np.sin(h), 0.0, ego_speed, kernels.wrap(h))
        self.yaw0[e] = self.x[e, 4]
        self.prev_accel[e] = 0.0
        self.t[e] = 0.0
        self.tolerance[e] = tolerance
        self.prev_s[e], self.prev_lat[e] = ego_s, 0.0
        self.goal_area[e] = None

    def reset_pose(self, e: int, road: RoadGeometry, cx: float, cy: float, heading: float, speed: float) -> None:
        """Start env ``e``'s ego with its centre at (``cx``, ``cy``), heading ``heading`` [rad] and speed
        ``speed``: an exact start (a CommonRoad planning problem's initial state)."""
        self.reset(e, road, 0.0, speed, self.tolerance[e])
        b = self.params.b
        self.x[e] = (cx - b * np.cos(heading), cy - b * np.sin(heading), 0.0, speed, kernels.wrap(heading))
        s, lat = self.paths.project(np.array([[cx, cy]]), np.array([e]))
        self.paths.last[e] = -1
        self.yaw0[e] = kernels.wrap(self.paths.sample(s[None, :], np.array([e]))[0, 0, 2])
        self.prev_s[e], self.prev_lat[e] = s[0], lat[0]

    def set_goal_region(self, e: int, area, time_window=None, speed_window=None) -> None:
        """Env ``e``'s goal is the region ``area`` (a shapely geometry): reached when the ego's centre is
        inside it (CommonRoad's goal position), and with ``time_window`` [s] (inclusive) and
        ``speed_window`` [m/s] given, also inside those (the strict goal). None: the goal stretch."""
        self.goal_area[e] = area
        if area is not None:
            if not shapely.is_prepared(area):
                shapely.prepare(area)
            self.goal_bounds[e] = area.bounds
        t0, t1 = time_window if time_window is not None else (-np.inf, np.inf)
        v0, v1 = speed_window if speed_window is not None else (-np.inf, np.inf)
        self.goal_window[e] = (t0, t1, v0, v1)

    # ------------------------------------------------------------ dynamics
    def apply(self, action: np.ndarray) -> None:
        """Advance every ego by one step; ``action`` (E, 2) in [-1, 1] (clipped; NaN raises)."""
        a = np.asarray(action)
        if a.ndim != 2 or a.shape[1] < 2 or a.shape[0] != self.n:
            raise ValueError(f"action must have shape (..., 2), got {np.shape(action)}: {action!r}")
        a = np.ascontiguousarray(a[:, :2], dtype=np.float64)
        bad = kernels.apply_actions(
            self.x, self.prev_accel, self.t, a, self.cfg.step_length, self.params.vector, *TABLES
        )
        if bad >= 0:
            raise ValueError(f"action contains NaN or inf: {a[bad]!r}")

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
            c = np.empty((int(near_edge.sum()), 4, 2))
            for r, (x, y, h) in enumerate(zip(cx[near_edge], cy[near_edge], yaw[near_edge], strict=True)):
                kernels.corners_one(x, y, h, self.params.length, self.params.width, c[r])
            result[near_edge] = np.any(outside(self.area, c), axis=1)
        return result

    def _in_goal_region(self, envs: np.ndarray) -> np.ndarray:
        """The ego's centre inside its goal region, at a time and speed inside its windows."""
        x = self.x[envs]
        b = self.params.b
        cx, cy = x[:, 0] + b * np.cos(x[:, 4]), x[:, 1] + b * np.sin(x[:, 4])
        w = self.goal_window[envs]
        t, v = self.t[envs], x[:, 3]
        ok = (t >= w[:, 0] - 1e-9) & (t <= w[:, 1] + 1e-9) & (v >= w[:, 2]) & (v <= w[:, 3])
        # the goal's bounding box first: only egos inside it meet the polygon test (one vectorised call)
        bb = self.goal_bounds[envs]
        inside = (cx >= bb[:, 0]) & (cy >= bb[:, 1]) & (cx <= bb[:, 2]) & (cy <= bb[:, 3])
        if inside.any():
            areas = np.array([self.goal_area[i] for i in envs[inside].tolist()], dtype=object)
            inside[inside] = shapely.contains_xy(areas, cx[inside], cy[inside])
        return inside & ok

    # ------------------------------------------------------------ observation
    def observe(
        self,
        states: np.ndarray,
        present: np.ndarray,
        sizes: np.ndarray,
        first: bool = False,
        idx: np.ndarray | None = None,
        bonus: np.ndarray | None = None,
    ) -> StepResult:
        """Observation, outcome and reward of the envs ``idx`` (default: all) after a step, or at
        reset (``first``: advancement is zero and time-out cannot fire).

        Args:
            states: (E', N+1, M, 4) targets [x, y, v, heading], now first; present: (E', N+1, M).
            sizes: (E', M, 2) target [length, width].
            bonus: (E',) the curriculum's dropout bonus (default: zero); the reward of
                :func:`env.task.reward.step_reward` adds the reward for motion to it.
        """
        e = self._all if idx is None else np.asarray(idx, dtype=np.int64)
        n_e = len(e)
        if bonus is None:
            bonus = np.zeros(n_e)
        cfg, paths = self.cfg, self.paths
        obs = np.empty((n_e, LAYOUT.size), dtype=np.float32)
        s, lat, head_err, d_long, d_lat = np.empty((5, n_e))
        collision, near_edge = np.empty((2, n_e), dtype=bool)
        corners = np.empty((n_e, 4, 2))
        kernels.observe_geometry(
            e,
            self.x,
            self.prev_accel,
            self.yaw0,
            self.t,
            self.prev_s,
            self.prev_lat,
            cfg.time_out,
            paths.data,
            paths.n,
            paths.last,
            paths.ds,
            self.offsets,
            paths.window_lo,
            paths.window_hi,
            self.params.vector,
            np.ascontiguousarray(states, dtype=np.float64),
            np.ascontiguousarray(present, dtype=np.bool_),
            np.ascontiguousarray(sizes, dtype=np.float64),
            first,
            self.offroad_safe,
            BLOCK_STARTS,
            obs,
            s,
            lat,
            head_err,
            d_long,
            d_lat,
            collision,
            near_edge,
            corners,
        )
        # termination: the geometry above, the decisions and their order in env/task/termination.py
        off_road = np.zeros(n_e, dtype=bool)
        if near_edge.any():
            off_road[near_edge] = np.any(outside(self.area, corners[near_edge]), axis=1)
        x = self.x[e]
        dynamics = dynamics_violated(self.prev_accel[e], x[:, 3], x[:, 2], self.params)
        goal_s = paths.goal[e]
        goal = goal_reached(s, lat, head_err, goal_s[:, 0], goal_s[:, 1], paths.goal_half_width[e], self.tolerance[e])
        regions = [r for r, i in enumerate(e.tolist()) if self.goal_area[i] is not None]
        if regions:
            goal[regions] = self._in_goal_region(e[regions])
        code = outcome(collision, off_road, dynamics, goal, timed_out(self.t[e], cfg.time_out, first))
        values, bonus, reward = step_reward(cfg.reward, self.table, d_long, d_lat, code, x[:, 3], bonus)
        return StepResult(obs, code, np.stack(values, axis=-1), reward, bonus)
