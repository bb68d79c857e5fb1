"""Scenario sampling as in the paper, section V-A.

The ego spawns at a random position in lane 1 (the incoming lane of ``ego_arm``), heading along
its lane: at rest in the four-way set ("The ego-vehicle always starts at rest"), moving in the
T-junction set, whose CommonRoad ``ZAM_Tjunction`` scenarios have "ego-vehicles and target-vehicles
initialized at different positions with different velocities" (speeds uniform in ``ego_speed``).
Its goal is the left, straight or right exit lane, chosen at random. Targets spawn at random
positions in the other arms' incoming lanes (lanes 2, 3, 4) with speeds uniform in [5, 10] m/s,
each on a fixed route through the junction with a random turn.
"""

from __future__ import annotations

import itertools
import math
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import sumolib.geomhelper as gh
from shapely.geometry import Polygon

from generate.layouts import LAYOUTS
from generate.scenario import DIRECTIONS, Ego, Goal, Scenario, Target, VType
from sumo_net.geometry import GeometryError, read_net, route_lanes
from sumo_net.layout import Layout

#: Paper's set sizes: (scenarios, test scenarios) per layout.
PAPER_COUNTS = {kind: f.paper_counts for kind, f in LAYOUTS.items() if f.paper_counts}
#: [m/s] the T-junction ego's start speed: the paper's T-junction egos start "with different velocities"
#: without a range; its one stated range is the targets' [5, 10] (the public ZAM_Tjunction-1_42_T-1's ego: 5.6)
T_EGO_SPEED = (5.0, 10.0)
EGO_V_MAX = 45.8  # [m/s] KS vehicle 1's v_max (env.physics.dynamics.VehicleParams)
MAX_TARGETS = 5
_PLACEMENT_RESTARTS = 50  # fresh attempts at placing a scenario's targets


@dataclass(frozen=True)
class GeneratorSettings:
    """Everything that determines a scenario set (with the seed, byte for byte)."""

    layout: str = "four-way"
    count: int = 2000
    seed: int = 0
    test_fraction: float = 0.3  # share of scenarios in the test split
    targets: tuple[int, int] = (3, 3)  # (min, max) targets per scenario, at most 5
    ego_arm: str = "S"  # lane 1: this arm's incoming lane
    ego_stop_distance: tuple[float, float] = (5.0, 45.0)  # [m] ego centre to the stop line
    target_stop_distance: tuple[float, float] = (15.0, 70.0)  # [m] target front to the stop line
    target_speed: tuple[float, float] = (5.0, 10.0)  # [m/s]
    # [m/s] the ego's start speed, uniform in [a, b], drawn from a stream of its own (so a set that differs
    # only here has the same positions, goals and targets); (0, 0): at rest, and left out of
    # to_dict (sets made before this setting keep their manifests and hashes)
    ego_speed: tuple[float, float] = (0.0, 0.0)
    target_spacing: float = 15.0  # [m] least gap between fronts of targets in one lane
    # [m] goal stretch along the exit lane, from its start, as CommonRoad's goals are whole exit lanelets
    # (public ZAM_Tjunction-1_42_T-1); release 0.1 started it 10 m into the lane
    goal_s: tuple[float, float] = (0.0, 30.0)
    heading_tolerance: float = 0.2  # [rad]
    ego_size: tuple[float, float] = (4.298, 1.674)  # [m] length, width (KS vehicle 1)
    vtype: VType = field(default_factory=VType)

    def __post_init__(self) -> None:
        lo, hi = self.targets
        if not (0 <= lo <= hi <= MAX_TARGETS):
            raise ValueError(f"targets must satisfy 0 <= MIN <= MAX <= {MAX_TARGETS}, got {lo}-{hi}")
        if not (0.0 <= self.test_fraction <= 1.0):
            raise ValueError(f"test fraction must be in [0, 1], got {self.test_fraction}")
        if self.count < 1:
            raise ValueError(f"count must be >= 1, got {self.count}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**63):
            raise ValueError(f"seed must be an integer in [0, 2**63), got {self.seed}")
        for name in ("ego_stop_distance", "target_stop_distance", "target_speed", "ego_speed", "goal_s"):
            a, b = getattr(self, name)
            if not (0 <= a <= b < math.inf):
                raise ValueError(f"{name} must be a finite interval 0 <= a <= b, got {a}, {b}")
            object.__setattr__(self, name, (float(a), float(b)))  # one form: a list from JSON hashes as the tuple
        if self.ego_speed[1] > EGO_V_MAX:
            raise ValueError(f"ego_speed {self.ego_speed[1]} m/s is above the ego's top speed {EGO_V_MAX} m/s")

    @property
    def n_test(self) -> int:
        return round(self.count * self.test_fraction)

    def to_dict(self) -> dict:
        data = asdict(self)
        if self.ego_speed == (0.0, 0.0):
            del data["ego_speed"]
        if not self.vtype.constant_speed:  # as before the setting existed: the sets' manifests and hashes hold
            del data["vtype"]["constant_speed"]
        return data


def default_settings(layout: str, **overrides) -> GeneratorSettings:
    """The paper's defaults for ``layout`` (set sizes, one target per other arm)."""
    count, n_test = PAPER_COUNTS[layout]
    n_other = 3 if layout == "four-way" else 2
    base = {"layout": layout, "count": count, "test_fraction": n_test / count, "targets": (n_other, n_other)}
    if layout == "t-junction":  # "initialized ... with different velocities"; the paper states one range, the targets'
        base["ego_speed"] = T_EGO_SPEED
    base.update({k: v for k, v in overrides.items() if v is not None})
    return GeneratorSettings(**base)


class Sampler:
    """Draws scenarios on one net; geometry is read once."""

    def __init__(self, layout: Layout, net_file: Path, settings: GeneratorSettings):
        self.layout, self.settings, self.net_file = layout, settings, net_file
        if settings.ego_arm not in layout.arms:
            raise ValueError(f"ego_arm {settings.ego_arm!r} is not an arm of {layout.kind} {layout.arms}")
        net = read_net(str(net_file))
        self._net = net
        self._exits: dict[str, dict[str, str]] = {}  # incoming edge -> direction -> outgoing edge
        # incoming lane -> direction -> outgoing lanes it connects to (with several lanes per
        # direction, each lane only has some of the turns: e.g. left turns from the leftmost lane)
        self._lane_exits: dict[str, dict[str, list[str]]] = {}
        for arm in layout.arms:
            edge = net.getEdge(f"{arm}_in")
            dirs: dict[str, str] = {}
            for lane in edge.getLanes():
                lane_dirs: dict[str, list[str]] = {}
                for conn in lane.getOutgoing():
                    d = {"l": "left", "s": "straight", "r": "right"}.get(conn.getDirection())
                    if d:
                        dirs.setdefault(d, conn.getTo().getID())
                        lane_dirs.setdefault(d, []).append(conn.getToLane().getID())
                self._lane_exits[lane.getID()] = {d: sorted(v) for d, v in lane_dirs.items()}
            self._exits[edge.getID()] = dirs
        self.ego_edge = f"{settings.ego_arm}_in"
        self.target_edges = [f"{a}_in" for a in layout.arms if a != settings.ego_arm]
        self.goal_directions = [d for d in DIRECTIONS if d in self._exits[self.ego_edge]]

    def _pose(self, lane_id: str, s: float) -> tuple[float, float, float]:
        shape = self._net.getLane(lane_id).getShape()
        x, y = gh.positionAtShapeOffset(shape, s)
        angle = gh.angleTo2D(*_segment_at(shape, s))
        return x, y, angle

    def _footprint(self, lane_id: str, s_centre: float, length: float, width: float) -> Polygon:
        x, y, h = self._pose(lane_id, s_centre)
        c, s = math.cos(h), math.sin(h)
        hl, hw = length / 2, width / 2
        return Polygon(
            [
                (x + c * dx * hl - s * dy * hw, y + s * dx * hl + c * dy * hw)
                for dx, dy in ((1, 1), (1, -1), (-1, -1), (-1, 1))
            ]
        )

    def sample(self, rng: np.random.Generator, scenario_id: str, split: str) -> Scenario:
        st = self.settings
        ego_lane = f"{self.ego_edge}_{rng.integers(self.layout.lanes)}"
        ego_len = self._net.getLane(ego_lane).getLength()
        ego_s = ego_len - rng.uniform(*st.ego_stop_distance)
        ego_exits = self._lane_exits[ego_lane]
        directions = [d for d in DIRECTIONS if d in ego_exits]
        direction = directions[rng.integers(len(directions))]
        goal_lanes = ego_exits[direction]
        goal_lane = goal_lanes[rng.integers(len(goal_lanes))]
        route_lanes(self.net_file, ego_lane, goal_lane)  # raises if the goal is unreachable
        goal = Goal(goal_lane, direction, st.goal_s[0], st.goal_s[1], st.heading_tolerance)
        ego_shape = self._footprint(ego_lane, ego_s, *st.ego_size)
        n = int(rng.integers(st.targets[0], st.targets[1] + 1))
        # one target per other lane first (in random order), then the rest anywhere
        order = list(rng.permutation(len(self.target_edges)))
        picks = [self.target_edges[order[i % len(order)]] for i in range(n)]
        # Placing targets one after the other can paint itself into a corner (e.g. three
        # targets in one lane whose first two leave no gap for the third): start over then.
        for _ in range(_PLACEMENT_RESTARTS):
            targets = self._place_targets(rng, picks, ego_shape)
            if targets is not None:
                break
        else:
            raise RuntimeError(
                f"{scenario_id}: could not place {n} targets on {picks} without overlap "
                f"(target_spacing {st.target_spacing} m, target_stop_distance {st.target_stop_distance} m)"
            )
        speed = 0.0
        if st.ego_speed != (0.0, 0.0):  # its own stream, so that the rest of the set is the at-rest set's
            own = np.random.default_rng([st.seed, zlib.crc32(scenario_id.encode())])
            speed = round(float(own.uniform(*st.ego_speed)), 3)
        return Scenario(
            id=scenario_id,
            split=split,
            ego=Ego(ego_lane, round(float(ego_s), 3), speed),
            goal=goal,
            targets=tuple(targets),
            vtypes=(st.vtype,),
            routes_file=f"routes/{scenario_id}.rou.xml",
        )

    def _place_targets(self, rng: np.random.Generator, picks: list[str], ego_shape: Polygon) -> list[Target] | None:
        """Targets on the incoming edges ``picks``, or None if one of them found no free spot."""
        st, vt = self.settings, self.settings.vtype
        shapes = [ego_shape]
        targets: list[Target] = []
        fronts: dict[str, list[float]] = {}
        for k, edge in enumerate(picks):
            lane_idx = int(rng.integers(self.layout.lanes))
            lane_id = f"{edge}_{lane_idx}"
            length = self._net.getLane(lane_id).getLength()
            for _ in range(100):
                pos = length - rng.uniform(*st.target_stop_distance)
                ok = all(abs(pos - f) >= st.target_spacing for f in fronts.get(lane_id, []))
                shape = self._footprint(lane_id, pos - vt.length / 2, vt.length, vt.width)
                if ok and not any(shape.intersects(o) for o in shapes):
                    break
            else:
                return None
            fronts.setdefault(lane_id, []).append(pos)
            shapes.append(shape)
            turns = sorted(self._lane_exits[lane_id].items())
            _, out_lanes = turns[rng.integers(len(turns))]
            out_lane = out_lanes[rng.integers(len(out_lanes))]
            route_lanes(self.net_file, lane_id, out_lane)
            out_edge = self._net.getLane(out_lane).getEdge().getID()
            targets.append(
                Target(
                    id=f"t{k}",
                    vtype=vt.id,
                    edges=(edge, out_edge),
                    depart=0.0,
                    depart_lane=lane_idx,
                    depart_pos=round(float(pos), 3),
                    depart_speed=round(float(rng.uniform(*st.target_speed)), 3),
                )
            )
        return targets


def _segment_at(shape, s: float):
    """Endpoints of the shape segment containing arc length ``s``."""
    acc = 0.0
    for p, q in itertools.pairwise(shape):
        seg = math.dist(p[:2], q[:2])
        if acc + seg >= s:
            return p[:2], q[:2]
        acc += seg
    return shape[-2][:2], shape[-1][:2]


def stale_default_set(root: Path, layout: str) -> str | None:
    """Why the set at ``root`` is not the one :func:`default_settings` makes for ``layout`` (e.g.
    one an older release generated at the default place), as a one-line error; None if it is."""
    import json

    from generate.scenario import load_scenario_set

    have = load_scenario_set(root).settings
    want = json.loads(json.dumps(default_settings(layout).to_dict()))  # the manifest's JSON form
    changed = sorted(k for k in {**want, **have} if want.get(k) != have.get(k))
    if not changed:
        return None
    return (
        f"{root} was generated with other settings than the paper's {layout} defaults (differs in "
        f"{', '.join(changed)}): regenerate it (junction generate --layout {layout} --out {root} --force) "
        f"or pass its directory as --scenarios to train on it"
    )


__all__ = ["PAPER_COUNTS", "GeneratorSettings", "GeometryError", "Sampler", "default_settings", "stale_default_set"]
