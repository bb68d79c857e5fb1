"""Road geometry read from a ``.net.xml`` with sumolib; no simulation needed.

- :func:`route_lanes` / :func:`route_path`: the lanes of a route through the junction
  (incoming lane, one or two internal lanes, outgoing lane) and their centreline as one
  polyline with arc length, heading and curvature at every vertex.
- :func:`drivable_area`: the union of all lanes and junction shapes, one polygon per tile.
- :func:`lateral_clearance`: distances from a path's centreline to the road boundary on each
  side, for the observation's road-boundary distances.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.ops import unary_union

from sumo_net.errors import JunctionError


class GeometryError(JunctionError, ValueError):
    """A route or lane does not exist in the net."""


@functools.lru_cache(maxsize=16)
def read_net(path: str | Path):
    """The sumolib net, internal lanes included (cached per path)."""
    import sumolib

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"net file not found: {path}")
    return sumolib.net.readNet(str(path), withInternal=True)


@dataclass(frozen=True)
class RoutePath:
    """A polyline along lane centrelines.

    Attributes:
        lanes: lane ids in driving order.
        xy: (n, 2) vertices [m].
        s: (n,) arc length at each vertex [m], starting at 0.
        heading: (n,) heading of the segment leaving each vertex [rad, CCW from +x]
            (the last vertex repeats the last segment's heading).
        curvature: (n,) signed curvature at each vertex [1/m], left turns positive.
        lane_start: (len(lanes),) arc length at which each lane starts [m].
        width: (len(lanes),) lane widths [m].
    """

    lanes: tuple[str, ...]
    xy: np.ndarray
    s: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    lane_start: np.ndarray
    width: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def resample(self, ds: float) -> RoutePath:
        """The same path at uniform arc-length spacing ``ds`` [m] (heading interpolated on the
        unwrapped angle, curvature as its derivative)."""
        n = int(np.ceil(self.length / ds)) + 1
        s = np.linspace(0.0, self.length, n)
        xy = np.column_stack([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])])
        seg = np.diff(xy, axis=0)
        heading = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
        heading = np.append(heading, heading[-1])
        curvature = np.gradient(heading, s)
        return RoutePath(self.lanes, xy, s, heading, curvature, self.lane_start, self.width)

    def lane_index_at(self, s: np.ndarray) -> np.ndarray:
        """Index into ``lanes`` of the lane at arc length ``s``."""
        return np.clip(np.searchsorted(self.lane_start, s, side="right") - 1, 0, len(self.lanes) - 1)


def route_lanes(net_path: str | Path, from_lane: str, to_lane: str) -> tuple[str, ...]:
    """Lane ids from ``from_lane`` through the junction's internal lanes to ``to_lane``."""
    net = read_net(str(net_path))
    for lane_id in (from_lane, to_lane):
        if not net.hasEdge(lane_id.rsplit("_", 1)[0]) or lane_id not in _lane_ids(net):
            raise GeometryError(f"lane {lane_id!r} does not exist in {net_path}")
    lane = net.getLane(from_lane)
    for conn in lane.getOutgoing():
        if conn.getToLane().getID() != to_lane:
            continue
        chain = [from_lane]
        via = conn.getViaLaneID()
        while via:
            chain.append(via)
            nxt = net.getLane(via).getOutgoing()
            via = nxt[0].getViaLaneID() if nxt and nxt[0].getViaLaneID() else ""
            if not via and nxt and nxt[0].getToLane().getID().startswith(":"):
                via = nxt[0].getToLane().getID()
        chain.append(to_lane)
        return tuple(chain)
    raise GeometryError(f"no connection from lane {from_lane!r} to lane {to_lane!r} in {net_path}")


@functools.lru_cache(maxsize=4)
def _lane_ids(net) -> frozenset[str]:
    return frozenset(lane.getID() for edge in net.getEdges(withInternal=True) for lane in edge.getLanes())


def route_path(net_path: str | Path, lanes: tuple[str, ...]) -> RoutePath:
    """The centreline polyline of consecutive ``lanes``."""
    net = read_net(str(net_path))
    pts: list[tuple[float, float]] = []
    first_vertex, width = [], []
    for lane_id in lanes:
        lane = net.getLane(lane_id)
        first_vertex.append(max(len(pts) - 1, 0))  # lanes join at a shared vertex
        width.append(lane.getWidth())
        pts.extend(tuple(p[:2]) for p in lane.getShape())
    xy = np.asarray(pts, dtype=float)
    seglen = np.hypot(*np.diff(xy, axis=0).T)
    s_all = np.concatenate([[0.0], np.cumsum(seglen)])
    lane_start = s_all[first_vertex]
    keep = np.concatenate([[True], seglen > 1e-9])  # drop the duplicated joint vertices
    xy, s = xy[keep], s_all[keep]
    seg = np.diff(xy, axis=0)
    seglen = np.diff(s)
    heading = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
    heading = np.append(heading, heading[-1])
    turn = np.diff(heading)[:-1]  # heading change at interior vertices
    local = 0.5 * (seglen[:-1] + seglen[1:])
    curvature = np.concatenate([[0.0], turn / local, [0.0]])
    return RoutePath(tuple(lanes), xy, s, heading, curvature, lane_start, np.asarray(width))


def _lane_polygon(shape: list, width: float) -> Polygon:
    return LineString(shape).buffer(width / 2.0, cap_style="flat", join_style="mitre", mitre_limit=3.0)


@functools.lru_cache(maxsize=16)
def drivable_areas(net_path: str | Path) -> tuple[Polygon, ...]:
    """Drivable area of each connected component (tile) of the net, ordered by y then x of
    its centroid, which is the tile order of :func:`sumo_net.build.tile_origin` (``k0_``,
    ``k1_``, ...); a single junction gives one polygon."""
    net = read_net(str(net_path))
    parts = [
        _lane_polygon([p[:2] for p in lane.getShape()], lane.getWidth())
        for edge in net.getEdges(withInternal=True)
        for lane in edge.getLanes()
    ]
    for node in net.getNodes():
        shape = [p[:2] for p in node.getShape()]
        if len(shape) >= 3 and node.getType() != "dead_end":
            parts.append(Polygon(shape).buffer(0))
    union = unary_union(parts).buffer(0.01).buffer(-0.01)  # close slivers between parts
    polys = list(union.geoms) if isinstance(union, MultiPolygon) else [union]
    polys.sort(key=lambda p: (round(p.centroid.y, 3), round(p.centroid.x, 3)))
    return tuple(polys)


def drivable_area(net_path: str | Path) -> Polygon:
    """The drivable area of a single-junction net as one polygon."""
    polys = drivable_areas(net_path)
    if len(polys) != 1:
        raise GeometryError(f"{net_path} has {len(polys)} disjoint drivable areas; use drivable_areas()")
    return polys[0]


def lateral_clearance(path: RoutePath, area: Polygon, reach: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """Distance [m] from each vertex of ``path`` to the boundary of ``area`` along the left and
    the right normal. A vertex outside the area gets 0."""
    normal = np.column_stack([-np.sin(path.heading), np.cos(path.heading)])
    out = []
    shapely.prepare(area)
    for sign in (1.0, -1.0):
        ends = path.xy + sign * reach * normal
        dist = np.zeros(len(path.s))
        for i, (p, q) in enumerate(zip(path.xy, ends, strict=True)):
            ray = LineString([p, q])
            inter = ray.intersection(area)
            pieces = getattr(inter, "geoms", [inter])
            for piece in pieces:
                if piece.is_empty or piece.geom_type != "LineString":
                    continue
                if np.hypot(*(np.asarray(piece.coords[0]) - p)) < 1e-6:
                    dist[i] = piece.length
                    break
        out.append(dist)
    return out[0], out[1]
