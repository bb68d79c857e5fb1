"""``sumo_net``: layouts, netconvert builds (cache, tiles, errors) and road geometry.

Everything runs the real netconvert and the real SUMO (libsumo); nothing is mocked except
where a test needs netconvert to fail or wants to count its runs.
"""

from __future__ import annotations

import itertools
import math
import subprocess

import numpy as np
import pytest
import shapely
import sumolib.geomhelper as gh

import sumo_net.build as build
from env.physics.road import road_geometry
from sumo_net.build import NetBuildError, build_net, tile_origin
from sumo_net.geometry import (
    GeometryError,
    drivable_area,
    drivable_areas,
    lateral_clearance,
    read_net,
    route_lanes,
    route_path,
)
from sumo_net.layout import FOUR_WAY, LAYOUTS, T_JUNCTION, Layout, LayoutError

LAYOUT_CASES = {
    "four-way": FOUR_WAY,
    "t-junction": T_JUNCTION,
    "four-way-right_before_left": Layout("four-way", junction_type="right_before_left"),
    "four-way-allway_stop": Layout("four-way", junction_type="allway_stop"),
    "t-junction-right_before_left": Layout("t-junction", junction_type="right_before_left"),
    "four-way-2-lanes": Layout("four-way", lanes=2),
    "t-junction-2-lanes": Layout("t-junction", lanes=2),
    "four-way-north-south-major": Layout("four-way", major_road="north-south"),
}
GEOMETRY_CASES = ["four-way", "t-junction", "four-way-2-lanes", "t-junction-2-lanes", "four-way-allway_stop"]

# SUMO writes lane lengths and shape coordinates with 2 decimals, so a lane's stored length
# and the length of its stored shape differ by rounding only: at most 0.0098 m seen in 1.28.
LANE_LENGTH_TOL = 0.015  # [m] per lane


def _incoming_connections(net):
    """(incoming lane, outgoing lane, direction) of every connection from a normal edge."""
    return [
        (lane.getID(), conn.getToLane().getID(), conn.getDirection())
        for edge in net.getEdges(withInternal=False)
        for lane in edge.getLanes()
        for conn in lane.getOutgoing()
    ]


def _shape_length(shape) -> float:
    return sum(math.dist(p[:2], q[:2]) for p, q in itertools.pairwise(shape))


def _angle_diff(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


# ---------------------------------------------------------------- layouts


def test_unregulated_junction_is_refused_with_a_reason():
    with pytest.raises(LayoutError, match="unregulated") as info:
        Layout(junction_type="unregulated")
    message = str(info.value)
    assert "collision" in message  # says why
    assert "priority" in message  # and what to use instead


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kind": "roundabout"}, "kind"),
        ({"junction_type": "traffic_light"}, "junction_type"),
        ({"major_road": "diagonal"}, "major_road"),
        ({"kind": "t-junction", "major_road": "north-south"}, "major road"),
        ({"lanes": 0}, "lanes"),
        ({"lanes": 5}, "lanes"),
        ({"lanes": 1.5}, "lanes"),
        ({"lanes": 2.0}, "lanes"),  # netconvert refuses numLanes="2.0"
        ({"lanes": "2"}, "lanes"),
        ({"lanes": True}, "lanes"),
        ({"arm_length": 10.0}, "arm_length"),
        ({"arm_length": float("nan")}, "arm_length"),
        ({"arm_length": "100"}, "arm_length"),
        ({"arm_length": None}, "arm_length"),
        ({"lane_width": 10.0}, "lane_width"),
        ({"speed_limit": 0.0}, "speed_limit"),
        ({"speed_limit": float("inf")}, "speed_limit"),
    ],
)
def test_bad_layout_parameters_raise_layout_error(kwargs, field):
    with pytest.raises(LayoutError, match=field):
        Layout(**kwargs)


def test_layout_from_dict_round_trip_and_unknown_fields():
    lay = Layout("t-junction", lanes=2, arm_length=80.0)
    assert Layout.from_dict(lay.to_dict()) == lay
    with pytest.raises(LayoutError, match="colour"):
        Layout.from_dict({**lay.to_dict(), "colour": "red"})


def test_layout_key_is_stable_and_distinguishes_parameters():
    assert FOUR_WAY.key() == Layout("four-way").key()
    keys = {lay.key() for lay in LAYOUT_CASES.values()}
    assert len(keys) == len(LAYOUT_CASES)
    assert set(LAYOUTS) == {"four-way", "t-junction"}
    assert T_JUNCTION.arms == ("E", "S", "W")
    assert FOUR_WAY.is_major("E") and FOUR_WAY.is_major("W") and not FOUR_WAY.is_major("S")


# ---------------------------------------------------------------- builds


@pytest.mark.parametrize("name", list(LAYOUT_CASES))
def test_every_layout_builds_and_drives_in_sumo(name, sumo):
    """The net loads in SUMO and a vehicle added on a turn through the junction arrives."""
    layout = LAYOUT_CASES[name]
    net_file = build_net(layout)
    assert net_file.exists() and net_file.suffixes[-2:] == [".net", ".xml"]
    net = read_net(str(net_file))
    assert {e.getID() for e in net.getEdges(withInternal=False)} == {
        f"{arm}_{d}" for arm in layout.arms for d in ("in", "out")
    }
    assert all(len(e.getLanes()) == layout.lanes for e in net.getEdges(withInternal=False))
    assert net.getNode("C").getType() == layout.junction_type

    traci = sumo(
        [
            "-n",
            net_file,
            "--step-length",
            "0.1",
            "--no-step-log",
            "true",
            "--collision.check-junctions",
            "true",
            "--collision.action",
            "warn",
        ]
    )
    # one vehicle per turn from every arm, leaving 15 s apart so that they never meet
    routes = sorted(
        (f"{arm}_in", to_edge.getID()) for arm in layout.arms for to_edge in net.getEdge(f"{arm}_in").getOutgoing()
    )
    assert len(routes) == len(layout.arms) * (len(layout.arms) - 1)
    for k, (src, dst) in enumerate(routes):
        traci.route.add(f"r{k}", [src, dst])
        traci.vehicle.add(f"v{k}", f"r{k}", depart=str(15.0 * k), departLane="best")
    arrived, collisions, seen_internal = set(), 0, set()
    for _ in range(int((15.0 * len(routes) + 45.0) / 0.1)):
        traci.simulationStep()
        arrived.update(traci.simulation.getArrivedIDList())
        collisions += traci.simulation.getCollidingVehiclesNumber()
        seen_internal.update(v for v in traci.vehicle.getIDList() if traci.vehicle.getRoadID(v).startswith(":"))
        if len(arrived) == len(routes):
            break
    everyone = {f"v{k}" for k in range(len(routes))}
    assert arrived == everyone and seen_internal == everyone
    assert collisions == 0 and traci.simulation.getStartingTeleportNumber() == 0


def test_build_is_cached_and_does_not_rerun_netconvert(monkeypatch, fourway_net):
    runs = []
    real_run = subprocess.run

    def counting_run(cmd, *args, **kwargs):
        runs.append(cmd)
        return real_run(cmd, *args, **kwargs)

    monkeypatch.setattr(build.subprocess, "run", counting_run)
    before = fourway_net.stat().st_mtime_ns
    assert build_net(FOUR_WAY) == fourway_net
    assert build_net(Layout("four-way")) == fourway_net
    assert runs == []
    assert fourway_net.stat().st_mtime_ns == before
    # a different layout is a different file, built once
    other = build_net(Layout("four-way", arm_length=61.0))
    assert other != fourway_net and len(runs) == 1
    assert build_net(Layout("four-way", arm_length=61.0)) == other and len(runs) == 1


def test_cache_lives_in_the_environment_directory(fourway_net, sumo_cache):
    assert fourway_net.parent == sumo_cache / "nets"
    assert build.cache_dir() == sumo_cache / "nets"


def test_builds_are_byte_identical(tmp_path, fourway_net):
    a = build_net(FOUR_WAY, out=tmp_path / "a.net.xml")
    b = build_net(FOUR_WAY, out=tmp_path / "b.net.xml")
    assert a.read_bytes() == b.read_bytes() == fourway_net.read_bytes()
    assert b"<!-- sumo-junction-rl layout" in a.read_bytes()
    assert str(tmp_path).encode() not in a.read_bytes()  # no temporary paths in the file


def test_build_into_out_replaces_another_layouts_net(tmp_path, fourway_net, tjunction_net):
    out = tmp_path / "net.net.xml"
    build_net(FOUR_WAY, out=out)
    assert out.read_bytes() == fourway_net.read_bytes()
    build_net(T_JUNCTION, out=out)
    assert out.read_bytes() == tjunction_net.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["net.net.xml"]  # no temporary left


def test_netconvert_error_becomes_net_build_error(monkeypatch, tmp_path):
    monkeypatch.setenv("SUMO_JUNCTION_CACHE", str(tmp_path))
    monkeypatch.setattr(build, "netconvert_args", lambda layout: ["--no-such-option", "1"])
    layout = Layout("t-junction", arm_length=77.0)
    with pytest.raises(NetBuildError) as info:
        build_net(layout)
    message = str(info.value)
    assert repr(layout) in message  # names the layout
    assert "no-such-option" in message  # and passes on netconvert's complaint
    assert list((tmp_path / "nets").iterdir()) == []  # nothing half-written in the cache


def test_bad_tiles_raise():
    with pytest.raises(ValueError, match="tiles"):
        build_net(FOUR_WAY, tiles=0)


# ---------------------------------------------------------------- routes and paths


@pytest.fixture(scope="module")
def geometry_nets(fourway_net, tjunction_net):
    return {name: build_net(LAYOUT_CASES[name]) for name in GEOMETRY_CASES}


@pytest.mark.parametrize("name", GEOMETRY_CASES)
def test_route_paths_chain_lane_shapes(name, geometry_nets):
    """For every connection from every arm: the lanes chain through the junction, the path is
    the lanes' shapes end to end, its length is the sum of SUMO's lane lengths and its headings
    are the shape segments' headings."""
    net_file = geometry_nets[name]
    net = read_net(str(net_file))
    connections = _incoming_connections(net)
    assert {lane.split("_")[0] for lane, _, _ in connections} == set(LAYOUT_CASES[name].arms)
    for from_lane, to_lane, direction in connections:
        lanes = route_lanes(net_file, from_lane, to_lane)
        assert lanes[0] == from_lane and lanes[-1] == to_lane
        assert 1 <= len(lanes) - 2 <= 2 and all(lane.startswith(":C_") for lane in lanes[1:-1])
        shapes = [[tuple(p[:2]) for p in net.getLane(lane).getShape()] for lane in lanes]
        for prev, nxt in itertools.pairwise(shapes):  # consecutive lanes meet exactly
            assert math.dist(prev[-1], nxt[0]) < 1e-6

        path = route_path(net_file, lanes)
        assert path.lanes == lanes
        n = len(path.s)
        assert path.xy.shape == (n, 2) and path.heading.shape == (n,) and path.curvature.shape == (n,)
        # the vertices are the shapes' vertices, joints once
        expected = [shapes[0][0]] + [p for shape in shapes for p in shape[1:]]
        np.testing.assert_allclose(path.xy, expected, atol=1e-9)
        # arc length is the distance along the polyline, strictly increasing from 0
        assert path.s[0] == 0.0
        np.testing.assert_allclose(np.diff(path.s), np.hypot(*np.diff(path.xy, axis=0).T), atol=1e-9)
        assert np.all(np.diff(path.s) > 0)
        # lane starts and the total length against SUMO's lane lengths
        sumo_lengths = np.array([net.getLane(lane).getLength() for lane in lanes])
        shape_lengths = np.array([_shape_length(shape) for shape in shapes])
        np.testing.assert_allclose(path.lane_start, np.concatenate([[0.0], np.cumsum(shape_lengths)[:-1]]), atol=1e-9)
        np.testing.assert_allclose(shape_lengths, sumo_lengths, atol=LANE_LENGTH_TOL)
        assert path.length == pytest.approx(shape_lengths.sum(), abs=1e-9)
        assert abs(path.length - sumo_lengths.sum()) <= LANE_LENGTH_TOL * len(lanes)
        np.testing.assert_allclose(path.width, [net.getLane(lane).getWidth() for lane in lanes])
        # heading at each vertex = heading of the shape segment leaving it
        seg_headings = [
            math.atan2(q[1] - p[1], q[0] - p[0])
            for shape in shapes
            for p, q in itertools.pairwise(shape)
            if math.dist(p, q) > 1e-9
        ]
        assert _angle_diff(path.heading[:-1], seg_headings).max() < 1e-9
        assert _angle_diff(path.heading[-1], seg_headings[-1]) < 1e-9
        assert np.all(np.abs(np.diff(path.heading)) < math.pi)  # unwrapped
        # the heading turns by the connection's direction; curvature integrates to that turn
        turn = {"l": math.pi / 2, "s": 0.0, "r": -math.pi / 2}[direction]
        assert path.heading[-1] - path.heading[0] == pytest.approx(turn, abs=1e-3)
        ds = 0.5 * (np.diff(path.s)[:-1] + np.diff(path.s)[1:])
        assert float(np.sum(path.curvature[1:-1] * ds)) == pytest.approx(turn, abs=1e-3)
        # (shape coordinates have 2 decimals: a turn's curvature may wiggle by ~1e-3 1/m; where SUMO splits a
        # left turn's internal lane at its waiting point the raw vertices kink by ~1.4 deg over 0.25 m, so the
        # sign is checked on the 2 m moving average the observation uses, test_curvature_input_* below)
        curv = road_geometry(str(net_file), lanes[0], lanes[-1], (0.0, 1.0), 0.25).curvature
        if direction == "l":
            assert curv.max() > 0.05 and curv.min() > -0.01
        elif direction == "r":
            assert curv.min() < -0.05 and curv.max() < 0.01
        else:
            assert np.abs(path.curvature).max() < 0.01
        # lane_index_at maps arc lengths back to the lanes
        mid = path.lane_start + 0.5 * np.diff(np.append(path.lane_start, path.length))
        assert list(path.lane_index_at(mid)) == list(range(len(lanes)))


def test_left_turn_from_the_major_road_has_two_internal_lanes(fourway_net):
    """On a priority junction the major road's left turn waits inside the junction (an
    internal junction splits it in two internal lanes); the path runs through both."""
    lanes = route_lanes(fourway_net, "E_in_0", "S_out_0")
    assert len(lanes) == 4 and lanes[1].startswith(":C_") and lanes[2].startswith(":C_")
    path = route_path(fourway_net, lanes)
    assert path.lane_start[2] > path.lane_start[1] > path.lane_start[0] == 0.0
    assert path.heading[-1] - path.heading[0] == pytest.approx(math.pi / 2, abs=1e-3)
    # the minor road's left turn crosses in one go
    assert len(route_lanes(fourway_net, "S_in_0", "W_out_0")) == 3


def test_routes_from_the_ego_arm(fourway_net, tjunction_net):
    fw = {
        d: route_lanes(fourway_net, "S_in_0", f"{arm}_out_0")
        for d, arm in (("left", "W"), ("straight", "N"), ("right", "E"))
    }
    assert all(len(lanes) == 3 for lanes in fw.values())
    tj = {d: route_lanes(tjunction_net, "S_in_0", f"{arm}_out_0") for d, arm in (("left", "W"), ("right", "E"))}
    assert all(len(lanes) == 3 for lanes in tj.values())
    with pytest.raises(GeometryError, match="no connection"):
        route_lanes(fourway_net, "S_in_0", "S_out_0")  # no U-turns
    with pytest.raises(GeometryError, match="N_out_0"):
        route_lanes(tjunction_net, "S_in_0", "N_out_0")  # the T has no north arm
    with pytest.raises(GeometryError, match="S_in_3"):
        route_lanes(fourway_net, "S_in_3", "N_out_0")


def test_resample_keeps_the_path(fourway_net):
    path = route_path(fourway_net, route_lanes(fourway_net, "S_in_0", "W_out_0"))
    fine = path.resample(0.5)
    assert fine.length == pytest.approx(path.length)
    np.testing.assert_allclose(np.diff(fine.s), fine.length / (len(fine.s) - 1))
    assert float(np.trapezoid(fine.curvature, fine.s)) == pytest.approx(math.pi / 2, abs=0.02)
    # every resampled point lies on the original polyline
    line = shapely.LineString(path.xy)
    assert max(line.distance(shapely.Point(p)) for p in fine.xy) < 1e-6


# ---------------------------------------------------------------- drivable area


def _lane_points(net, step: float = 1.0) -> np.ndarray:
    pts = []
    for edge in net.getEdges(withInternal=True):
        for lane in edge.getLanes():
            shape = lane.getShape()
            length = gh.polyLength(shape)
            for s in np.linspace(0.01, length - 0.01, max(3, int(length / step))):
                pts.append(gh.positionAtShapeOffset(shape, s))
    return np.asarray(pts)


def _outside_points(net, offset: float) -> np.ndarray:
    """Points ``offset`` beyond the outer (right) edge of every normal edge's rightmost lane."""
    pts = []
    for edge in net.getEdges(withInternal=False):
        lane = edge.getLanes()[0]
        shape = lane.getShape()
        length = gh.polyLength(shape)
        for s in np.linspace(0.0, length, 40):
            x, y = gh.positionAtShapeOffset(shape, s)
            (px, py), (qx, qy) = shape[0][:2], shape[-1][:2]  # straight arms
            h = math.atan2(qy - py, qx - px)
            d = lane.getWidth() / 2 + offset
            pts.append((x + d * math.sin(h), y - d * math.cos(h)))  # right of the driving direction
    return np.asarray(pts)


@pytest.mark.parametrize("name", GEOMETRY_CASES)
def test_drivable_area_contains_lanes_and_stops_at_the_road_edge(name, geometry_nets):
    layout = LAYOUT_CASES[name]
    net = read_net(str(geometry_nets[name]))
    area = drivable_area(geometry_nets[name])
    assert area.is_valid and area.geom_type == "Polygon"
    pts = _lane_points(net)
    assert shapely.contains_xy(area, pts[:, 0], pts[:, 1]).all()
    far = _outside_points(net, 5.0)
    assert not shapely.contains_xy(area, far[:, 0], far[:, 1]).any()
    # the edge is where the outer lane's border is: 5 cm inside and outside of it
    mid_inside = _outside_points(net, -0.05)[10:30]
    mid_outside = _outside_points(net, 0.05)[10:30]
    assert shapely.contains_xy(area, mid_inside[:, 0], mid_inside[:, 1]).all()
    assert not shapely.contains_xy(area, mid_outside[:, 0], mid_outside[:, 1]).any()
    # off the junction's corners, 5 m from both roads
    half = layout.lanes * layout.lane_width
    corners = np.array([(sx * (half + 5.0), sy * (half + 5.0)) for sx in (1, -1) for sy in (1, -1)])
    assert not shapely.contains_xy(area, corners[:, 0], corners[:, 1]).any()
    # the kerbs are rounded (corner_radius, default 8 m), so the corner point is a little under 5 m
    # from the road, and never closer than the rounding allows
    kerb = layout.corner_radius
    closest = min(area.distance(shapely.Point(c)) for c in corners)
    assert kerb - np.hypot(kerb - 5.0, kerb - 5.0) - 0.05 < closest <= 5.0 + 0.02
    if layout.kind == "t-junction":  # nothing north of the through road
        xs = np.linspace(-layout.arm_length, layout.arm_length, 41)
        assert not shapely.contains_xy(area, xs, np.full_like(xs, half + 5.0)).any()
        assert area.bounds[3] == pytest.approx(half, abs=0.02)
    # the area is the road and nothing else: arms of full width and the junction
    top = layout.arm_length if "N" in layout.arms else half
    np.testing.assert_allclose(area.bounds, (-layout.arm_length, -layout.arm_length, layout.arm_length, top), atol=0.02)
    arm_area = len(layout.arms) * 2 * half * (layout.arm_length - half)
    assert arm_area < area.area < arm_area + (2 * half + 2 * 4.0) ** 2


def test_lateral_clearance_on_a_straight_arm(fourway_net):
    path = route_path(fourway_net, route_lanes(fourway_net, "S_in_0", "N_out_0")).resample(5.0)
    left, right = lateral_clearance(path, drivable_area(fourway_net))
    on_arm = (path.xy[:, 1] < -20.0) & (path.xy[:, 1] > -95.0)
    assert on_arm.sum() > 10
    np.testing.assert_allclose(left[on_arm], 1.5 * FOUR_WAY.lane_width, atol=0.02)  # across the oncoming lane
    np.testing.assert_allclose(right[on_arm], 0.5 * FOUR_WAY.lane_width, atol=0.02)


def test_drivable_area_of_a_tiled_net_is_rejected(fourway_net):
    with pytest.raises(GeometryError, match="4 disjoint"):
        drivable_area(build_net(FOUR_WAY, tiles=4))


@pytest.mark.parametrize("layout", [FOUR_WAY, T_JUNCTION], ids=["four-way", "t-junction"])
def test_tiled_net_has_disjoint_prefixed_copies(layout, sumo):
    tiles = 4
    net_file = build_net(layout, tiles=tiles)
    assert net_file != build_net(layout)
    net = read_net(str(net_file))
    single = {e.getID() for e in read_net(str(build_net(layout))).getEdges(withInternal=False)}
    ids = {e.getID() for e in net.getEdges(withInternal=False)}
    assert ids == {f"k{i}_{e}" for i in range(tiles) for e in single}
    assert all(e.getID().startswith(":k") for e in net.getEdges(withInternal=True) if e.getFunction() == "internal")

    areas = drivable_areas(net_file)
    assert len(areas) == tiles
    for a, b in itertools.combinations(areas, 2):
        assert a.distance(b) > 10.0
    # the areas come in tile order and each holds its own tile's lanes and routes
    single_area = drivable_area(build_net(layout))
    for i, area in enumerate(areas):
        ox, oy = tile_origin(layout, i, tiles)
        assert area.area == pytest.approx(single_area.area, rel=1e-6)
        assert area.centroid.x - single_area.centroid.x == pytest.approx(ox, abs=1e-3)
        assert area.centroid.y - single_area.centroid.y == pytest.approx(oy, abs=1e-3)
        lanes = route_lanes(net_file, f"k{i}_E_in_0", f"k{i}_S_out_0")  # the major road's left turn
        assert len(lanes) == 4 and all(lane.startswith(f":k{i}_C") for lane in lanes[1:-1])
        path = route_path(net_file, lanes)
        assert shapely.contains_xy(area, path.xy[1:-1, 0], path.xy[1:-1, 1]).all()
        assert path.length == pytest.approx(
            route_path(
                build_net(layout), ("E_in_0", *(lane.replace(f"k{i}_", "") for lane in lanes[1:-1]), "S_out_0")
            ).length,
            abs=1e-6,
        )

    # and SUMO drives one vehicle per tile at the same time
    traci = sumo(["-n", net_file, "--step-length", "0.1", "--no-step-log", "true"])
    for i in range(tiles):
        traci.route.add(f"r{i}", [f"k{i}_E_in", f"k{i}_S_out"])
        traci.vehicle.add(f"v{i}", f"r{i}")
    arrived = set()
    for _ in range(600):
        traci.simulationStep()
        arrived.update(traci.simulation.getArrivedIDList())
    assert arrived == {f"v{i}" for i in range(tiles)}
