"""A CommonRoad lanelet network as plain data: geometry queries and its SUMO net.

:class:`LaneletMap` holds what the environment needs of a CommonRoad map (each lanelet's left and
right bound, its successors, the intersection's turn groups), read once from a CommonRoad file
by :mod:`generate.commonroad` and stored in a scenario set as ``map.json``, so that the env needs
no CommonRoad package at run time. It answers:

- :meth:`LaneletMap.drivable_area`: the union of the lanelet polygons (the off-road test uses
  these exact polygons, not the SUMO lanes).
- :meth:`LaneletMap.route`: the lanelets from a start lanelet to a goal lanelet (the lanelet graph's
  shortest path by centre-line length).
- :meth:`LaneletMap.route_path`: the centre line of a route with arc length, heading and curvature
  (a :class:`sumo_net.geometry.RoutePath`), and the local lane width along it.
- :func:`write_net`: the map as a SUMO net (lanelets -> plain XML -> ``netconvert``): one edge of one
  lane per lanelet, its shape the lanelet's centre line and its width the lanelet's minimum width.
  The net serves sumo-gui replay and live SUMO; nothing of the task's geometry is read from it.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
import subprocess
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from lxml import etree
from shapely.geometry import MultiPolygon, Polygon
from shapely.ops import unary_union

from sumo_net.atomic import atomic_path
from sumo_net.errors import JunctionError
from sumo_net.geometry import RoutePath
from sumo_net.jsonio import read_json

MAP_SCHEMA = "sumo-junction-rl/lanelet-map"
MAP_VERSION = 1
#: lanelet ends closer than this share a SUMO node [m]
NODE_SNAP = 0.5


class LaneletMapError(JunctionError, ValueError):
    """A lanelet map is malformed, or a route through it does not exist."""


@dataclass(frozen=True)
class Lanelet:
    """One lanelet: its bounds in driving direction and its successors."""

    id: str
    left: np.ndarray  # (n, 2) [m]
    right: np.ndarray  # (n, 2) [m]
    successors: tuple[str, ...] = ()
    speed_limit: float = 13.89  # [m/s] (CommonRoad 2020a maps rarely carry one; 50 km/h)

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.left + self.right)

    @property
    def widths(self) -> np.ndarray:
        """(n,) distance between the bounds at each vertex pair [m]."""
        return np.hypot(*(self.left - self.right).T)

    @functools.cached_property
    def polygon(self) -> Polygon:
        return Polygon(np.concatenate([self.left, self.right[::-1]])).buffer(0)

    @property
    def length(self) -> float:
        return float(np.hypot(*np.diff(self.centre, axis=0).T).sum())


@dataclass(frozen=True)
class LaneletMap:
    """A lanelet network (see the module docstring).

    Attributes:
        name: the map's name (e.g. ``ZAM_Tjunction-1``).
        lanelets: id -> :class:`Lanelet`.
        turns: (incoming lanelet, direction, outgoing lanelet) of the intersections' turn groups.
    """

    name: str
    lanelets: dict[str, Lanelet]
    turns: tuple[tuple[str, str, str], ...] = field(default=())

    # ------------------------------------------------------------ files
    def to_dict(self) -> dict:
        return {
            "schema": MAP_SCHEMA,
            "version": MAP_VERSION,
            "name": self.name,
            "lanelets": [
                {
                    "id": ll.id,
                    "left": np.round(ll.left, 6).tolist(),
                    "right": np.round(ll.right, 6).tolist(),
                    "successors": list(ll.successors),
                    "speed_limit": ll.speed_limit,
                }
                for ll in self.lanelets.values()
            ],
            "turns": [list(t) for t in self.turns],
        }

    def write(self, path: str | Path) -> None:
        with atomic_path(Path(path)) as tmp:
            Path(tmp).write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8")

    @classmethod
    def from_dict(cls, data, where: str = "map") -> LaneletMap:
        if not isinstance(data, dict) or data.get("schema") != MAP_SCHEMA:
            raise LaneletMapError(f"{where}: not a lanelet map (field 'schema' must be {MAP_SCHEMA!r})")
        if data.get("version") != MAP_VERSION:
            raise LaneletMapError(f"{where}: field 'version' is {data.get('version')!r}, this code reads {MAP_VERSION}")
        lanelets: dict[str, Lanelet] = {}
        try:
            for i, entry in enumerate(data["lanelets"]):
                left, right = (np.asarray(entry[k], dtype=float) for k in ("left", "right"))
                lid = str(entry["id"])
                if left.ndim != 2 or left.shape[1] != 2 or left.shape != right.shape or len(left) < 2:
                    raise LaneletMapError(f"{where}: lanelets[{i}] (id {lid}): bounds must be two (n >= 2, 2) lists")
                if not (np.isfinite(left).all() and np.isfinite(right).all()):
                    raise LaneletMapError(f"{where}: lanelets[{i}] (id {lid}): bounds hold a non-finite value")
                speed = float(entry.get("speed_limit", 13.89))
                if not (math.isfinite(speed) and speed > 0):
                    raise LaneletMapError(f"{where}: lanelets[{i}] (id {lid}): speed_limit {speed!r} must be > 0")
                lanelets[lid] = Lanelet(lid, left, right, tuple(str(s) for s in entry.get("successors", ())), speed)
            turns = tuple((str(a), str(d), str(b)) for a, d, b in data.get("turns", ()))
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, LaneletMapError):
                raise
            raise LaneletMapError(f"{where}: malformed lanelet map ({type(exc).__name__}: {exc})") from None
        for ll in lanelets.values():
            unknown = [s for s in ll.successors if s not in lanelets]
            if unknown:
                raise LaneletMapError(f"{where}: lanelet {ll.id} names unknown successor(s) {unknown}")
        return cls(str(data.get("name", "")), lanelets, turns)

    @classmethod
    def read(cls, path: str | Path) -> LaneletMap:
        return _read_map(str(path))

    # ------------------------------------------------------------ queries
    def get(self, lanelet_id: str) -> Lanelet:
        try:
            return self.lanelets[str(lanelet_id)]
        except KeyError:
            raise LaneletMapError(f"map {self.name!r} has no lanelet {lanelet_id!r}") from None

    @functools.cached_property
    def area(self) -> Polygon:
        """The drivable area: the union of every lanelet polygon (slivers between them closed)."""
        union = unary_union([ll.polygon for ll in self.lanelets.values()]).buffer(0.01).buffer(-0.01)
        if isinstance(union, MultiPolygon):  # a map of disjoint parts: its largest (one junction per map)
            union = max(union.geoms, key=lambda p: p.area)
        return union

    def drivable_area(self) -> Polygon:
        return self.area

    def lanelets_at(self, x: float, y: float) -> list[str]:
        """Ids of the lanelets whose polygon contains the point (x, y)."""
        return [ll.id for ll in self.lanelets.values() if shapely.contains_xy(ll.polygon, x, y)]

    def route(self, start: str, goal: str) -> tuple[str, ...]:
        """The lanelets from ``start`` to ``goal`` along successors, shortest by centre-line length."""
        self.get(start), self.get(goal)
        best: dict[str, float] = {start: 0.0}
        prev: dict[str, str] = {}
        queue = deque([start])
        while queue:  # few lanelets: a label-correcting search is enough
            a = queue.popleft()
            for b in self.lanelets[a].successors:
                d = best[a] + self.lanelets[a].length
                if d < best.get(b, math.inf):
                    best[b], prev[b] = d, a
                    queue.append(b)
        if goal not in best:
            raise LaneletMapError(f"map {self.name!r}: goal lanelet {goal} cannot be reached from lanelet {start}")
        chain = [goal]
        while chain[-1] != start:
            chain.append(prev[chain[-1]])
        return tuple(reversed(chain))

    def direction(self, route: tuple[str, ...]) -> str:
        """``left``, ``straight`` or ``right``: the intersection's turn group the route takes; without
        one, the sign of its heading change (more than 45 degrees is a turn)."""
        for a, d, b in self.turns:
            for u, v in itertools.pairwise(route):
                if (u, v) == (a, b):
                    return d
        path = self.route_path(route)
        change = float(path.heading[-1] - path.heading[0])
        return "left" if change > math.pi / 4 else "right" if change < -math.pi / 4 else "straight"

    def route_path(self, route: tuple[str, ...]) -> RoutePath:
        """The centre line of consecutive lanelets ``route`` (``width``: each lanelet's minimum width)."""
        pts, first_vertex, width = [], [], []
        for lid in route:
            ll = self.get(lid)
            first_vertex.append(max(len(pts) - 1, 0))
            width.append(float(ll.widths.min()))
            c = ll.centre
            if pts and np.hypot(*(c[0] - pts[-1])) < 1e-3:
                c = c[1:]
                first_vertex[-1] = len(pts) - 1
            pts.extend(map(tuple, c))
        xy = np.asarray(pts, dtype=float)
        seglen = np.hypot(*np.diff(xy, axis=0).T)
        s_all = np.concatenate([[0.0], np.cumsum(seglen)])
        lane_start = s_all[first_vertex]
        keep = np.concatenate([[True], seglen > 1e-6])
        xy, s = xy[keep], s_all[keep]
        seg = np.diff(xy, axis=0)
        seglen = np.diff(s)
        heading = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
        heading = np.append(heading, heading[-1])
        turn = np.diff(heading)[:-1]
        local = 0.5 * (seglen[:-1] + seglen[1:])
        curvature = np.concatenate([[0.0], turn / local, [0.0]])
        return RoutePath(tuple(route), xy, s, heading, curvature, lane_start, np.asarray(width))

    def width_along(self, route: tuple[str, ...], s: np.ndarray) -> np.ndarray:
        """The lane width [m] (distance between a lanelet's bounds) at arc lengths ``s`` of the
        route's centre line, interpolated between the lanelets' vertex pairs."""
        arc, width, offset = [], [], 0.0
        for lid in route:
            ll = self.get(lid)
            seg = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ll.centre, axis=0).T))])
            arc.append(offset + seg)
            width.append(ll.widths)
            offset += float(seg[-1])
        arc_all, width_all = np.concatenate(arc), np.concatenate(width)
        order = np.argsort(arc_all, kind="stable")
        return np.interp(s, arc_all[order], width_all[order])


@functools.lru_cache(maxsize=8)
def _read_map(path: str) -> LaneletMap:
    p = Path(path)
    data = read_json(p, LaneletMapError, missing=f"{p}: cannot read the lanelet map: no such file", object_only=False)
    return LaneletMap.from_dict(data, where=str(p))


# ---------------------------------------------------------------- the SUMO net


def plain_xml(lmap: LaneletMap) -> tuple[etree._Element, etree._Element]:
    """(nodes, edges) plain-XML roots: a node per cluster of lanelet ends, an edge per lanelet."""
    ends: list[np.ndarray] = []

    def node_of(p: np.ndarray) -> str:
        for i, q in enumerate(ends):
            if np.hypot(*(p - q)) < NODE_SNAP:
                return f"n{i}"
        ends.append(p)
        return f"n{len(ends) - 1}"

    edge_nodes = {}
    for ll in lmap.lanelets.values():
        c = ll.centre
        edge_nodes[ll.id] = (node_of(c[0]), node_of(c[-1]))
    nodes = etree.Element("nodes")
    for i, p in enumerate(ends):
        etree.SubElement(nodes, "node", id=f"n{i}", x=f"{p[0]:.6f}", y=f"{p[1]:.6f}", type="priority")
    edges = etree.Element("edges")
    for ll in lmap.lanelets.values():
        a, b = edge_nodes[ll.id]
        shape = " ".join(f"{x:.6f},{y:.6f}" for x, y in ll.centre)
        etree.SubElement(
            edges,
            "edge",
            id=ll.id,
            attrib={"from": a, "to": b},
            numLanes="1",
            speed=f"{ll.speed_limit:.4f}",
            width=f"{float(ll.widths.min()):.4f}",
            shape=shape,
            spreadType="center",
        )
    return nodes, edges


def _fixed_header(path: Path, lmap: LaneletMap) -> None:
    """netconvert's header comment (a timestamp, temporary paths) replaced by a fixed one: the same map
    always gives the same bytes, so a set imported again has the same content hash."""
    from sumo_net.build import SUMO_VERSION

    text = path.read_text(encoding="utf-8")
    start = text.find("<!-- generated on")
    if start >= 0:
        end = text.index("-->", start) + 3
        text = (
            text[:start] + f"<!-- sumo-junction-rl lanelet map {lmap.name}, netconvert {SUMO_VERSION} -->" + text[end:]
        )
    path.write_text(text, encoding="utf-8")


def write_net(lmap: LaneletMap, out: str | Path) -> Path:
    """Build ``out`` (a ``.net.xml``) from the map with netconvert; coordinates kept as in the map."""
    from sumo_net.build import netconvert_binary

    out = Path(out)
    nodes, edges = plain_xml(lmap)
    work = out.parent
    nod, edg = work / (out.name + ".nod.xml"), work / (out.name + ".edg.xml")
    try:
        for root, p in ((nodes, nod), (edges, edg)):
            etree.ElementTree(root).write(str(p), pretty_print=True, xml_declaration=True, encoding="UTF-8")
        with atomic_path(out) as tmp:
            cmd = [
                netconvert_binary(),
                "--node-files",
                str(nod),
                "--edge-files",
                str(edg),
                "--output-file",
                str(tmp),
                "--offset.disable-normalization",
                "true",
                "--no-turnarounds",
                "true",
                "--geometry.remove",
                "false",
                "--junctions.limit-turn-speed",
                "-1",
                "--no-warnings",
                "true",
            ]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                raise LaneletMapError(f"netconvert failed on the lanelet map {lmap.name!r}: {proc.stderr.strip()}")
            _fixed_header(Path(tmp), lmap)
    finally:
        nod.unlink(missing_ok=True)
        edg.unlink(missing_ok=True)
    return out
