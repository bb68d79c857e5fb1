"""Traffic through the SUMO API: the only module that imports libsumo or traci.

Targets are SUMO vehicles on fixed routes; the ego is not a SUMO vehicle, so targets never
react to it. SUMO runs ``lookahead`` steps ahead of the ego's clock and a ring buffer keeps the
targets' last ``lookahead + 1`` states, so the observation's future states are ground truth.
"""

from __future__ import annotations

import atexit
from pathlib import Path

import numpy as np

from env.physics.coordinates import centre_to_front, heading_to_sumo_angle, sumo_to_centre
from generate.scenario import Scenario
from sumo_net.errors import JunctionError

#: The libsumo simulation of this process, if one is running (libsumo holds one per process).
_ACTIVE_LIBSUMO: SumoTraffic | None = None


class SimulationAlreadyRunning(JunctionError, RuntimeError):
    """A second libsumo simulation was started in one process."""


def _api(name: str):
    if name == "libsumo":
        import libsumo

        return libsumo
    if name == "traci":
        import traci

        return traci
    raise ValueError(f"unknown SUMO API {name!r}; choose 'libsumo' or 'traci'")


class SumoTraffic:
    """Targets of one scenario at a time in one running SUMO simulation.

    Args:
        net_file: the ``.net.xml``.
        max_targets: slots in the state arrays (targets beyond it are refused).
        lookahead: N, the number of future states kept [steps].
        step_length: SUMO's step [s].
        api: ``"libsumo"`` (training) or ``"traci"`` (replay).
        sumo_binary: binary for traci (``"sumo"`` or ``"sumo-gui"``).
    """

    #: SUMO's ``--collision.action``: ``warn`` reports a collision and changes nothing (replay targets never
    #: meet the ego inside SUMO; the project's own checks judge the ego)
    COLLISION_ACTION = "warn"
    #: SUMO's ``--collision.check-junctions`` (reports only; it never changes how vehicles move)
    CHECK_JUNCTIONS = "true"

    def __init__(
        self,
        net_file: str | Path,
        max_targets: int = 5,
        lookahead: int = 4,
        step_length: float = 0.1,
        api: str = "libsumo",
        sumo_binary: str = "sumo",
        extra_args: tuple[str, ...] = (),
    ):
        self.net_file = Path(net_file)
        self.max_targets = max_targets
        self.lookahead = lookahead
        self.step_length = step_length
        self.api_name = api
        self.sumo_binary = sumo_binary
        self.extra_args = tuple(extra_args)
        self._sumo = None
        self._episode = 0
        h = lookahead + 1
        self._states = np.zeros((h, max_targets, 4))  # ring buffer of [x, y, v, heading]
        self._present = np.zeros((h, max_targets), dtype=bool)
        self._head = 0  # ring index of the oldest frame (the ego's "now")
        self._orders = [np.roll(np.arange(h), -k) for k in range(h)]  # frames now first, per head
        self._ids: list[str] = []
        self._lengths = np.zeros(max_targets)
        self._length_list: list[float] = []  # the targets' lengths as floats, for the per-step loop
        self._widths = np.zeros(max_targets)
        self._known_types: set[str] = set()
        self._known_routes: set[str] = set()
        self._atexit = False

    # ------------------------------------------------------------ lifecycle
    @property
    def running(self) -> bool:
        return self._sumo is not None

    def start(self) -> None:
        """Start SUMO (called by the env's first ``reset``, never in ``__init__``)."""
        global _ACTIVE_LIBSUMO
        if self._sumo is not None:
            return
        if not self.net_file.exists():
            raise FileNotFoundError(f"net file not found: {self.net_file}")
        if self.api_name == "libsumo" and _ACTIVE_LIBSUMO is not None:
            raise SimulationAlreadyRunning(
                f"a libsumo simulation is already running in this process (net {_ACTIVE_LIBSUMO.net_file}); "
                "libsumo holds one simulation per process and a second start would silently replace it. "
                "Close the first env, or run envs in separate processes (SubprocVecEnv)."
            )
        sumo = _api(self.api_name)
        args = [
            self.sumo_binary,
            "-n",
            str(self.net_file),
            "--step-length",
            repr(self.step_length),
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--collision.check-junctions",
            self.CHECK_JUNCTIONS,
            "--collision.action",
            self.COLLISION_ACTION,
            "--time-to-teleport",
            "-1",
            "--seed",
            "0",
            *self.extra_args,
        ]
        sumo.start(args)
        self._known_types, self._known_routes = set(), set()  # a fresh simulation knows none
        self._sumo = sumo
        if self.api_name == "libsumo":
            _ACTIVE_LIBSUMO = self
            if not self._atexit:  # once per object: a bank's filler starts and stops many times
                atexit.register(self.close)
                self._atexit = True

    def close(self) -> None:
        """Stop SUMO; safe to call twice."""
        global _ACTIVE_LIBSUMO
        if self._sumo is None:
            return
        try:
            self._sumo.close()
        finally:
            self._sumo = None
            if _ACTIVE_LIBSUMO is self:
                _ACTIVE_LIBSUMO = None

    # ------------------------------------------------------------ episodes
    def load(self, scenario: Scenario) -> None:
        """Replace the running targets by the scenario's and fill the look-ahead buffer."""
        if len(scenario.targets) > self.max_targets:
            raise ValueError(f"scenario {scenario.id} has {len(scenario.targets)} targets; at most {self.max_targets}")
        self.start()
        sumo = self._sumo
        alive = set(sumo.vehicle.getIDList())
        pending = set(sumo.simulation.getPendingVehicles())
        for vid in self._ids:
            if vid in alive or vid in pending:  # a removed pending vehicle's subscription breaks the next step
                sumo.vehicle.unsubscribe(vid)
        for vid in (*alive, *sumo.simulation.getPendingVehicles()):
            sumo.vehicle.remove(vid)
        self._episode += 1
        now = sumo.simulation.getTime()
        types = {vt.id: vt for vt in scenario.vtypes}
        self._ids = []
        self._lengths[:] = 0.0
        self._widths[:] = 0.0
        for slot, t in enumerate(scenario.targets):
            self._ensure_type(types[t.vtype])
            route_id = "r:" + ",".join(t.edges)
            if route_id not in self._known_routes:
                sumo.route.add(route_id, list(t.edges))
                self._known_routes.add(route_id)
            # a fresh id per episode: a removed pending vehicle lingers until the next step
            vid = f"{t.id}.{self._episode}"
            sumo.vehicle.add(
                vid,
                route_id,
                typeID=t.vtype,
                depart="now" if t.depart == 0 else repr(now + t.depart),
                departLane=str(t.depart_lane),
                departPos=repr(t.depart_pos),
                departSpeed=repr(t.depart_speed),
            )
            if types[t.vtype].constant_speed:  # its depart speed throughout, blind to everyone
                sumo.vehicle.setSpeedMode(vid, 0)
                sumo.vehicle.setSpeed(vid, t.depart_speed)
            c = sumo.constants
            sumo.vehicle.subscribe(vid, (c.VAR_POSITION, c.VAR_ANGLE, c.VAR_SPEED))
            self._ids.append(vid)
            self._lengths[slot] = types[t.vtype].length
            self._widths[slot] = types[t.vtype].width
        self._length_list = self._lengths[: len(self._ids)].tolist()
        self._states[:] = 0.0
        self._present[:] = False
        self._head = 0
        for k in range(self.lookahead + 1):
            self._step_into(k)

    def _ensure_type(self, vt) -> None:
        if vt.id in self._known_types:
            return
        vtype = self._sumo.vehicletype
        vtype.copy("DEFAULT_VEHTYPE", vt.id)
        vtype.setLength(vt.id, vt.length)
        vtype.setWidth(vt.id, vt.width)
        vtype.setAccel(vt.id, vt.accel)
        vtype.setDecel(vt.id, vt.decel)
        vtype.setMaxSpeed(vt.id, vt.max_speed)
        vtype.setMinGap(vt.id, vt.min_gap)
        vtype.setImperfection(vt.id, vt.sigma)
        vtype.setSpeedDeviation(vt.id, vt.speed_dev)
        self._known_types.add(vt.id)

    def _step_into(self, row: int) -> None:
        sumo = self._sumo
        sumo.simulationStep()
        results = sumo.vehicle.getAllSubscriptionResults()
        states, present = self._states[row], self._present[row]  # slots past the targets stay 0
        c = sumo.constants
        for slot, (vid, length) in enumerate(zip(self._ids, self._length_list, strict=True)):
            r = results.get(vid)
            if not r or r[c.VAR_SPEED] == c.INVALID_DOUBLE_VALUE:  # pending (not inserted yet): absent
                states[slot] = 0.0
                present[slot] = False
                continue
            (x, y), speed = r[c.VAR_POSITION], r[c.VAR_SPEED]
            cx, cy, heading = sumo_to_centre(x, y, r[c.VAR_ANGLE], length)
            states[slot] = (cx, cy, speed, heading)
            present[slot] = True

    def advance(self) -> None:
        """One SUMO step: the ego's clock moves by one step, the look-ahead window with it."""
        self._step_into(self._head)
        self._head = (self._head + 1) % (self.lookahead + 1)

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        """States (N+1, max_targets, 4) and presence (N+1, max_targets), now first, in our frame."""
        order = self._orders[self._head]
        return self._states[order], self._present[order]

    @property
    def sizes(self) -> tuple[np.ndarray, np.ndarray]:
        """Lengths and widths [m] of the target slots (0 for empty slots)."""
        return self._lengths, self._widths

    @property
    def target_ids(self) -> list[str]:
        return list(self._ids)

    @property
    def sumo(self):
        """The SUMO API module of the running simulation (for tests and replay)."""
        return self._sumo


class RecordedTraffic(SumoTraffic):
    """Recorded targets (a CommonRoad scenario's obstacles) as SUMO vehicles that nothing drives.

    Each step every present obstacle is put at its recorded pose with ``vehicle.moveToXY``
    (``keepRoute=2``: exactly there, on or off a lane) and given its recorded speed; SUMO's own
    driving is off (speed mode 0, no lane changes). The windows are the recorded states themselves,
    so a live episode sees what the bank holds; SUMO shows them (sumo-gui) and holds them where
    other SUMO vehicles could meet them. Same interface as :class:`SumoTraffic`.
    """

    def load(self, scenario: Scenario, root: str | Path | None = None) -> None:
        from generate.scenario import read_tracks

        if not scenario.tracks_file:
            raise ValueError(f"scenario {scenario.id} has no recorded tracks")
        self.start()
        sumo = self._sumo
        for vid in (*sumo.vehicle.getIDList(), *sumo.simulation.getPendingVehicles()):
            sumo.vehicle.remove(vid)
        self._episode += 1
        root = Path(root) if root is not None else self.net_file.parent
        states, present, sizes, ids = read_tracks(root / scenario.tracks_file, self.max_targets)
        self._tracks, self._tracks_present = states, present
        self._lengths[:], self._widths[:] = sizes[:, 0], sizes[:, 1]
        self._ids = [f"{oid}.{self._episode}" for oid in ids]
        if "recorded_route" not in self._known_routes:
            edge = next(e for e in sumo.edge.getIDList() if not e.startswith(":"))
            sumo.route.add("recorded_route", [edge])
            self._known_routes.add("recorded_route")
        for slot, vid in enumerate(self._ids):
            tid = f"recorded_{sizes[slot, 0]:g}x{sizes[slot, 1]:g}"
            if tid not in self._known_types:
                sumo.vehicletype.copy("DEFAULT_VEHTYPE", tid)
                sumo.vehicletype.setLength(tid, float(sizes[slot, 0]))
                sumo.vehicletype.setWidth(tid, float(sizes[slot, 1]))
                self._known_types.add(tid)
            self._types = getattr(self, "_types", {})
            self._types[vid] = tid
        self._in_sim: set[str] = set()
        self._step = -1  # the recorded time step of the ego's "now"
        for _ in range(self.lookahead + 1):
            self._move(self._step + 1 + _)
        self._step = 0

    def _move(self, k: int) -> None:
        """SUMO one step, its vehicles at recorded time step ``k`` (absent ones removed)."""
        sumo = self._sumo
        for slot, vid in enumerate(self._ids):
            here = k < len(self._tracks) and bool(self._tracks_present[k, slot])
            if not here:
                if vid in self._in_sim:
                    sumo.vehicle.remove(vid)
                    self._in_sim.discard(vid)
                continue
            x, y, v, h = self._tracks[k, slot]
            if vid not in self._in_sim:
                sumo.vehicle.add(vid, "recorded_route", typeID=self._types[vid], depart="now")
                sumo.vehicle.setSpeedMode(vid, 0)
                sumo.vehicle.setLaneChangeMode(vid, 0)
                self._in_sim.add(vid)
            fx, fy = centre_to_front(x, y, h, self._lengths[slot])
            sumo.vehicle.moveToXY(vid, "", -1, float(fx), float(fy), float(heading_to_sumo_angle(h)), keepRoute=2)
            sumo.vehicle.setSpeed(vid, max(float(v), 0.0))
        sumo.simulationStep()

    def advance(self) -> None:
        self._step += 1
        self._move(self._step + self.lookahead)

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        k = self._step + np.arange(self.lookahead + 1)
        inside = k < len(self._tracks)
        kc = np.minimum(k, len(self._tracks) - 1)
        return self._tracks[kc].copy(), self._tracks_present[kc] & inside[:, None]
