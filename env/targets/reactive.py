"""Reactive traffic (``EnvConfig.traffic="reactive"``): the ego is a SUMO vehicle and the targets answer it.

One simulation holds E envs: for E = 1 the set's own net, for E > 1 a net of E disjoint copies of the
junction (tiles, :func:`sumo_net.build.build_net` with ``tiles=E``), env ``e`` on tile ``e``. Every env
step is one SUMO step for every tile, so tiles stay in lock-step and each resets on its own, by
removing its vehicles and inserting its next scenario's.

- **The ego** is a SUMO vehicle of its own vType (KS1's 4.298 x 1.674 m) on its scenario's route
  (start edge, goal edge). Before each SUMO step it is put at its KS1 pose with ``vehicle.moveToXY``
  (``keepRoute=1``: mapped onto the closest lane of its own route, so that SUMO's junction model
  registers it as approaching the links its route takes; ``keepRoute=2``, anywhere, if that mapping
  fails) and given its speed (``setSpeed(max(v, 0))``, speed mode 0, no lane changes). Targets
  therefore brake behind it and yield to it where the net's right of way says so, as SUMO vehicles
  do with each other. SUMO's collision handling is off (``--collision.action none``, no
  teleports): nothing is removed behind the env's back, and the env's own collision, off-road and
  goal checks judge the ego.
- **Targets react from the episode's second frame on.** A SUMO vehicle appears only at the end of
  the step it is inserted in, so a tile cannot show a new scenario at its frame 0 without a step
  that would advance every other tile. Frames 0 and 1 are therefore the replay's (the set's
  trajectory bank, :mod:`env.targets.trajectories`): the observation at reset shows frame 0, and the
  targets are inserted at their frame-1 state (lane position ``depart_pos + v1 * dt``, speed
  ``v1``: SUMO's own Euler update), so that with the ego out of their way every later frame equals
  the replay's (``tests/test_reactive.py``). A target that departs later (frame f >= 1 of the
  replay) is inserted with its scenario's depart position and speed at the time that puts it
  there at frame f.
- **Future states are a prediction**: the look-ahead cannot be simulated (it would need the ego's
  future), so target i's state k steps ahead is constant velocity along its current heading,
  ``(x + v cos(h) k dt, y + v sin(h) k dt, v, h)``, present while it is present now.
"""

from __future__ import annotations

import numpy as np

from env.physics.coordinates import centre_to_front, heading_to_sumo_angle, sumo_to_centre
from env.physics.dynamics import VEHICLE1
from env.targets.traffic import SumoTraffic
from env.targets.trajectories import TrajectoryBank, shared_bank
from env.task.config import EnvConfig
from generate.scenario import Scenario, ScenarioSet
from sumo_net.build import build_net, tile_origin, tile_prefix

#: The ego's vType id (the scenario vTypes are named by the set; this one by us).
EGO_TYPE = "junction_ego"
#: ``moveToXY``'s mode for the ego: the closest lane of its own route (its approach is registered
#: on its route's links); :data:`KEEP_ROUTE_ANYWHERE` when that mapping fails.
KEEP_ROUTE, KEEP_ROUTE_ANYWHERE = 1, 2


def reactive_error(scenario_set: ScenarioSet) -> str | None:
    """Why ``scenario_set`` cannot run reactive traffic, or None."""
    if scenario_set.recorded:
        return (
            f"{scenario_set.root}: traffic='reactive' needs a generated scenario set; this one is imported from "
            "CommonRoad (its obstacles are recorded, not driven), so it is replay-only"
        )
    return None


def edge_of(lane: str) -> str:
    """``W_in_0`` -> ``W_in``."""
    return lane.rsplit("_", 1)[0]


class ReactiveTraffic(SumoTraffic):
    """E envs' targets and egos in one SUMO simulation (E = 1: the set's net; else E tiles).

    Args:
        scenario_set: a generated set.
        config: the env's config.
        n_envs: E.
        api: ``libsumo`` (training) or ``traci``; sumo_binary: traci's binary.
        ego_size: the ego's (length, width) [m].
    """

    COLLISION_ACTION = "none"
    #: nothing reads SUMO's collision reports here, so SUMO need not look for them inside junctions (at 128
    #: tiles: 3.7 against 4.5 ms a step once, 6.0 against 6.0 ms in a second run: within the load's noise)
    CHECK_JUNCTIONS = "false"

    def __init__(
        self,
        scenario_set: ScenarioSet,
        config: EnvConfig,
        n_envs: int,
        api: str = "libsumo",
        sumo_binary: str = "sumo",
        ego_size: tuple[float, float] = (VEHICLE1.length, VEHICLE1.width),
    ):
        why = reactive_error(scenario_set)
        if why:
            raise ValueError(why)
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        self.tiles = n_envs
        if n_envs == 1:
            net, self.prefixes, self.origins = scenario_set.net_file, [""], np.zeros((1, 2))
        else:
            net = build_net(scenario_set.layout, tiles=n_envs)
            self.prefixes = [tile_prefix(k) for k in range(n_envs)]
            self.origins = np.array([tile_origin(scenario_set.layout, k, n_envs) for k in range(n_envs)])
        super().__init__(
            net, config.max_targets, config.lookahead, config.step_length, api=api, sumo_binary=sumo_binary
        )
        self._origin_list = self.origins.tolist()
        self.ego_size = (float(ego_size[0]), float(ego_size[1]))
        m = config.max_targets
        self.now = np.zeros((n_envs, m, 4))  # [x, y, v, heading] in the tile's own frame (tile 0's)
        self.here = np.zeros((n_envs, m), dtype=bool)
        self._tile_ids: list[list[str]] = [[] for _ in range(n_envs)]  # target ids, slot order
        self._tile_lengths: list[list[float]] = [[] for _ in range(n_envs)]
        self._ego: list[str | None] = [None] * n_envs
        self._ego_route: list[tuple[str, int]] = [("", 0)] * n_envs
        self._episodes = np.zeros(n_envs, dtype=np.int64)
        self._ego_type = False
        self._k = np.arange(config.lookahead + 1) * config.step_length  # [s] of each frame ahead

    def start(self) -> None:
        fresh = self._sumo is None
        super().start()
        if fresh:
            self._ego_type = False
            self._tile_ids = [[] for _ in range(self.tiles)]
            self._ego = [None] * self.tiles

    # ------------------------------------------------------------ episodes
    def _clear(self, e: int) -> None:
        """Remove tile ``e``'s vehicles (those SUMO has not removed already: arrived at their route's end)."""
        vehicle, error = self._sumo.vehicle, self._sumo.TraCIException
        for vid in self._tile_ids[e]:
            try:  # a pending vehicle's subscription would break the next step: unsubscribe first
                vehicle.unsubscribe(vid)
                vehicle.remove(vid)
            except error:  # gone (arrived), or never added (absent from the whole replay)
                pass
        if self._ego[e] is not None:
            try:
                vehicle.remove(self._ego[e])
            except error:
                pass
        self._tile_ids[e], self._tile_lengths[e], self._ego[e] = [], [], None

    def _route(self, edges: list[str]) -> str:
        route_id = "r:" + ",".join(edges)
        if route_id not in self._known_routes:
            self._sumo.route.add(route_id, edges)
            self._known_routes.add(route_id)
        return route_id

    def begin(self, e: int, scenario: Scenario, frames: np.ndarray, present: np.ndarray) -> None:
        """Tile ``e`` starts an episode of ``scenario``: its old vehicles go, the scenario's targets and
        the ego come in. ``frames`` (H, M, 4) and ``present`` (H, M) are the scenario's replay frames
        (its bank row); frame 0 is the tile's state until the next :meth:`advance`."""
        if len(scenario.targets) > self.max_targets:
            raise ValueError(f"scenario {scenario.id} has {len(scenario.targets)} targets; at most {self.max_targets}")
        self.start()
        sumo, p = self._sumo, self.prefixes[e]
        self._clear(e)
        self._episodes[e] += 1
        n = self._episodes[e]
        now, dt = sumo.simulation.getTime(), self.step_length
        types = {vt.id: vt for vt in scenario.vtypes}
        c = sumo.constants
        for slot, t in enumerate(scenario.targets):
            seen = np.flatnonzero(present[:, slot])
            vid = f"{p}{t.id}.{n}"
            self._tile_ids[e].append(vid)
            self._tile_lengths[e].append(types[t.vtype].length)
            if not len(seen) or (seen[0] == 0 and not present[1, slot]):  # never in the net, or gone at once
                continue
            self._ensure_type(types[t.vtype])
            if seen[0] == 0:  # at its frame-1 state, as SUMO's Euler step put it there in the replay
                v1 = float(frames[1, slot, 2])
                depart, pos, speed = "now", t.depart_pos + v1 * dt, v1
            else:  # inserted by SUMO at the step that shows it at frame seen[0]
                depart, pos, speed = repr(now + (int(seen[0]) - 1) * dt), t.depart_pos, t.depart_speed
            sumo.vehicle.add(
                vid,
                self._route([p + edge for edge in t.edges]),
                typeID=t.vtype,
                depart=depart,
                departLane=str(t.depart_lane),
                departPos=repr(float(pos)),
                departSpeed=repr(float(speed)),
            )
            if types[t.vtype].constant_speed:  # its depart speed throughout, blind to everyone (the ego too)
                sumo.vehicle.setSpeedMode(vid, 0)
                sumo.vehicle.setSpeed(vid, t.depart_speed)
            sumo.vehicle.subscribe(vid, (c.VAR_POSITION, c.VAR_ANGLE, c.VAR_SPEED))
        self._add_ego(e, scenario, n)
        m = len(scenario.targets)
        self.now[e], self.here[e] = 0.0, False
        self.now[e, :m], self.here[e, :m] = frames[0, :m], present[0, :m]

    def _add_ego(self, e: int, scenario: Scenario, n: int) -> None:
        sumo, p = self._sumo, self.prefixes[e]
        if not self._ego_type:
            sumo.vehicletype.copy("DEFAULT_VEHTYPE", EGO_TYPE)
            sumo.vehicletype.setLength(EGO_TYPE, self.ego_size[0])
            sumo.vehicletype.setWidth(EGO_TYPE, self.ego_size[1])
            sumo.vehicletype.setImperfection(EGO_TYPE, 0.0)
            sumo.vehicletype.setColor(EGO_TYPE, (230, 20, 20, 255))
            self._ego_type = True
        lane = scenario.ego.lane
        route = self._route([p + edge_of(lane), p + edge_of(scenario.goal.lane)])
        vid = f"{p}ego.{n}"
        index = int(lane.rsplit("_", 1)[1])
        sumo.vehicle.add(vid, route, typeID=EGO_TYPE, depart="now", departLane=str(index), departPos="0")
        sumo.vehicle.setSpeedMode(vid, 0)  # driven by us: SUMO's car following must not slow it
        sumo.vehicle.setLaneChangeMode(vid, 0)
        self._ego[e] = vid
        self._ego_route[e] = (route, index)

    # ------------------------------------------------------------ stepping
    def advance(self, ego: np.ndarray) -> None:
        """Every tile one SUMO step, each ego first put at its pose ``ego`` (E, 4): centre [x, y] [m],
        speed [m/s], heading [rad], in the tile's frame. Then the targets' new states are read."""
        sumo = self._sumo
        if sumo is None:
            raise RuntimeError("reactive traffic: advance() before any episode began")
        length = self.ego_size[0]
        fx, fy = centre_to_front(ego[:, 0], ego[:, 1], ego[:, 3], length)
        fx, fy = (fx + self.origins[:, 0]).tolist(), (fy + self.origins[:, 1]).tolist()
        angle = heading_to_sumo_angle(ego[:, 3]).tolist()
        speed = np.maximum(ego[:, 2], 0.0).tolist()  # SUMO's setSpeed(-1) would hand control back to SUMO
        move, set_speed = sumo.vehicle.moveToXY, sumo.vehicle.setSpeed
        for e, vid in enumerate(self._ego):
            try:
                move(vid, "", -1, fx[e], fy[e], angle[e], KEEP_ROUTE)
            except sumo.TraCIException:
                self._place_anywhere(e, fx[e], fy[e], angle[e])
            set_speed(self._ego[e], speed[e])
        sumo.simulationStep()
        self._read()

    def _place_anywhere(self, e: int, x: float, y: float, angle: float) -> None:
        """The ego off its route's lanes (or arrived and removed by SUMO): anywhere, re-added if gone."""
        sumo, vid = self._sumo, self._ego[e]
        if vid not in sumo.vehicle.getIDList() and vid not in sumo.simulation.getPendingVehicles():
            route, index = self._ego_route[e]
            vid = f"{vid}+"
            sumo.vehicle.add(vid, route, typeID=EGO_TYPE, depart="now", departLane=str(index), departPos="0")
            sumo.vehicle.setSpeedMode(vid, 0)
            sumo.vehicle.setLaneChangeMode(vid, 0)
            self._ego[e] = vid
        sumo.vehicle.moveToXY(vid, "", -1, x, y, angle, KEEP_ROUTE_ANYWHERE)

    def _read(self) -> None:
        sumo = self._sumo
        results = sumo.vehicle.getAllSubscriptionResults()
        c = sumo.constants
        pos, ang, spd, invalid = c.VAR_POSITION, c.VAR_ANGLE, c.VAR_SPEED, c.INVALID_DOUBLE_VALUE
        envs, slots, rows = [], [], []
        for e, (ids, lengths) in enumerate(zip(self._tile_ids, self._tile_lengths, strict=True)):
            ox, oy = self._origin_list[e]
            for slot, (vid, length) in enumerate(zip(ids, lengths, strict=True)):
                r = results.get(vid)
                if not r or r[spd] == invalid:  # pending, or gone: absent
                    continue
                x, y = r[pos]
                cx, cy, heading = sumo_to_centre(x - ox, y - oy, r[ang], length)
                envs.append(e)
                slots.append(slot)
                rows.append((cx, cy, r[spd], heading))
        self.now[:] = 0.0
        self.here[:] = False
        if rows:
            self.now[envs, slots] = rows
            self.here[envs, slots] = True

    def windows(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (E', N+1, M, 4), now first, and presence (E', N+1, M) of envs ``idx``: now as SUMO
        has it, the future predicted at constant velocity along the current heading."""
        now, here = self.now[idx], self.here[idx]
        states = np.repeat(now[:, None], len(self._k), axis=1)
        step = now[:, None, :, 2] * self._k[None, :, None]
        states[..., 0] += step * np.cos(now[:, None, :, 3])
        states[..., 1] += step * np.sin(now[:, None, :, 3])
        states *= here[:, None, :, None]
        return states, np.repeat(here[:, None], len(self._k), axis=1)

    def ego_ids(self) -> list[str | None]:
        """The egos' SUMO vehicle ids, per tile (None before its first episode)."""
        return list(self._ego)

    def tile_target_ids(self, e: int) -> list[str]:
        return list(self._tile_ids[e])


class ReactiveSource:
    """The engine's target source in reactive mode: E envs, one tile each (see the module doc).

    The set's trajectory bank gives each episode's first two frames; it is filled for every scenario
    of the set at the first episode, before SUMO starts (libsumo runs one simulation per process),
    and read from its disk cache afterwards.
    """

    live = True
    reactive = True

    def __init__(self, scenario_set: ScenarioSet, config: EnvConfig, n_envs: int, api: str = "libsumo"):
        self.scenario_set, self.config = scenario_set, config
        self.traffic = ReactiveTraffic(scenario_set, config, n_envs, api=api)
        self._bank: TrajectoryBank | None = None

    @property
    def bank(self) -> TrajectoryBank:
        if self._bank is None:
            self._bank = shared_bank(self.scenario_set, self.config)
            if not self._bank.filled.all():
                if self.traffic.running:
                    raise RuntimeError("reactive traffic: the trajectory bank must be filled before SUMO starts")
                self._bank.fill(np.arange(len(self.scenario_set.scenarios)))
        return self._bank

    def prepare(self, scenario_index=None, progress=None) -> None:
        """Fill the bank now (every scenario of the set; read from its cache if there)."""
        self.bank  # noqa: B018 (fills it)

    def begin(self, e: int, i: int) -> None:
        """Env ``e`` begins an episode of scenario ``i`` (set index)."""
        states, present = self.bank.dense(i)  # the compact bank's frames of scenario i, as dense arrays
        self.traffic.begin(e, self.scenario_set.scenarios[i], states, present)

    def advance(self, ego: np.ndarray) -> None:
        self.traffic.advance(ego)

    def env_windows(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.traffic.windows(idx)

    def sizes(self, scenario_index: np.ndarray) -> np.ndarray:
        return self.bank.sizes[scenario_index]

    @property
    def running(self) -> bool:
        return self.traffic.running

    def close(self) -> None:
        self.traffic.close()
        if self._bank is not None:
            self._bank.save()
