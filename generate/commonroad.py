"""``junction import-commonroad``: CommonRoad 2020a scenarios as a scenario set.

Each file is read with ``commonroad-io``; all files of one set must share one lanelet network (the
``ZAM_Tjunction-1`` benchmark's 547 do). The set holds:

    DIR/manifest.json        layout {kind, name, map_file, source: commonroad}, the split rule, per
                             scenario: ego start (exact pose), goal, route, goal region, time window
    DIR/map.json             the lanelet network (:class:`sumo_net.lanelets.LaneletMap`)
    DIR/net.net.xml          the map as a SUMO net (lanelets -> plain XML -> netconvert), for sumo-gui
    DIR/tracks/<id>.csv      the obstacles' recorded states at every time step, exactly as in the file

Rules (CommonRoad-RL 2023.1.3 where the paper is silent):

- the ego starts at the planning problem's initial state (position = its centre, orientation, speed);
- the goal is the planning problem's goal position (its shapes; a goal given as lanelets gets their
  polygons), reached by position only (CommonRoad-RL's ``relax_is_goal_reached: True``); the goal's
  time and speed windows are kept for the strict check (``EnvConfig.goal_check="strict"``);
- an episode lasts until the goal's time-window end (147 steps for ZAM_Tjunction);
- the reference path follows the lanelet graph from the start lanelet to the goal lanelet, and on to
  the goal lanelet's first successor (if any), so that the waypoints run on past a goal that ends in
  the junction;
- dynamic obstacles with a rectangle shape become targets with their recorded states; a static
  obstacle is a target standing at its position for the whole episode; any other shape (a circle,
  a polygon) is refused, as are more than 5 obstacles, a file without exactly one planning problem,
  a file that is not CommonRoad XML or of another format than 2020a;
- the split: the files sorted by benchmark id, permuted by ``numpy.random.default_rng(seed)``, the
  first ``train`` in ``train``, the rest in ``test`` (the paper: 380 / 164; it does not say which).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import math
import os
import shutil
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from generate.scenario import (
    MAP_FILE,
    NET_FILE,
    Ego,
    Goal,
    MapLayout,
    RecordedTask,
    Scenario,
    ScenarioError,
    manifest_dict,
    write_tracks,
)
from sumo_net.lanelets import Lanelet, LaneletMap, LaneletMapError, write_net

FORMATS = ("2020a",)
MAX_OBSTACLES = 5


class CommonRoadError(ScenarioError):
    """A CommonRoad file cannot become a scenario; the message names the file."""


@dataclass(frozen=True)
class Imported:
    """One file, read: its map, its scenario (without split) and its tracks' rows."""

    lmap: LaneletMap
    scenario: Scenario
    rows: list[tuple]
    steps: int  # the goal's time-window end [steps]


def _format_of(path: Path) -> str:
    from lxml import etree

    try:
        for _, el in etree.iterparse(str(path), events=("start",)):
            if el.tag != "commonRoad":
                raise CommonRoadError(f"{path}: not a CommonRoad file (root element <{el.tag}>, expected <commonRoad>)")
            return str(el.get("commonRoadVersion", ""))
    except etree.XMLSyntaxError as exc:
        raise CommonRoadError(f"{path}: not a CommonRoad file (malformed XML: {' '.join(str(exc).split())})") from None
    except OSError as exc:
        raise CommonRoadError(f"{path}: cannot read it: {exc}") from None
    raise CommonRoadError(f"{path}: not a CommonRoad file (empty)")


def read_map(network, name: str) -> LaneletMap:
    """A commonroad-io ``LaneletNetwork`` as a :class:`LaneletMap`."""
    lanelets = {}
    for ll in sorted(network.lanelets, key=lambda x: x.lanelet_id):
        lid = str(ll.lanelet_id)
        lanelets[lid] = Lanelet(
            lid,
            np.asarray(ll.left_vertices, dtype=float),
            np.asarray(ll.right_vertices, dtype=float),
            tuple(str(s) for s in ll.successor),
        )
    turns = []
    for inter in network.intersections:
        for inc in inter.incomings:
            for direction, group in (
                ("left", inc.outgoing_left),
                ("straight", inc.outgoing_straight),
                ("right", inc.outgoing_right),
            ):
                for a in sorted(inc.incoming_lanelets):
                    for b in sorted(group):
                        turns.append((str(a), direction, str(b)))
    return LaneletMap(name, lanelets, tuple(sorted(turns)))


def _polygons(shape) -> list[np.ndarray]:
    """The vertex arrays of a commonroad-io goal position (an occupancy group, a polygon, rectangle or
    circle occupancy: anything with ``occupancies`` or a ``shapely_object``)."""
    if hasattr(shape, "occupancies"):
        return [p for occ in shape.occupancies for p in _polygons(occ)]
    geom = getattr(shape, "shapely_object", None)
    if geom is None and hasattr(shape, "exterior"):
        geom = shape
    if geom is None or not hasattr(geom, "exterior"):
        raise TypeError(f"unsupported goal shape {type(shape).__name__}")
    return [np.asarray(geom.exterior.coords, dtype=float)[:-1, :2]]


def _interval(value) -> tuple[float, float] | None:
    if value is None:
        return None
    if hasattr(value, "start"):
        return float(value.start), float(value.end)
    return float(value), float(value)


def read_file(path: Path) -> Imported:
    """One CommonRoad file as a scenario (see the module's rules)."""
    path = Path(path)
    fmt = _format_of(path)
    if fmt not in FORMATS:
        raise CommonRoadError(
            f"{path}: CommonRoad format {fmt or '(none given)'!r} is not supported; this import reads {FORMATS} "
            "(convert older files with CommonRoad's scenario-designer)"
        )
    from commonroad.common.file_reader import CommonRoadFileReader

    # commonroad-io prints and logs a line per 2020a tag it maps to its successor: kept off the terminal
    log = logging.getLogger("commonroad")
    level = log.level
    try:
        log.setLevel(logging.ERROR)
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            scenario, problems = CommonRoadFileReader(str(path)).open()
    except Exception as exc:  # commonroad-io raises many kinds on a damaged file
        raise CommonRoadError(f"{path}: commonroad-io cannot read it ({_one_line(exc)})") from None
    finally:
        log.setLevel(level)
    try:
        return _imported(path, scenario, problems)
    except CommonRoadError:
        raise
    except Exception as exc:  # a value commonroad-io passed on (None for a position, a NaN vertex for GEOS, ...)
        raise CommonRoadError(f"{path}: cannot become a scenario ({_one_line(exc)})") from None


def _one_line(exc: BaseException) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def _finite(path: Path, what: str, *values) -> None:
    bad = [v for v in values if not math.isfinite(float(v))]
    if bad:
        raise CommonRoadError(f"{path}: {what} holds a non-finite value ({bad[0]})")


def _imported(path: Path, scenario, problems) -> Imported:
    pps = list(problems.planning_problem_dict.values())
    if len(pps) != 1:
        raise CommonRoadError(f"{path}: holds {len(pps)} planning problems, a scenario needs exactly one")
    pp = pps[0]
    if not math.isclose(float(scenario.dt), 0.1):
        raise CommonRoadError(f"{path}: time step {scenario.dt} s; the environment steps 0.1 s")
    name = str(scenario.scenario_id).split("_")
    lmap = read_map(scenario.lanelet_network, "_".join(name[:2]) if len(name) >= 2 else str(scenario.scenario_id))
    for ll in lmap.lanelets.values():
        _finite(path, f"lanelet {ll.id}'s bounds", *ll.left.ravel(), *ll.right.ravel())
    sid = str(scenario.scenario_id)

    polys, goal_lanelets, time_steps, speed = _goal_of(path, pp, lmap)
    for p in polys:
        _finite(path, "the goal region", *np.asarray(p, dtype=float).ravel())
    bad_speed = speed is not None and not all(map(math.isfinite, speed))
    if not 0 <= time_steps[0] <= time_steps[1] < 1_000_000 or bad_speed:
        raise CommonRoadError(f"{path}: the goal's time window {time_steps} or speed window {speed} is out of range")

    # the ego's start and its route
    st = pp.initial_state
    x0, y0 = (float(v) for v in st.position[:2])
    yaw0, v0 = float(st.orientation), float(st.velocity)
    _finite(path, "the ego's initial state", x0, y0, yaw0, v0)
    starts = lmap.lanelets_at(x0, y0)
    if not starts:
        raise CommonRoadError(f"{path}: the ego's initial position ({x0:.2f}, {y0:.2f}) is on no lanelet")
    if not goal_lanelets:
        from shapely.geometry import Polygon as ShapelyPolygon

        goal_area = ShapelyPolygon(polys[0])
        goal_lanelets = [ll.id for ll in lmap.lanelets.values() if ll.polygon.intersection(goal_area).area > 0.5]
    route, why = None, ""
    for start in sorted(starts, key=lambda lid: _heading_gap(lmap.get(lid), x0, y0, yaw0)):
        for g in goal_lanelets:
            try:
                route = lmap.route(start, g)
                break
            except LaneletMapError as exc:
                why = str(exc)
        if route:
            break
    if route is None:
        raise CommonRoadError(f"{path}: the goal cannot be reached along the lanelets ({why})")
    goal_lane = route[-1]
    succ = lmap.get(goal_lane).successors
    full_route = (*route, succ[0]) if succ else route
    path_xy = lmap.route_path(full_route)
    s0 = _project(path_xy.xy, path_xy.s, x0, y0)
    goal_start = float(path_xy.lane_start[len(route) - 1])
    ego = Ego(lane=route[0], s=round(s0, 6), speed=v0, x=x0, y=y0, heading=yaw0)
    gl = lmap.get(goal_lane)
    direction = lmap.direction(full_route)
    g = Goal(lane=goal_lane, direction=direction, s_min=0.0, s_max=round(gl.length, 6), heading_tolerance=math.pi)
    del goal_start

    rows = _obstacle_rows(path, scenario, int(time_steps[1]))
    horizon = int(time_steps[1])
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    task = RecordedTask(
        source=path.name,
        sha256=digest,
        route=full_route,
        goal_polygons=tuple(tuple((round(float(a), 6), round(float(b), 6)) for a, b in p) for p in polys),
        time_steps=(int(time_steps[0]), int(time_steps[1])),
        speed=speed,
    )
    sc = Scenario(sid, "train", ego, g, (), (), "", f"tracks/{sid}.csv", task)
    return Imported(lmap, sc, rows, horizon)


def _goal_of(path: Path, pp, lmap: LaneletMap):
    """(polygons, goal lanelets, time window, speed window) of a planning problem's goal."""
    goal = pp.goal
    if len(goal.state_list) != 1:
        raise CommonRoadError(f"{path}: the planning problem's goal has {len(goal.state_list)} states; one is read")
    gs = goal.state_list[0]
    goal_lanelets = [str(x) for ids in (goal.lanelets_of_goal_position or {}).values() for x in ids]
    if getattr(gs, "position", None) is not None:
        try:
            polys = _polygons(gs.position)
        except TypeError as exc:
            raise CommonRoadError(f"{path}: the goal position: {exc}") from None
    elif goal_lanelets:
        polys = [np.asarray(lmap.get(g).polygon.exterior.coords)[:-1] for g in goal_lanelets]
    else:
        raise CommonRoadError(f"{path}: the goal has no position; an episode needs a goal region")
    time_steps = _interval(getattr(gs, "time_step", None))
    if time_steps is None:
        raise CommonRoadError(f"{path}: the goal has no time window; its end is the episode's length")
    speed = _interval(getattr(gs, "velocity", None))

    return polys, goal_lanelets, time_steps, speed


def _obstacle_rows(path: Path, scenario, horizon: int) -> list[tuple]:
    """The tracks' rows of a scenario's obstacles (see the module's rules for what is refused)."""
    from commonroad.geometry.obstacle_shapes.rect_obstacle_shape import RectObstacleShape
    from commonroad.scenario.obstacle import DynamicObstacle, StaticObstacle

    rows = []
    obstacles = list(scenario.dynamic_obstacles) + list(scenario.static_obstacles)
    if len(obstacles) > MAX_OBSTACLES:
        raise CommonRoadError(
            f"{path}: holds {len(obstacles)} obstacles; the observation's target slots hold {MAX_OBSTACLES}"
        )
    for ob in sorted(obstacles, key=lambda o: o.obstacle_id):
        shape = ob.obstacle_shape
        if not isinstance(shape, RectObstacleShape) or abs(float(getattr(shape, "origin_x_shift", 0.0))) > 1e-9:
            raise CommonRoadError(
                f"{path}: obstacle {ob.obstacle_id} ({ob.obstacle_type.value}) has a {type(shape).__name__} "
                "shape; targets are rectangles about their position"
            )
        length, width = float(shape.length), float(shape.width)
        if not (math.isfinite(length) and math.isfinite(width) and length > 0 and width > 0):
            raise CommonRoadError(f"{path}: obstacle {ob.obstacle_id} has a size of {length} x {width} m")
        if isinstance(ob, StaticObstacle):
            s = ob.initial_state
            for k in range(horizon + 1):
                rows.append((ob.obstacle_id, k, *_state(s, 0.0), length, width))
            continue
        if not isinstance(ob, DynamicObstacle):
            raise CommonRoadError(f"{path}: obstacle {ob.obstacle_id} is neither dynamic nor static")
        states = [ob.initial_state]
        traj = getattr(ob.prediction, "trajectory", None)
        if traj is None:
            raise CommonRoadError(
                f"{path}: obstacle {ob.obstacle_id} has a {type(ob.prediction).__name__}; only trajectories replay"
            )
        states += list(traj.state_list)
        for s in states:
            row = (ob.obstacle_id, int(s.time_step), *_state(s, None), length, width)
            _finite(path, f"obstacle {ob.obstacle_id}'s state at step {row[1]}", *row[2:])
            rows.append(row)
    return rows


def _state(s, speed: float | None) -> tuple[float, float, float, float]:
    x, y = (float(v) for v in s.position[:2])
    v = float(s.velocity) if speed is None else speed
    return x, y, v, float(s.orientation)


def _heading_gap(ll: Lanelet, x: float, y: float, yaw: float) -> float:
    c = ll.centre
    i = int(np.argmin(np.hypot(c[:, 0] - x, c[:, 1] - y)))
    j = min(i + 1, len(c) - 1)
    i = j - 1
    h = math.atan2(c[j, 1] - c[i, 1], c[j, 0] - c[i, 0])
    return abs(math.remainder(h - yaw, 2 * math.pi))


def _project(xy: np.ndarray, s: np.ndarray, x: float, y: float) -> float:
    """Arc length of the point of polyline ``xy`` (arc lengths ``s``) nearest to (x, y)."""
    a, b = xy[:-1], xy[1:]
    d = b - a
    t = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / np.maximum((d**2).sum(1), 1e-12), 0, 1)
    px, py = a[:, 0] + t * d[:, 0], a[:, 1] + t * d[:, 1]
    k = int(np.argmin((px - x) ** 2 + (py - y) ** 2))
    return float(s[k] + t[k] * (s[k + 1] - s[k]))


def read_files(files: list[Path], progress=None, workers: int | None = None):
    """:func:`read_file` of each file, in worker processes (yielded in order).

    commonroad-io pins ``protobuf==3.20.2``, which Ray and TensorBoard cannot run with; the project
    installs it without its dependencies (``pip install --no-deps commonroad-io==2026.1``) beside a
    newer protobuf, whose C implementation refuses commonroad-io's generated protobuf modules. The
    workers therefore run protobuf's pure-Python implementation (``PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION``;
    set before they start, as it must be), which reads the XML files as fast; this process keeps its own.
    """
    import concurrent.futures
    import multiprocessing
    import sys

    workers = workers or max(1, min(len(files) // 16, os.cpu_count() or 1, 8))
    in_process = workers == 1 and ("google.protobuf" not in sys.modules or os.environ.get(PROTOBUF_ENV) == "python")
    if in_process:  # protobuf not loaded yet (or pure Python already): read here, no worker to start
        os.environ[PROTOBUF_ENV] = "python"
        results = map(read_file, files)
        yield from progress(results, len(files)) if progress else results
        return
    old = os.environ.get(PROTOBUF_ENV)
    os.environ[PROTOBUF_ENV] = "python"
    try:
        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            results = pool.map(read_file, files, chunksize=8)
            yield from progress(results, len(files)) if progress else results
    finally:
        if old is None:
            os.environ.pop(PROTOBUF_ENV, None)
        else:
            os.environ[PROTOBUF_ENV] = old


PROTOBUF_ENV = "PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION"


def list_files(sources: list[Path]) -> list[Path]:
    """The ``.xml`` files named or inside the named directories, sorted by name."""
    files = []
    for src in sources:
        src = Path(src)
        if src.is_dir():
            files += sorted(p for p in src.rglob("*.xml") if p.is_file())
        elif src.is_file():
            files.append(src)
        else:
            raise CommonRoadError(f"{src}: no such file or directory")
    if not files:
        raise CommonRoadError(f"no .xml files in {', '.join(map(str, sources))}")
    return sorted(set(files), key=lambda p: p.name)


def split_ids(ids: list[str], n_train: int, seed: int) -> dict[str, str]:
    """The split rule: ``ids`` sorted, permuted by ``default_rng(seed)``, the first ``n_train`` train."""
    ordered = sorted(ids)
    perm = np.random.default_rng(seed).permutation(len(ordered))
    return {ordered[j]: ("train" if r < n_train else "test") for r, j in enumerate(perm)}


def default_kind(map_name: str) -> str:
    """``ZAM_Tjunction-1`` -> ``zam-tjunction`` (the map's location and name, lower case)."""
    base = map_name.rsplit("-", 1)[0] if map_name.rsplit("-", 1)[-1].isdigit() else map_name
    return base.replace("_", "-").lower()


def require_reader() -> None:
    """Refuse, with the command that installs it, when commonroad-io is missing (found without importing it:
    the reader loads protobuf, which :func:`read_files` sets up per process)."""
    import importlib.util

    if importlib.util.find_spec("commonroad") is None:
        raise CommonRoadError(
            "commonroad-io is not installed: pip install --no-deps commonroad-io==2026.1 (--no-deps: it pins a "
            "protobuf that Ray refuses; the rest of what it needs comes with this project)"
        )


def import_set(
    sources: list[Path],
    out: Path,
    n_train: int | None = None,
    seed: int = 0,
    kind: str | None = None,
    force: bool = False,
    progress=None,
) -> Path:
    """Import CommonRoad files into the scenario set ``out`` (written whole or not at all)."""
    from generate.writer import check_set_output, publish_set

    require_reader()
    files = list_files(sources)
    out = check_set_output(Path(out), force)
    n_train = round(0.7 * len(files)) if n_train is None else n_train
    if not 0 <= n_train <= len(files):
        raise CommonRoadError(f"--train {n_train}: must be in [0, {len(files)}] (the number of files)")
    items = []
    lmap = None
    for f, item in zip(files, read_files(files, progress), strict=True):
        if lmap is None:
            lmap = item.lmap
        elif item.lmap.to_dict()["lanelets"] != lmap.to_dict()["lanelets"]:
            raise CommonRoadError(
                f"{f}: its lanelet network differs from {files[0]}'s; a set holds one map (import each map apart)"
            )
        items.append(item)
    ids = [it.scenario.id for it in items]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise CommonRoadError(f"benchmark id(s) {dupes[:3]} appear in more than one file")
    steps = {it.steps for it in items}
    if len(steps) != 1:
        raise CommonRoadError(
            f"the goals' time windows end at {sorted(steps)} steps; a set has one episode length (import them apart)"
        )
    split = split_ids(ids, n_train, seed)
    kind = kind or default_kind(lmap.name)
    layout = MapLayout(kind=kind, name=lmap.name)
    MapLayout.from_dict(layout.to_dict())  # the kind's checks
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-{os.getpid()}-", dir=out.parent))
    try:
        lmap.write(tmp / MAP_FILE)
        write_net(lmap, tmp / NET_FILE)
        (tmp / "tracks").mkdir()
        scenarios = []
        for it in sorted(items, key=lambda it: it.scenario.id):
            sc = it.scenario
            sc = Scenario(sc.id, split[sc.id], sc.ego, sc.goal, (), (), "", sc.tracks_file, sc.recorded)
            write_tracks(it.rows, tmp / sc.tracks_file)
            scenarios.append(sc)
        (step,) = steps
        settings = {
            "source": "commonroad",
            "files": len(files),
            "train": n_train,
            "seed": seed,
            "split_rule": "ids sorted, numpy.random.default_rng(seed).permutation, the first `train` in train",
            "time_out": round(step * 0.1, 6),
        }
        publish_set(tmp, out, manifest_dict(layout, settings, scenarios))
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
