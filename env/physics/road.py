"""Reference paths as uniform arc-length grids, stacked over environments.

A :class:`RoadGeometry` is everything the observation needs of one route (ego lane -> goal
lane): centreline samples every ``ds`` metres with heading, curvature, lane half-width and the
lateral clearance to the road boundary on each side, plus the goal stretch in path arc length.
:class:`PathBatch` stacks several (padded to one length) so that projection and look-ups run
over a leading environment axis, on the compiled kernels of ``env/physics/kernels.py``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from env.physics import kernels
from generate.scenario import Scenario, ScenarioSet
from sumo_net.geometry import GeometryError, drivable_area, lateral_clearance, route_lanes, route_path
from sumo_net.lanelets import LaneletMap


@dataclass(frozen=True)
class RoadGeometry:
    lanes: tuple[str, ...]
    ds: float  # [m] grid spacing
    xy: np.ndarray  # (n, 2) [m]
    heading: np.ndarray  # (n,) [rad], unwrapped
    curvature: np.ndarray  # (n,) [1/m]
    half_width: np.ndarray  # (n,) [m]
    clear_left: np.ndarray  # (n,) [m] centreline to the road boundary, left
    clear_right: np.ndarray  # (n,) [m] ... right
    boundary: np.ndarray  # (n,) [m] Euclidean distance from the centreline sample to the road boundary
    goal_s: tuple[float, float]  # [m] goal stretch in path arc length
    goal_half_width: float  # [m]

    @property
    def length(self) -> float:
        return (len(self.xy) - 1) * self.ds

    @functools.cached_property
    def columns(self) -> np.ndarray:
        """(n, F) samples with the fields :attr:`PathBatch.FIELDS`."""
        return np.column_stack(
            [self.xy, self.heading, self.curvature, self.half_width, self.clear_left, self.clear_right, self.boundary]
        )


def _smooth(a: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return a
    kernel = np.ones(window) / window
    padded = np.pad(a, (window // 2, window - 1 - window // 2), mode="edge")
    return np.convolve(padded, kernel, mode="valid")


@functools.lru_cache(maxsize=256)
def road_geometry(net_file: str, ego_lane: str, goal_lane: str, goal_s: tuple[float, float], ds: float) -> RoadGeometry:
    """The reference path from ``ego_lane`` to ``goal_lane`` (cached)."""
    try:
        lanes = route_lanes(net_file, ego_lane, goal_lane)
    except GeometryError as exc:
        raise GeometryError(f"goal lane unreachable: {exc}") from None
    raw = route_path(net_file, lanes)
    path = raw.resample(ds)
    half_width = raw.width[raw.lane_index_at(path.s)] / 2.0
    goal_start = float(raw.lane_start[-1])
    goal = (goal_start + goal_s[0], goal_start + goal_s[1])
    return _road(lanes, path, drivable_area(net_file), half_width, goal, float(raw.width[-1] / 2.0), ds)


def _road(lanes, path, area, half_width, goal_s, goal_half_width: float, ds: float) -> RoadGeometry:
    """A :class:`RoadGeometry` of the resampled ``path``: its clearances to ``area``'s boundary and its
    curvature (2 m moving average), with the given lane widths and goal stretch."""
    left, right = lateral_clearance(path, area)
    return RoadGeometry(
        lanes=tuple(lanes),
        ds=ds,
        xy=path.xy,
        heading=path.heading,
        curvature=_smooth(path.curvature, max(1, round(2.0 / ds))),
        half_width=half_width,
        clear_left=left,
        clear_right=right,
        boundary=shapely.distance(area.boundary, shapely.points(path.xy)),
        goal_s=goal_s,
        goal_half_width=goal_half_width,
    )


def scenario_road(net_file: Path, scenario: Scenario, ds: float) -> RoadGeometry:
    g = scenario.goal
    return road_geometry(str(net_file), scenario.ego.lane, g.lane, (g.s_min, g.s_max), ds)


@functools.lru_cache(maxsize=256)
def lanelet_road(map_file: str, route: tuple[str, ...], goal_lane: str, ds: float) -> RoadGeometry:
    """The reference path along the lanelets ``route`` of a CommonRoad map (cached): centre line,
    the local lane width (distance between the lanelet bounds), the clearance to the boundary of the
    lanelets' union, the goal stretch the goal lanelet's extent on the path."""
    lmap = LaneletMap.read(map_file)
    raw = lmap.route_path(route)
    path = raw.resample(ds)
    k = route.index(goal_lane)
    start = float(raw.lane_start[k])
    end = float(raw.lane_start[k + 1]) if k + 1 < len(route) else float(raw.length)
    half_width = lmap.width_along(route, path.s) / 2.0
    goal_half_width = float(lmap.get(goal_lane).widths.max() / 2.0)
    return _road(route, path, lmap.area, half_width, (start, end), goal_half_width, ds)


def set_road(scenario_set: ScenarioSet, scenario: Scenario, ds: float) -> RoadGeometry:
    """A scenario's reference path: from the set's lanelet map (CommonRoad sets) or its net."""
    if scenario.recorded is not None:
        map_file = str(scenario_set.root / scenario_set.layout.map_file)
        return lanelet_road(map_file, scenario.recorded.route, scenario.goal.lane, ds)
    return scenario_road(scenario_set.net_file, scenario, ds)


def set_area(scenario_set: ScenarioSet):
    """The drivable area: the union of the lanelet polygons (CommonRoad sets) or of the net's lanes."""
    if scenario_set.recorded:
        return scenario_set.lanelet_map.area
    return drivable_area(scenario_set.net_file)


class PathBatch:
    """Reference paths of E environments on one uniform grid (padded with the last sample).

    ``data[e, k]`` holds the fields :attr:`FIELDS` of sample ``k`` of env ``e``'s path.
    """

    FIELDS = ("x", "y", "heading", "curvature", "half_width", "clear_left", "clear_right", "boundary")
    WINDOW = 48  # samples searched around the previous projection (12 m at 0.25 m)

    def __init__(self, n_envs: int, ds: float, capacity: int = 1024):
        self.ds = ds
        self.data = np.zeros((n_envs, capacity, len(self.FIELDS)))
        self.n = np.ones(n_envs, dtype=np.int64)  # valid samples per env
        self.last = np.zeros(n_envs, dtype=np.int64)  # sample index of the last projection
        self.goal = np.zeros((n_envs, 2))
        self.goal_half_width = np.zeros(n_envs)
        self.env_index = np.arange(n_envs)
        self.roads: list[RoadGeometry | None] = [None] * n_envs
        # the samples searched: last projection + [window_lo, window_hi), clipped to the path
        self.window_lo, self.window_hi = -(self.WINDOW // 4), self.WINDOW - self.WINDOW // 4

    def set(self, e: int, road: RoadGeometry) -> None:
        n = len(road.xy)
        if n > self.data.shape[1]:
            grown = np.zeros((self.data.shape[0], n, self.data.shape[2]))
            grown[:, : self.data.shape[1]] = self.data
            grown[:, self.data.shape[1] :] = self.data[:, -1:]
            self.data = grown
        cols = road.columns
        self.data[e, :n] = cols
        self.data[e, n:] = cols[-1]
        self.n[e] = n
        self.goal[e] = road.goal_s
        self.goal_half_width[e] = road.goal_half_width
        self.last[e] = -1  # next projection searches the whole path
        self.roads[e] = road

    def project(self, xy: np.ndarray, idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Arc length s [m] and signed lateral offset (left positive) [m] of points (E', 2) of the
        envs ``idx`` (default: all).

        The nearest sample is searched in a window around the previous projection (the ego
        moves less than 5 m per step); after a reset the whole path is searched.
        """
        e = self.env_index if idx is None else np.asarray(idx, dtype=np.int64)
        xy = np.ascontiguousarray(xy, dtype=np.float64)
        s, lat = np.empty(len(e)), np.empty(len(e))
        kernels.project_many(self.data, self.n, self.last, self.ds, e, xy, s, lat, self.window_lo, self.window_hi)
        return s, lat

    def sample(self, s: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """Linear interpolation of every field at arc lengths ``s`` (E', K) of the envs ``idx``
        (default: all) -> (E', K, F). Beyond the end the last sample holds."""
        e = self.env_index if idx is None else np.asarray(idx, dtype=np.int64)
        s = np.ascontiguousarray(s, dtype=np.float64)
        out = np.empty((*s.shape, self.data.shape[2]))
        kernels.sample_many(self.data, self.n, self.ds, e, s, out)
        return out
