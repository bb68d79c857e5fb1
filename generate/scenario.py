"""Scenario data model and its files.

A scenario set is a directory::

    DIR/manifest.json          schema, layout, generator settings, every scenario's ego and goal
    DIR/net.net.xml            the junction (shared by all scenarios)
    DIR/routes/<id>.rou.xml    one scenario's targets: vTypes, routes and vehicles

Each routes file opens as is with ``sumo-gui -n DIR/net.net.xml -r DIR/routes/<id>.rou.xml``.
:func:`load_scenario_set` validates everything and names the file and field of any problem.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

from generate.layouts import GENERATED
from sumo_net.errors import JunctionError
from sumo_net.jsonio import read_json
from sumo_net.layout import Layout, LayoutError

SCHEMA = "sumo-junction-rl/scenario-set"
SCHEMA_VERSION = 1
MANIFEST = "manifest.json"
NET_FILE = "net.net.xml"
MAP_FILE = "map.json"
SPLITS = ("train", "test")
#: parts of the train split for tuning without the test split: ``fit`` to train on, ``val`` to select on
DERIVED_SPLITS = ("fit", "val")
VAL_EVERY = 5  # every 5th train scenario is in ``val``
DIRECTIONS = ("left", "straight", "right")


class ScenarioError(JunctionError, ValueError):
    """A scenario file is missing, malformed or inconsistent with its net."""


@dataclass(frozen=True)
class VType:
    """A SUMO vehicle type of the targets (deterministic drivers: ``sigma = 0``)."""

    id: str = "target"
    length: float = 4.5  # [m]
    width: float = 1.8  # [m]
    accel: float = 2.6  # [m/s^2]
    decel: float = 4.5  # [m/s^2]
    max_speed: float = 15.0  # [m/s]
    min_gap: float = 2.5  # [m]
    sigma: float = 0.0  # driver imperfection, 0 = deterministic
    speed_dev: float = 0.0  # spread of speed factors, 0 = all follow the limit exactly
    # keep the depart speed along the route, blind to other traffic and the junction (SUMO speed mode 0),
    # as CommonRoad's hand-crafted obstacles do; written as the vType's param "constantSpeed"
    constant_speed: bool = False


@dataclass(frozen=True)
class Target:
    """One target vehicle: a SUMO vehicle on a fixed route."""

    id: str
    vtype: str
    edges: tuple[str, ...]  # route, incoming edge first
    depart: float  # [s]
    depart_lane: int
    depart_pos: float  # [m] front bumper along the first lane
    depart_speed: float  # [m/s]


@dataclass(frozen=True)
class Ego:
    """The ego's start: its centre at arc length ``s`` along ``lane``, heading along it at ``speed``."""

    lane: str
    s: float  # [m]
    speed: float = 0.0  # [m/s]
    # an exact start pose (CommonRoad planning problems): the centre [m] and heading [rad]; None: on the
    # lane's centre line at ``s``, heading along it
    x: float | None = None
    y: float | None = None
    heading: float | None = None


@dataclass(frozen=True)
class Goal:
    """Goal region: arc lengths [s_min, s_max] of ``lane``, heading within ``heading_tolerance``."""

    lane: str
    direction: str  # left | straight | right
    s_min: float  # [m]
    s_max: float  # [m]
    heading_tolerance: float = 0.2  # [rad] (11.45 deg)


@dataclass(frozen=True)
class RecordedTask:
    """What a CommonRoad scenario adds to a scenario: its source, route and goal region.

    Attributes:
        source: the CommonRoad file's name and ``sha256`` its SHA-256 (provenance).
        route: lanelet ids from the ego's start lanelet through the goal lanelet (and the goal's
            successor, so that the reference path goes on past the goal).
        goal_polygons: the goal region (the planning problem's goal position): the ego's centre
            inside any of them reaches the goal.
        time_steps: the goal's time window [steps], inclusive; its end is the episode's length.
        speed: the goal's speed window [m/s] (None: none given); with ``time_steps`` the strict goal.
    """

    source: str
    sha256: str
    route: tuple[str, ...]
    goal_polygons: tuple[tuple[tuple[float, float], ...], ...]
    time_steps: tuple[int, int]
    speed: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        return {
            "source": self.source,
            "sha256": self.sha256,
            "route": list(self.route),
            "goal_polygons": [[list(p) for p in poly] for poly in self.goal_polygons],
            "time_steps": list(self.time_steps),
            "speed": None if self.speed is None else list(self.speed),
        }

    @classmethod
    def from_dict(cls, d: dict) -> RecordedTask:
        speed = d.get("speed")
        return cls(
            source=str(d["source"]),
            sha256=str(d["sha256"]),
            route=tuple(str(x) for x in d["route"]),
            goal_polygons=tuple(tuple((float(x), float(y)) for x, y in poly) for poly in d["goal_polygons"]),
            time_steps=(int(d["time_steps"][0]), int(d["time_steps"][1])),
            speed=None if speed is None else (float(speed[0]), float(speed[1])),
        )


@dataclass(frozen=True)
class Scenario:
    id: str
    split: str
    ego: Ego
    goal: Goal
    targets: tuple[Target, ...]
    vtypes: tuple[VType, ...] = field(default_factory=lambda: (VType(),))
    routes_file: str = ""  # relative to the set's directory
    # recorded targets (CommonRoad): their states at every time step, relative to the set's directory
    tracks_file: str = ""
    recorded: RecordedTask | None = None


# ---------------------------------------------------------------- routes files (lxml)


def routes_xml(scenario: Scenario) -> etree._Element:
    root = etree.Element("routes")
    for vt in scenario.vtypes:
        el = etree.SubElement(
            root,
            "vType",
            id=vt.id,
            length=_n(vt.length),
            width=_n(vt.width),
            accel=_n(vt.accel),
            decel=_n(vt.decel),
            maxSpeed=_n(vt.max_speed),
            minGap=_n(vt.min_gap),
            sigma=_n(vt.sigma),
            speedDev=_n(vt.speed_dev),
        )
        if vt.constant_speed:
            etree.SubElement(el, "param", key="constantSpeed", value="true")
    for t in scenario.targets:
        etree.SubElement(root, "route", id=f"r_{t.id}", edges=" ".join(t.edges))
    for t in sorted(scenario.targets, key=lambda t: (t.depart, t.id)):
        etree.SubElement(
            root,
            "vehicle",
            id=t.id,
            type=t.vtype,
            route=f"r_{t.id}",
            depart=_n(t.depart),
            departLane=str(t.depart_lane),
            departPos=_n(t.depart_pos),
            departSpeed=_n(t.depart_speed),
        )
    return root


def _n(value: float) -> str:
    return f"{value:.4f}".rstrip("0").rstrip(".") if value != int(value) else str(int(value))


def write_routes(scenario: Scenario, path: Path) -> None:
    etree.ElementTree(routes_xml(scenario)).write(str(path), pretty_print=True, xml_declaration=True, encoding="UTF-8")


def _num(el: etree._Element, attr: str, path: Path, lo: float = -math.inf, hi: float = math.inf) -> float:
    raw = el.get(attr)
    where = f"{path}: <{el.tag} id={el.get('id')!r}> attribute {attr!r}"
    if raw is None:
        raise ScenarioError(f"{where} is missing")
    try:
        value = float(raw)
    except ValueError:
        raise ScenarioError(f"{where} is not a number: {raw!r}") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ScenarioError(f"{where} = {raw!r} is out of range [{lo}, {hi}]")
    return value


def _constant_speed(el: etree._Element, path: Path) -> bool:
    values = [p.get("value") for p in el.iter("param") if p.get("key") == "constantSpeed"]
    if values and values[-1] not in ("true", "false"):
        raise ScenarioError(f"{path}: <vType id={el.get('id')!r}> param constantSpeed must be true or false")
    return bool(values) and values[-1] == "true"


def read_routes(path: Path, edges: set[str]) -> tuple[tuple[VType, ...], tuple[Target, ...]]:
    """Parse and validate a routes file against the net's ``edges``."""
    if not path.exists():
        raise ScenarioError(f"routes file missing: {path}")
    try:
        root = etree.parse(str(path)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:  # lxml raises OSError for bad bytes in the encoding
        raise ScenarioError(f"{path}: malformed XML: {exc}") from None
    vtypes = tuple(
        VType(
            id=el.get("id"),
            length=_num(el, "length", path, 0.5, 30),
            width=_num(el, "width", path, 0.3, 5),
            accel=_num(el, "accel", path, 0.01, 20),
            decel=_num(el, "decel", path, 0.01, 20),
            max_speed=_num(el, "maxSpeed", path, 0.1, 100),
            min_gap=_num(el, "minGap", path, 0, 50),
            sigma=_num(el, "sigma", path, 0, 1),
            speed_dev=_num(el, "speedDev", path, 0, 1),
            constant_speed=_constant_speed(el, path),
        )
        for el in root.iter("vType")
    )
    type_ids = {vt.id for vt in vtypes}
    routes: dict[str, tuple[str, ...]] = {}
    for el in root.iter("route"):
        route_edges = tuple((el.get("edges") or "").split())
        unknown = [e for e in route_edges if e not in edges]
        if not route_edges or unknown:
            what = f"has unknown edge(s) {unknown}" if unknown else "is empty"
            raise ScenarioError(f"{path}: <route id={el.get('id')!r}> attribute 'edges' {what}")
        routes[el.get("id")] = route_edges
    targets = []
    seen: set[str] = set()
    for el in root.iter("vehicle"):
        vid = el.get("id")
        if not vid:
            raise ScenarioError(f"{path}: a <vehicle> has no attribute 'id'")
        if vid in seen:  # libsumo would refuse it mid-episode ("vehicle ... already exists")
            raise ScenarioError(f"{path}: duplicate <vehicle id={vid!r}>")
        seen.add(vid)
        if el.get("type") not in type_ids:
            raise ScenarioError(f"{path}: <vehicle id={vid!r}> attribute 'type' names unknown vType {el.get('type')!r}")
        if el.get("route") not in routes:
            raise ScenarioError(
                f"{path}: <vehicle id={vid!r}> attribute 'route' names unknown route {el.get('route')!r}"
            )
        targets.append(
            Target(
                id=vid,
                vtype=el.get("type"),
                edges=routes[el.get("route")],
                depart=_num(el, "depart", path, 0),
                depart_lane=int(_num(el, "departLane", path, 0, 16)),
                depart_pos=_num(el, "departPos", path, 0),
                depart_speed=_num(el, "departSpeed", path, 0, 100),
            )
        )
    return vtypes, tuple(targets)


# ---------------------------------------------------------------- recorded tracks (CommonRoad obstacles)

TRACKS_HEADER = "obstacle,time_step,x,y,v,heading,length,width"


def write_tracks(rows: list[tuple], path: Path) -> None:
    """One CSV line per obstacle and time step: id, step, centre x/y [m], speed [m/s], heading [rad],
    length and width [m] (the obstacle's shape, the same on each of its lines)."""
    lines = [TRACKS_HEADER]
    lines += [f"{o},{k},{x!r},{y!r},{v!r},{h!r},{ln!r},{w!r}" for o, k, x, y, v, h, ln, w in rows]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def read_tracks(path: Path, max_targets: int, frames: int | None = None):
    """The recorded targets of a tracks file: states (T, M, 4) [x, y, v, heading], presence (T, M),
    sizes (M, 2) and the obstacle ids of the slots, in order of first appearance (then id); T = last
    time step + 1 (or ``frames``, later steps cut, missing ones absent).

    Raises:
        ScenarioError: the file is missing or malformed, or holds more than ``max_targets`` obstacles.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the tracks file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a tracks file (not UTF-8 text: {exc})") from None
    lines = text.splitlines()
    if not lines or lines[0].strip() != TRACKS_HEADER:
        raise ScenarioError(f"{path}: not a tracks file (its first line must be {TRACKS_HEADER!r})")
    ids, steps, values = [], [], []
    for n, line in enumerate(lines[1:], start=2):
        parts = line.split(",")
        try:
            if len(parts) != 8:
                raise ValueError(f"{len(parts)} fields, expected 8")
            k = int(parts[1])
            vals = [float(v) for v in parts[2:]]
        except ValueError as exc:
            raise ScenarioError(f"{path}: line {n}: {exc}") from None
        if k < 0 or not all(math.isfinite(v) for v in vals) or vals[4] <= 0 or vals[5] <= 0:
            raise ScenarioError(f"{path}: line {n}: a negative time step, a non-finite value or a size <= 0")
        ids.append(parts[0])
        steps.append(k)
        values.append(vals)
    if not ids:
        raise ScenarioError(f"{path}: holds no obstacle")
    first: dict[str, int] = {}
    for o, k in zip(ids, steps, strict=True):
        first[o] = min(first.get(o, k), k)
    order = sorted(first, key=lambda o: (first[o], o))
    if len(order) > max_targets:
        raise ScenarioError(f"{path}: holds {len(order)} obstacles, the environment observes at most {max_targets}")
    slot = {o: i for i, o in enumerate(order)}
    t = max(steps) + 1 if frames is None else frames
    states = np.zeros((t, max_targets, 4))
    present = np.zeros((t, max_targets), dtype=bool)
    sizes = np.zeros((max_targets, 2))
    for o, k, vals in zip(ids, steps, values, strict=True):
        m = slot[o]
        if present[min(k, t - 1), m] and k < t:
            raise ScenarioError(f"{path}: obstacle {o} has two lines for time step {k}")
        sizes[m] = vals[4], vals[5]
        if k < t:
            states[k, m] = vals[:4]
            present[k, m] = True
    return states, present, sizes, order


def target_ids(scenario_set: ScenarioSet, scenario: Scenario) -> list[str]:
    """The ids of a scenario's targets in slot order (a CommonRoad scenario's: its obstacles')."""
    if scenario.tracks_file:
        return _track_ids(str(scenario_set.root / scenario.tracks_file))
    return [t.id for t in scenario.targets]


@functools.lru_cache(maxsize=64)
def _track_ids(path: str) -> list[str]:
    return read_tracks(Path(path), 64)[3]


# ---------------------------------------------------------------- manifest


@dataclass(frozen=True)
class MapLayout:
    """The layout of a set imported from CommonRoad: a lanelet map (``map.json`` in the set) named
    ``kind`` (e.g. ``zam-tjunction``), used by reports and agents as a generated layout's kind is."""

    kind: str
    name: str  # the CommonRoad map's name, e.g. ZAM_Tjunction-1
    map_file: str = MAP_FILE
    source: str = "commonroad"

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> MapLayout:
        unknown = set(data) - {"kind", "name", "map_file", "source"}
        if unknown:
            raise LayoutError(f"unknown field(s) {sorted(unknown)}")
        lay = cls(**data)
        if not (isinstance(lay.kind, str) and lay.kind and lay.kind.replace("-", "").replace("_", "").isalnum()):
            raise LayoutError(f"kind must be a name of letters, digits, '-' and '_', got {lay.kind!r}")
        if lay.kind in GENERATED:
            raise LayoutError(f"kind {lay.kind!r} is a generated layout's; name the imported map otherwise")
        return lay


@dataclass(frozen=True)
class ScenarioSet:
    """A loaded, validated scenario directory."""

    root: Path
    layout: Layout | MapLayout
    settings: dict
    scenarios: tuple[Scenario, ...]

    @property
    def net_file(self) -> Path:
        return self.root / NET_FILE

    @property
    def recorded(self) -> bool:
        """True for a set imported from CommonRoad: recorded targets, a lanelet map."""
        return isinstance(self.layout, MapLayout)

    @property
    def lanelet_map(self):
        """The set's :class:`sumo_net.lanelets.LaneletMap` (None for a generated set)."""
        if not self.recorded:
            return None
        from sumo_net.lanelets import LaneletMap

        return LaneletMap.read(self.root / self.layout.map_file)

    @property
    def time_out(self) -> float | None:
        """The episode length [s] the set prescribes (CommonRoad: the goals' time-window end), or None."""
        value = self.settings.get("time_out")
        return None if value is None else float(value)

    def split(self, name: str | None) -> tuple[Scenario, ...]:
        """The scenarios of split ``name``: ``train``, ``test``, or one of the two parts of the
        train split that tuning uses (:data:`DERIVED_SPLITS`): ``val`` (every 5th train scenario
        in manifest order, 20 %) and ``fit`` (the other 80 %). None: every scenario."""
        if name is None:
            return self.scenarios
        if name in DERIVED_SPLITS:
            train = [s for s in self.scenarios if s.split == "train"]
            return tuple(s for i, s in enumerate(train) if (i % VAL_EVERY == VAL_EVERY - 1) == (name == "val"))
        if name not in SPLITS:
            raise ScenarioError(f"unknown split {name!r}; choose one of {(*SPLITS, *DERIVED_SPLITS)}")
        return tuple(s for s in self.scenarios if s.split == name)

    def by_id(self, scenario_id: str) -> Scenario:
        for s in self.scenarios:
            if s.id == scenario_id:
                return s
        raise ScenarioError(f"no scenario {scenario_id!r} in {self.root / MANIFEST}")


def _entry(s: Scenario) -> dict:
    """A scenario's manifest entry (an optional field only where it is set, so that the manifests of
    generated sets, and so their hashes, are as before these fields existed)."""
    ego = {k: v for k, v in asdict(s.ego).items() if v is not None}
    entry = {"id": s.id, "split": s.split}
    if s.tracks_file:
        entry["tracks"] = s.tracks_file
    else:
        entry["routes"] = s.routes_file
    entry["ego"], entry["goal"] = ego, asdict(s.goal)
    if s.recorded is not None:
        entry["commonroad"] = s.recorded.to_dict()
    return entry


def manifest_dict(layout: Layout | MapLayout, settings: dict, scenarios: list[Scenario]) -> dict:
    return {
        "schema": SCHEMA,
        "version": SCHEMA_VERSION,
        "layout": layout.to_dict(),
        "net": NET_FILE,
        "settings": settings,
        "scenarios": [_entry(s) for s in scenarios],
    }


def _net_index(net_file: Path) -> tuple[set[str], dict[str, float], set[tuple[str, str]]]:
    """Edge ids, lane lengths and the (from, to) edge pairs joined by a connection (internal
    edges left out), read with lxml."""
    try:
        root = etree.parse(str(net_file)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:
        raise ScenarioError(f"{net_file}: cannot read the net: {exc}") from None
    edges, lanes = set(), {}
    for edge in root.iter("edge"):
        if edge.get("function") == "internal":
            continue
        edges.add(edge.get("id"))
        for lane in edge.iter("lane"):
            lanes[lane.get("id")] = float(lane.get("length"))
    connections = {(c.get("from"), c.get("to")) for c in root.iter("connection")}
    return edges, lanes, connections


def load_scenario_set(root: str | Path) -> ScenarioSet:
    """Load and validate a scenario directory; errors name the file and the field."""
    root = Path(root)
    mpath = root / MANIFEST
    if not mpath.exists():
        raise ScenarioError(f"not a scenario set: {mpath} is missing (make one with `junction generate`)")
    data = read_json(mpath, ScenarioError, object_only=False)
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        got = data.get("schema") if isinstance(data, dict) else data
        raise ScenarioError(f"{mpath}: field 'schema' must be {SCHEMA!r}, got {got!r}")
    if data.get("version") != SCHEMA_VERSION:
        raise ScenarioError(
            f"{mpath}: field 'version' is {data.get('version')!r}, this code reads version {SCHEMA_VERSION}; "
            "regenerate the set with `junction generate`"
        )
    try:
        lay = data["layout"]
        recorded = isinstance(lay, dict) and lay.get("source") == "commonroad"
        layout = MapLayout.from_dict(lay) if recorded else Layout.from_dict(lay)
    except (KeyError, TypeError, LayoutError) as exc:
        raise ScenarioError(f"{mpath}: field 'layout': {exc}") from None
    if recorded:
        return _load_recorded(root, mpath, data, layout)
    if not isinstance(data.get("net", NET_FILE), str):
        raise ScenarioError(f"{mpath}: field 'net' must be a file name, got {data.get('net')!r}")
    net_file = root / data.get("net", NET_FILE)
    if not net_file.exists():
        raise ScenarioError(f"net file missing: {net_file} (named by {mpath} field 'net')")
    edges, lanes, connections = _net_index(net_file)
    entries = data.get("scenarios", [])
    if not isinstance(entries, list):
        raise ScenarioError(f"{mpath}: field 'scenarios' must be a list, got {type(entries).__name__}")
    scenarios = [_parse_entry(entry, i, mpath, root, edges, lanes, connections) for i, entry in enumerate(entries)]
    if not scenarios:
        raise ScenarioError(f"{mpath}: field 'scenarios' is empty")
    ids = [s.id for s in scenarios]
    if len(set(ids)) != len(ids):
        raise ScenarioError(f"{mpath}: field 'scenarios' has duplicate ids")
    return ScenarioSet(root, layout, data.get("settings", {}), tuple(scenarios))


def _load_recorded(root: Path, mpath: Path, data: dict, layout: MapLayout) -> ScenarioSet:  # noqa: C901 (one check a field)
    """A set imported from CommonRoad: the lanelet map, the tracks files, the goal regions."""
    from sumo_net.lanelets import LaneletMap, LaneletMapError

    try:
        lmap = LaneletMap.read(root / layout.map_file)
    except LaneletMapError as exc:
        raise ScenarioError(f"{exc} (named by {mpath} field 'layout.map_file')") from None
    if not (root / data.get("net", NET_FILE)).exists():
        raise ScenarioError(f"net file missing: {root / data.get('net', NET_FILE)} (named by {mpath} field 'net')")
    settings = data.get("settings", {})
    t_out = settings.get("time_out") if isinstance(settings, dict) else None
    if not (isinstance(t_out, int | float) and math.isfinite(t_out) and t_out > 0):
        raise ScenarioError(f"{mpath}: field 'settings.time_out' must be a time > 0 [s], got {t_out!r}")
    entries = data.get("scenarios", [])
    if not isinstance(entries, list) or not entries:
        raise ScenarioError(f"{mpath}: field 'scenarios' must be a non-empty list")
    scenarios = []
    for i, entry in enumerate(entries):
        where = f"{mpath}: scenarios[{i}]"
        try:
            sid, split, tracks = str(entry["id"]), entry["split"], entry["tracks"]
            ego, goal = Ego(**entry["ego"]), Goal(**entry["goal"])
            task = RecordedTask.from_dict(entry["commonroad"])
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ScenarioError(f"{where}: missing or malformed field: {type(exc).__name__}: {exc}") from None
        if split not in SPLITS:
            raise ScenarioError(f"{where}.split = {split!r}; must be one of {SPLITS}")
        for name, lane in (("ego", ego.lane), ("goal", goal.lane), *(("commonroad.route", r) for r in task.route)):
            if lane not in lmap.lanelets:
                raise ScenarioError(f"{where}.{name}: {lane!r} is not a lanelet of {root / layout.map_file}")
        if task.route[0] != ego.lane or goal.lane not in task.route:
            raise ScenarioError(f"{where}.commonroad.route must start at ego.lane and pass goal.lane")
        pose = (ego.x, ego.y, ego.heading, ego.speed, ego.s)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in pose) or ego.speed < 0:
            raise ScenarioError(f"{where}.ego: x, y, heading, s must be finite numbers and speed >= 0, got {pose}")
        if not task.goal_polygons or any(len(p) < 3 for p in task.goal_polygons):
            raise ScenarioError(f"{where}.commonroad.goal_polygons: need at least one polygon of >= 3 points")
        if not 0 <= task.time_steps[0] <= task.time_steps[1]:
            raise ScenarioError(f"{where}.commonroad.time_steps must be 0 <= start <= end, got {task.time_steps}")
        if goal.direction not in DIRECTIONS:
            raise ScenarioError(f"{where}.goal.direction = {goal.direction!r}; must be one of {DIRECTIONS}")
        if not isinstance(tracks, str) or not (root / tracks).is_file():
            raise ScenarioError(f"{where}.tracks: tracks file missing: {root / str(tracks)}")
        scenarios.append(Scenario(sid, split, ego, goal, (), (), "", tracks, task))
    ids = [s.id for s in scenarios]
    if len(set(ids)) != len(ids):
        raise ScenarioError(f"{mpath}: field 'scenarios' has duplicate ids")
    return ScenarioSet(root, layout, settings, tuple(scenarios))


def _parse_entry(
    entry: dict,
    i: int,
    mpath: Path,
    root: Path,
    edges: set[str],
    lanes: dict[str, float],
    connections: set[tuple[str, str]] = frozenset(),
) -> Scenario:
    where = f"{mpath}: scenarios[{i}]"
    try:
        sid, split = str(entry["id"]), entry["split"]
        ego = Ego(**entry["ego"])
        goal = Goal(**entry["goal"])
        routes_file = entry["routes"]
    except (KeyError, TypeError) as exc:
        raise ScenarioError(f"{where}: missing or unknown field: {exc}") from None
    if split not in SPLITS:
        raise ScenarioError(f"{where}.split = {split!r}; must be one of {SPLITS}")
    for name, lane, s in (("ego", ego.lane, ego.s), ("goal", goal.lane, goal.s_max)):
        if lane not in lanes:
            raise ScenarioError(f"{where}.{name}.lane = {lane!r} is not a lane of the net")
        if not (isinstance(s, int | float) and math.isfinite(s) and 0 <= s <= lanes[lane]):
            raise ScenarioError(f"{where}.{name}: arc length {s!r} is outside lane {lane!r} (0..{lanes[lane]})")
    if not (isinstance(ego.speed, int | float) and math.isfinite(ego.speed) and ego.speed >= 0):
        raise ScenarioError(f"{where}.ego.speed = {ego.speed!r} must be a number >= 0")
    if not (isinstance(goal.s_min, int | float) and 0 <= goal.s_min < goal.s_max):
        raise ScenarioError(f"{where}.goal: need 0 <= s_min < s_max, got {goal.s_min}, {goal.s_max}")
    if not (isinstance(goal.heading_tolerance, int | float) and 0 < goal.heading_tolerance < math.pi):
        raise ScenarioError(f"{where}.goal.heading_tolerance = {goal.heading_tolerance!r} must be in (0, pi)")
    if goal.direction not in DIRECTIONS:
        raise ScenarioError(f"{where}.goal.direction = {goal.direction!r}; must be one of {DIRECTIONS}")
    if not isinstance(routes_file, str) or not (root / routes_file).is_file():
        raise ScenarioError(f"{where}.routes: routes file missing: {root / str(routes_file)}")
    vtypes, targets = read_routes(root / routes_file, edges)
    _check_targets(root / routes_file, targets, lanes, connections)
    return Scenario(sid, split, ego, goal, targets, vtypes, routes_file)


def _check_targets(
    path: Path, targets: tuple[Target, ...], lanes: dict[str, float], connections: set[tuple[str, str]]
) -> None:
    """What SUMO would refuse at insertion: a depart lane or position off the first edge, a
    route through edges that are not connected."""
    for t in targets:
        where = f"{path}: <vehicle id={t.id!r}>"
        lane = f"{t.edges[0]}_{t.depart_lane}"
        if lane not in lanes:
            raise ScenarioError(
                f"{where} attribute 'departLane' = {t.depart_lane}: edge {t.edges[0]!r} has no such lane"
            )
        if t.depart_pos > lanes[lane]:
            raise ScenarioError(
                f"{where} attribute 'departPos' = {t.depart_pos} is beyond the end of lane {lane!r} ({lanes[lane]} m)"
            )
        for a, b in zip(t.edges[:-1], t.edges[1:], strict=True):
            if connections and (a, b) not in connections:
                raise ScenarioError(f"{where} attribute 'route': edge {a!r} is not connected to {b!r}")


def scenario_set_hash(root: str | Path) -> str:
    """Content hash of a scenario set: SHA-256 over the manifest, the net and every routes file
    the manifest names (in manifest order), each prefixed by its relative name and size.

    Two sets with the same scenario ids but other nets, routes, egos or goals get other hashes;
    copying or moving a set keeps its hash. Recorded episodes store it (``junction replay``
    refuses a set whose hash differs).

    Raises:
        ScenarioError: the manifest is unreadable or a file it names is missing.
    """
    root = Path(root)
    mpath = root / MANIFEST
    try:
        manifest = mpath.read_bytes()
        data = json.loads(manifest.decode("utf-8"))
        names = [str(data.get("net", NET_FILE))]
        lay = data.get("layout")
        if isinstance(lay, dict) and lay.get("source") == "commonroad":
            names.append(str(lay.get("map_file", MAP_FILE)))
        names += [str(e["tracks"] if "tracks" in e else e["routes"]) for e in data["scenarios"]]
    except OSError as exc:
        raise ScenarioError(f"{mpath}: cannot read the manifest: {exc.strerror or exc}") from None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ScenarioError(f"{mpath}: malformed manifest ({type(exc).__name__}: {exc})") from None
    digest = hashlib.sha256()
    for name, blob in [(MANIFEST, manifest), *((n, None) for n in names)]:
        if blob is None:
            try:
                blob = (root / name).read_bytes()
            except OSError as exc:
                raise ScenarioError(
                    f"{root / name}: cannot read it ({exc.strerror or exc}), named by {mpath}"
                ) from None
        digest.update(f"{name}\0{len(blob)}\0".encode())
        digest.update(blob)
    return digest.hexdigest()
