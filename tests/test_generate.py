"""``generate``: scenario sampling, the files of a set, their validation, and the scenarios
driven by SUMO (libsumo)."""

from __future__ import annotations

import collections
import dataclasses
import filecmp
import itertools
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import sumolib.geomhelper as gh
from shapely.geometry import Polygon

from generate.sampling import PAPER_COUNTS, GeneratorSettings, Sampler, default_settings
from generate.scenario import (
    MANIFEST,
    NET_FILE,
    SCHEMA,
    SCHEMA_VERSION,
    ScenarioError,
    load_scenario_set,
)
from generate.writer import OutputExistsError, generate_set, sample_set
from sumo_net.build import build_net
from sumo_net.geometry import read_net, route_lanes
from sumo_net.layout import FOUR_WAY, T_JUNCTION, Layout

EGO_EXITS = {  # ego on S_in: direction -> exit edge
    "four-way": {"left": "W_out", "straight": "N_out", "right": "E_out"},
    "t-junction": {"left": "W_out", "right": "E_out"},
}
STEP = 0.1  # [s]
SIM_STEPS = 300


def _files(root: Path) -> list[str]:
    """The set's files; not the trajectory-bank cache (``.cache/``) that envs write beside them."""
    return sorted(
        str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and ".cache" not in p.relative_to(root).parts
    )


def _footprint(shape, s_centre: float, length: float, width: float) -> Polygon:
    """Oriented rectangle of a vehicle centred at arc length ``s_centre`` of a lane shape."""
    x, y = gh.positionAtShapeOffset(shape, s_centre)
    back = gh.positionAtShapeOffset(shape, max(s_centre - 0.5, 0.0))
    front = gh.positionAtShapeOffset(shape, s_centre + 0.5)
    h = math.atan2(front[1] - back[1], front[0] - back[0])
    c, s = math.cos(h), math.sin(h)
    return Polygon(
        [
            (x + c * dx * length / 2 - s * dy * width / 2, y + s * dx * length / 2 + c * dy * width / 2)
            for dx, dy in ((1, 1), (1, -1), (-1, -1), (-1, 1))
        ]
    )


def _footprints(net, scenario, ego_size) -> list[Polygon]:
    shapes = [_footprint(net.getLane(scenario.ego.lane).getShape(), scenario.ego.s, *ego_size)]
    vtypes = {vt.id: vt for vt in scenario.vtypes}
    for t in scenario.targets:
        vt = vtypes[t.vtype]
        lane = net.getLane(f"{t.edges[0]}_{t.depart_lane}")
        shapes.append(_footprint(lane.getShape(), t.depart_pos - vt.length / 2, vt.length, vt.width))
    return shapes


# ---------------------------------------------------------------- sampled sets


@pytest.fixture(scope="module")
def paper_sets(fourway_net, tjunction_net):
    """The paper's default sets (2000 four-way, 544 T), sampled without writing files."""
    return {
        "four-way": sample_set(default_settings("four-way"), fourway_net),
        "t-junction": sample_set(default_settings("t-junction"), tjunction_net),
    }


@pytest.mark.slow
def test_default_split_sizes(paper_sets):
    for layout, (count, n_test) in PAPER_COUNTS.items():
        scenarios = paper_sets[layout]
        assert len(scenarios) == count
        splits = collections.Counter(s.split for s in scenarios)
        assert splits == {"train": count - n_test, "test": n_test}
    assert collections.Counter(s.split for s in paper_sets["four-way"]) == {"train": 1400, "test": 600}
    assert collections.Counter(s.split for s in paper_sets["t-junction"]) == {"train": 380, "test": 164}
    assert default_settings("four-way").n_test == 600 and default_settings("t-junction").n_test == 164


@pytest.mark.parametrize("layout", ["four-way", "t-junction"])
@pytest.mark.slow
def test_sampled_scenarios_follow_the_paper(layout, paper_sets, fourway_net, tjunction_net):
    """Ego on lane 1 (S_in) 5..45 m before the stop line, at rest in the four-way set ("always
    starts at rest"), at 5..10 m/s in the T-junction set ("initialized ... with different
    velocities"); goal left/straight/right on the matching exit; one target per other arm,
    15..70 m before the stop line at 5..10 m/s, on a route through the junction."""
    net_file = fourway_net if layout == "four-way" else tjunction_net
    net = read_net(str(net_file))
    st = default_settings(layout)
    scenarios = paper_sets[layout]
    prefix = {"four-way": "fw", "t-junction": "tj"}[layout]
    assert [s.id for s in scenarios] == [f"{prefix}-{i:05d}" for i in range(len(scenarios))]
    other_arms = {f"{a}_in" for a in Layout(layout).arms if a != "S"}
    goals = collections.Counter()
    for sc in scenarios:
        assert sc.ego.lane == "S_in_0"
        assert sc.ego.speed == 0.0 if layout == "four-way" else 5.0 <= sc.ego.speed <= 10.0
        assert 5.0 <= net.getLane("S_in_0").getLength() - sc.ego.s <= 45.0
        assert sc.goal.lane == f"{EGO_EXITS[layout][sc.goal.direction]}_0"
        assert (sc.goal.s_min, sc.goal.s_max, sc.goal.heading_tolerance) == (0.0, 30.0, 0.2)  # from the lane start
        goals[sc.goal.direction] += 1
        assert sc.routes_file == f"routes/{sc.id}.rou.xml"
        assert {t.edges[0] for t in sc.targets} == other_arms and len(sc.targets) == len(other_arms)
        for t in sc.targets:
            assert t.depart == 0.0 and t.depart_lane == 0
            assert 15.0 <= net.getLane(f"{t.edges[0]}_0").getLength() - t.depart_pos <= 70.0
            assert 5.0 <= t.depart_speed <= 10.0
            assert len(t.edges) == 2 and t.edges[1] != t.edges[0].replace("_in", "_out")
            route_lanes(net_file, f"{t.edges[0]}_0", f"{t.edges[1]}_0")  # a real connection
        assert sc.vtypes == (st.vtype,) and st.vtype.sigma == 0.0
    assert set(goals) == set(EGO_EXITS[layout])
    assert min(goals.values()) > 0.25 * len(scenarios)  # about uniform


@pytest.mark.parametrize("layout", ["four-way", "t-junction"])
@pytest.mark.slow
def test_no_two_vehicles_overlap_at_the_start(layout, paper_sets, fourway_net, tjunction_net):
    net = read_net(str(fourway_net if layout == "four-way" else tjunction_net))
    ego_size = default_settings(layout).ego_size
    for sc in paper_sets[layout]:
        for a, b in itertools.combinations(_footprints(net, sc, ego_size), 2):
            assert not a.intersects(b), sc.id


@pytest.mark.parametrize(("layout", "targets"), [("four-way", (0, 5)), ("t-junction", (5, 5)), ("t-junction", (1, 4))])
@pytest.mark.slow
def test_more_targets_per_lane_keep_their_spacing(layout, targets, fourway_net, tjunction_net):
    """Up to five targets: several share a lane, fronts at least ``target_spacing`` apart.
    (Five on the T puts three in one lane, which used to fail now and then.)"""
    net_file = fourway_net if layout == "four-way" else tjunction_net
    net = read_net(str(net_file))
    st = default_settings(layout, count=400, seed=5, targets=targets)
    counts = collections.Counter()
    for sc in sample_set(st, net_file):
        counts[len(sc.targets)] += 1
        fronts = collections.defaultdict(list)
        for t in sc.targets:
            fronts[t.edges[0]].append(t.depart_pos)
        for pos in fronts.values():
            assert all(abs(a - b) >= st.target_spacing for a, b in itertools.combinations(pos, 2)), sc.id
        for a, b in itertools.combinations(_footprints(net, sc, st.ego_size), 2):
            assert not a.intersects(b), sc.id
    assert set(counts) == set(range(targets[0], targets[1] + 1))


@pytest.mark.parametrize("layout", [Layout("four-way", lanes=2), Layout("t-junction", lanes=2)], ids=["fw", "tj"])
@pytest.mark.slow
def test_sampler_on_a_multi_lane_layout_uses_connected_lanes(layout):
    """With two lanes per direction only some lanes have a given turn (left from the left
    lane): ego goals and target routes are always connections."""
    net_file = build_net(layout)
    net = read_net(str(net_file))
    st = default_settings(layout.kind, count=200, targets=(0, 5))
    sampler = Sampler(layout, net_file, st)
    rng = np.random.default_rng(11)
    directions, lanes = collections.Counter(), collections.Counter()
    for i in range(st.count):
        sc = sampler.sample(rng, f"x{i}", "train")
        conn = [c for c in net.getLane(sc.ego.lane).getOutgoing() if c.getToLane().getID() == sc.goal.lane]
        assert len(conn) == 1
        assert {"l": "left", "s": "straight", "r": "right"}[conn[0].getDirection()] == sc.goal.direction
        directions[sc.goal.direction] += 1
        lanes[sc.ego.lane] += 1
        for t in sc.targets:
            lane = net.getLane(f"{t.edges[0]}_{t.depart_lane}")
            assert t.edges[1] in {c.getTo().getID() for c in lane.getOutgoing()}
    assert set(lanes) == {"S_in_0", "S_in_1"}
    assert set(directions) == set(EGO_EXITS[layout.kind])


def test_bad_settings_raise():
    for kwargs in (
        {"targets": (4, 9)},
        {"targets": (3, 1)},
        {"count": 0},
        {"test_fraction": 1.5},
        {"target_speed": (10.0, 5.0)},
    ):
        with pytest.raises(ValueError, match=next(iter(kwargs)).split("_")[0]):
            GeneratorSettings(**kwargs)
    with pytest.raises(ValueError, match="ego_arm"):
        Sampler(T_JUNCTION, build_net(T_JUNCTION), default_settings("t-junction", ego_arm="N"))


# ---------------------------------------------------------------- written sets


def test_fixture_sets_load(fourway_set, tjunction_set):
    for root, layout, prefix in ((fourway_set, FOUR_WAY, "fw"), (tjunction_set, T_JUNCTION, "tj")):
        sset = load_scenario_set(root)
        assert sset.layout == layout and sset.root == root
        assert sset.net_file == root / NET_FILE and sset.net_file.read_bytes() == build_net(layout).read_bytes()
        assert len(sset.scenarios) == 60 and len(sset.split("test")) == 18 and len(sset.split("train")) == 42
        assert sset.split(None) == sset.scenarios
        assert sset.by_id(f"{prefix}-00007").id == f"{prefix}-00007"
        assert sset.settings["seed"] == 0 and sset.settings["count"] == 60
        assert _files(root) == sorted([MANIFEST, NET_FILE, *(s.routes_file for s in sset.scenarios)])
        with pytest.raises(ScenarioError, match="validation"):
            sset.split("validation")
        with pytest.raises(ScenarioError, match="nope"):
            sset.by_id("nope")


def test_written_set_loads_back_exactly(fourway_set, fourway_net):
    """Files round-trip: loading gives the very scenarios the sampler drew."""
    sampled = sample_set(default_settings("four-way", count=60, seed=0), fourway_net)
    assert load_scenario_set(fourway_set).scenarios == tuple(sampled)


def test_same_seed_gives_byte_identical_files(tmp_path, fourway_set, tjunction_set):
    for name, ref in (("four-way", fourway_set), ("t-junction", tjunction_set)):
        again = generate_set(default_settings(name, count=60, seed=0), tmp_path / name)
        assert _files(again) == _files(ref)
        match, mismatch, errors = filecmp.cmpfiles(ref, again, _files(ref), shallow=False)
        assert mismatch == [] and errors == [] and len(match) == 62


def test_different_seed_gives_different_scenarios(tmp_path, fourway_set):
    other = generate_set(default_settings("four-way", count=60, seed=1), tmp_path / "seed1")
    assert _files(other) == _files(fourway_set)
    _, mismatch, _ = filecmp.cmpfiles(fourway_set, other, _files(fourway_set), shallow=False)
    assert MANIFEST in mismatch and NET_FILE not in mismatch
    assert len(mismatch) > 50  # nearly every routes file differs
    a, b = load_scenario_set(fourway_set), load_scenario_set(other)
    assert [s.split for s in a.scenarios] != [s.split for s in b.scenarios]


def test_output_directory_rules(tmp_path, fourway_set):
    st = default_settings("t-junction", count=5)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert generate_set(st, empty) == empty and (empty / MANIFEST).exists()  # an empty dir is fine
    before = (empty / MANIFEST).read_bytes()
    with pytest.raises(OutputExistsError, match="--force"):
        generate_set(default_settings("t-junction", count=7), empty)
    assert (empty / MANIFEST).read_bytes() == before  # untouched
    (empty / "stray.txt").write_text("x")
    generate_set(default_settings("t-junction", count=7), empty, force=True)
    assert len(load_scenario_set(empty).scenarios) == 7 and not (empty / "stray.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]  # no temporary or old copy left
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(OutputExistsError):
        generate_set(st, a_file)


def test_interrupted_generation_leaves_nothing(tmp_path):
    """An exception (e.g. Ctrl-C) half way: no set at ``out``, no partial directory, and a set
    that was there before is still there."""

    def interrupt_after(n):
        def progress(indices):
            for i in indices:
                if i == n:
                    raise KeyboardInterrupt
                yield i

        return progress

    out = tmp_path / "set"
    with pytest.raises(KeyboardInterrupt):
        generate_set(default_settings("four-way", count=50), out, progress=interrupt_after(20))
    assert list(tmp_path.iterdir()) == []
    generate_set(default_settings("four-way", count=10), out)
    before = {f: (out / f).read_bytes() for f in _files(out)}
    with pytest.raises(KeyboardInterrupt):
        generate_set(default_settings("four-way", count=50), out, force=True, progress=interrupt_after(20))
    assert {f: (out / f).read_bytes() for f in _files(out)} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]


# ---------------------------------------------------------------- SUMO runs the scenarios


@pytest.mark.slow
def test_scenarios_run_in_sumo_without_collisions(fourway_set, tjunction_set, sumo):
    """Every scenario of both fixture sets, 30 s at 0.1 s with junction collision checks:
    each target is inserted at t = 0 where the file says, crosses the junction (internal lane,
    then its exit edge), and SUMO reports no collision and no teleport."""
    traci = None
    for root in (fourway_set, tjunction_set):
        sset = load_scenario_set(root)
        assert len(sset.scenarios) == 60
        for sc in sset.scenarios:
            args = [
                "-n",
                sset.net_file,
                "-r",
                root / sc.routes_file,
                "--step-length",
                str(STEP),
                "--collision.check-junctions",
                "true",
                "--collision.action",
                "warn",
                "--no-step-log",
                "true",
                "--time-to-teleport",
                "20",
            ]
            if traci is None:
                traci = sumo(args)
            else:
                traci.load([str(a) for a in args])
            roads = {t.id: set() for t in sc.targets}
            departed, collisions, teleports = [], 0, 0
            for step in range(SIM_STEPS):
                traci.simulationStep()
                if step == 0:
                    for t in sc.targets:  # inserted exactly as written
                        assert traci.vehicle.getLanePosition(t.id) == pytest.approx(t.depart_pos, abs=1e-6), sc.id
                        assert traci.vehicle.getSpeed(t.id) == pytest.approx(t.depart_speed, abs=1e-6), sc.id
                        assert traci.vehicle.getLaneID(t.id) == f"{t.edges[0]}_{t.depart_lane}", sc.id
                departed.extend(traci.simulation.getDepartedIDList())
                collisions += traci.simulation.getCollidingVehiclesNumber()
                teleports += traci.simulation.getStartingTeleportNumber()
                for vid in traci.vehicle.getIDList():
                    roads[vid].add(traci.vehicle.getRoadID(vid))
            assert sorted(departed) == sorted(roads), sc.id
            assert collisions == 0, sc.id
            assert teleports == 0, sc.id
            for t in sc.targets:
                assert any(r.startswith(":") for r in roads[t.id]), (sc.id, t.id, roads[t.id])
                assert t.edges[-1] in roads[t.id], (sc.id, t.id, roads[t.id])


# ---------------------------------------------------------------- broken sets


def _manifest(change):
    def corrupt(root: Path) -> tuple[Path, str]:
        path = root / MANIFEST
        data = json.loads(path.read_text())
        change(data)
        path.write_text(json.dumps(data))
        return path, ""

    return corrupt


def _routes(old: str, new: str):
    def corrupt(root: Path) -> tuple[Path, str]:
        rel = json.loads((root / MANIFEST).read_text())["scenarios"][0]["routes"]
        path = root / rel
        text = path.read_text()
        assert old in text
        path.write_text(text.replace(old, new, 1))
        return path, ""

    return corrupt


def _delete(rel: str | None):
    def corrupt(root: Path) -> tuple[Path, str]:
        name = rel or json.loads((root / MANIFEST).read_text())["scenarios"][0]["routes"]
        (root / name).unlink()
        return root / name, ""

    return corrupt


def _write(rel: str, text: str):
    def corrupt(root: Path) -> tuple[Path, str]:
        (root / rel).write_text(text)
        return root / rel, ""

    return corrupt


def _first(data, key, value):
    data["scenarios"][0][key] = value


def _first_sub(data, key, sub, value):
    data["scenarios"][0][key][sub] = value


CORRUPTIONS = {
    # id: (corruption, words the message must contain besides the file)
    "manifest-missing": (_delete(MANIFEST), ["missing"]),
    "manifest-malformed-json": (_write(MANIFEST, '{"schema": '), ["malformed JSON"]),
    "manifest-not-an-object": (_write(MANIFEST, "[1, 2]"), ["'schema'"]),
    "schema-mismatch": (_manifest(lambda d: d.update(schema="something/else")), ["'schema'", SCHEMA]),
    "version-mismatch": (_manifest(lambda d: d.update(version=SCHEMA_VERSION + 1)), ["'version'", "regenerate"]),
    "layout-unknown-kind": (_manifest(lambda d: d["layout"].update(kind="roundabout")), ["'layout'", "roundabout"]),
    "layout-bad-number": (_manifest(lambda d: d["layout"].update(arm_length="far")), ["'layout'", "arm_length"]),
    "net-missing": (_delete(NET_FILE), ["net file missing", "'net'"]),
    "scenarios-empty": (_manifest(lambda d: d.update(scenarios=[])), ["'scenarios'"]),
    "scenarios-not-a-list": (_manifest(lambda d: d.update(scenarios={"a": 1})), ["'scenarios'"]),
    "duplicate-ids": (_manifest(lambda d: _first(d, "id", d["scenarios"][1]["id"])), ["duplicate"]),
    "bad-split": (_manifest(lambda d: _first(d, "split", "validation")), ["scenarios[0].split", "validation"]),
    "missing-field": (_manifest(lambda d: d["scenarios"][0].pop("goal")), ["scenarios[0]", "goal"]),
    "unknown-ego-field": (_manifest(lambda d: _first_sub(d, "ego", "colour", 1)), ["scenarios[0]", "colour"]),
    "ego-unknown-lane": (_manifest(lambda d: _first_sub(d, "ego", "lane", "S_in_7")), ["ego.lane", "S_in_7"]),
    "goal-unknown-lane": (_manifest(lambda d: _first_sub(d, "goal", "lane", "Q_out_0")), ["goal.lane", "Q_out_0"]),
    "ego-off-lane": (_manifest(lambda d: _first_sub(d, "ego", "s", 500.0)), ["scenarios[0].ego", "500"]),
    "ego-s-not-a-number": (_manifest(lambda d: _first_sub(d, "ego", "s", "abc")), ["scenarios[0].ego", "abc"]),
    "ego-speed-not-a-number": (_manifest(lambda d: _first_sub(d, "ego", "speed", "abc")), ["ego.speed"]),
    "goal-s-min-not-a-number": (_manifest(lambda d: _first_sub(d, "goal", "s_min", "abc")), ["goal", "abc"]),
    "goal-bad-direction": (_manifest(lambda d: _first_sub(d, "goal", "direction", "up")), ["goal.direction"]),
    "goal-bad-tolerance": (
        _manifest(lambda d: _first_sub(d, "goal", "heading_tolerance", 4.0)),
        ["goal.heading_tolerance"],
    ),
    "routes-missing": (_delete(None), ["scenarios[0].routes", "missing"]),
    "routes-malformed-xml": (_routes("</routes>", "</rou"), ["malformed XML"]),
    "route-unknown-edge": (_routes('edges="', 'edges="X_in '), ["'edges'", "X_in"]),
    "route-empty": (_routes('<route id="r_t0" edges="', '<route id="r_t0" x="'), ["'edges'", "r_t0"]),
    "route-not-connected": (
        _routes('<route id="r_t0" edges="', '<route id="r_t0" edges="S_in S_out '),
        ["'route'", "S_in", "connected"],
    ),
    "depart-speed-abc": (_routes('departSpeed="', 'departSpeed="abc'), ["'departSpeed'", "abc", "t0"]),
    "depart-speed-nan": (_routes('departSpeed="', 'departSpeed="nan" x="'), ["'departSpeed'", "nan", "t0"]),
    "depart-speed-negative": (_routes('departSpeed="', 'departSpeed="-'), ["'departSpeed'", "range"]),
    "depart-pos-missing": (_routes('departPos="', 'x="'), ["'departPos'", "missing"]),
    "depart-pos-off-lane": (_routes('departPos="', 'departPos="9'), ["'departPos'", "beyond"]),
    "depart-lane-off-edge": (_routes('departLane="0"', 'departLane="3"'), ["'departLane'", "3"]),
    "vtype-bad-number": (_routes('accel="2.6"', 'accel="fast"'), ["'accel'", "fast"]),
    "vehicle-unknown-type": (_routes('type="target"', 'type="truck"'), ["'type'", "truck"]),
    "vehicle-unknown-route": (_routes('route="r_t0"', 'route="r_zz"'), ["'route'", "r_zz"]),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_broken_set_errors_name_file_and_field(case, fourway_set, tmp_path):
    root = tmp_path / "set"
    shutil.copytree(fourway_set, root)
    corrupt, words = CORRUPTIONS[case]
    path, _ = corrupt(root)
    with pytest.raises(ScenarioError) as info:
        load_scenario_set(root)
    message = str(info.value)
    assert str(path) in message, message
    for word in words:
        assert word in message, message


def test_missing_directory_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="junction generate") as info:
        load_scenario_set(tmp_path / "nowhere")
    assert str(tmp_path / "nowhere" / MANIFEST) in str(info.value)


def test_val_and_fit_partition_the_train_split_and_never_touch_test(fourway_set):
    sset = load_scenario_set(fourway_set)
    train, test = sset.split("train"), sset.split("test")
    val, fit = sset.split("val"), sset.split("fit")
    assert len(val) == len(train) // 5 and len(val) + len(fit) == len(train)
    assert {s.id for s in val} | {s.id for s in fit} == {s.id for s in train}
    assert not {s.id for s in val} & {s.id for s in fit}
    assert not ({s.id for s in val} | {s.id for s in fit}) & {s.id for s in test}
    assert [s.id for s in val] == [s.id for i, s in enumerate(train) if i % 5 == 4]
    with pytest.raises(ScenarioError, match="unknown split 'valid'"):
        sset.split("valid")


def test_settings_bounds_are_inclusive_and_refusals_name_the_value():
    """Every bound of :class:`GeneratorSettings` on both sides (pure)."""
    from generate.sampling import EGO_V_MAX, MAX_TARGETS

    ok = [
        {"targets": (0, MAX_TARGETS)},
        {"targets": (2, 2)},
        {"test_fraction": 0.0},
        {"test_fraction": 1.0},
        {"count": 1},
        {"seed": 0},
        {"seed": 2**63 - 1},
        {"target_speed": (0, 0)},
        {"ego_speed": (0.0, EGO_V_MAX)},
    ]
    for kwargs in ok:
        GeneratorSettings(**kwargs)
    refused = [
        ({"targets": (0, MAX_TARGETS + 1)}, "targets must satisfy 0 <= MIN <= MAX <= 5, got 0-6"),
        ({"targets": (-1, 2)}, "targets must satisfy 0 <= MIN <= MAX <= 5, got -1-2"),
        ({"test_fraction": -0.01}, "test fraction must be in [0, 1], got -0.01"),
        ({"count": 0}, "count must be >= 1, got 0"),
        ({"seed": -1}, "seed must be an integer in [0, 2**63), got -1"),
        ({"seed": 2**63}, f"seed must be an integer in [0, 2**63), got {2**63}"),
        ({"seed": 1.0}, "seed must be an integer in [0, 2**63), got 1.0"),
        ({"ego_stop_distance": (-1.0, 5.0)}, "ego_stop_distance must be a finite interval 0 <= a <= b, got -1.0, 5.0"),
        ({"goal_s": (3.0, 2.0)}, "goal_s must be a finite interval 0 <= a <= b, got 3.0, 2.0"),
        ({"target_stop_distance": (1, math.inf)}, "target_stop_distance must be a finite interval 0 <= a <= b, got 1"),
        ({"ego_speed": (0.0, 46.0)}, "ego_speed 46.0 m/s is above the ego's top speed 45.8 m/s"),
    ]
    for kwargs, message in refused:
        with pytest.raises(ValueError, match=f"^{re.escape(message)}"):
            GeneratorSettings(**kwargs)
    st = GeneratorSettings(target_speed=[5, 10], ego_speed=(1, 2))
    assert st.target_speed == (5.0, 10.0) and type(st.target_speed[0]) is float and st.ego_speed == (1.0, 2.0)
    assert st.to_dict()["ego_speed"] == (1.0, 2.0) and "ego_speed" not in GeneratorSettings().to_dict()
    fields = {f.name for f in dataclasses.fields(GeneratorSettings)}
    assert (
        set(GeneratorSettings().to_dict()) == fields - {"ego_speed"} and GeneratorSettings().to_dict()["count"] == 2000
    )


def test_default_settings_are_the_papers_sets():
    fw, tj = default_settings("four-way"), default_settings("t-junction")
    assert (fw.count, fw.n_test, fw.targets, fw.ego_speed, fw.layout) == (2000, 600, (3, 3), (0.0, 0.0), "four-way")
    assert (tj.count, tj.n_test, tj.targets, tj.ego_speed, tj.layout) == (544, 164, (2, 2), (5.0, 10.0), "t-junction")
    assert default_settings("t-junction", seed=4, count=None).seed == 4
    assert default_settings("t-junction", count=None).count == 544  # None means "not given"
