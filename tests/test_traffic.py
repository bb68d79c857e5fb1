"""``env.targets.traffic.SumoTraffic`` against the real SUMO (libsumo): frame conversion, the look-ahead
ring buffer, absent targets and the one-simulation-per-process lifecycle.

libsumo runs one simulation per process: every test closes what it starts (fixtures with
``finally``), and a test that starts a second one expects :class:`SimulationAlreadyRunning`.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from env.adapters.junction_env import JunctionEnv
from env.physics.coordinates import wrap_angle
from env.targets.traffic import SimulationAlreadyRunning, SumoTraffic
from env.task.observation import LAYOUT
from generate.scenario import load_scenario_set

N = 4  # look-ahead [steps]


@pytest.fixture(scope="module")
def fw(fourway_set: Path):
    return load_scenario_set(fourway_set)


def _sumo_centres(traffic: SumoTraffic) -> dict[str, tuple[float, float, float, float]]:
    """Centre [m], heading [rad] and speed of every SUMO vehicle, converted by hand here."""
    sumo = traffic.sumo
    out = {}
    for vid in sumo.vehicle.getIDList():
        x, y = sumo.vehicle.getPosition(vid)
        heading = np.pi / 2 - np.radians(sumo.vehicle.getAngle(vid))
        half = 0.5 * sumo.vehicle.getLength(vid)
        out[vid] = (x - half * np.cos(heading), y - half * np.sin(heading), sumo.vehicle.getSpeed(vid), heading)
    return out


def _check_newest_row(traffic: SumoTraffic) -> int:
    """The newest window row (SUMO's current step) equals SUMO's own report, converted by hand."""
    states, present = traffic.window()
    sumo_now = _sumo_centres(traffic)
    checked = 0
    for slot, vid in enumerate(traffic.target_ids):
        assert present[-1, slot] == (vid in sumo_now), vid
        if vid not in sumo_now:
            np.testing.assert_array_equal(states[-1, slot], 0.0)
            continue
        cx, cy, v, heading = sumo_now[vid]
        x, y, v_ours, h_ours = states[-1, slot]
        assert (x, y) == (pytest.approx(cx, abs=1e-9), pytest.approx(cy, abs=1e-9)), vid
        assert v_ours == v
        assert wrap_angle(h_ours - heading) == pytest.approx(0.0, abs=1e-12), vid
        assert -np.pi < h_ours <= np.pi
        checked += 1
    return checked


def _check_now_row(traffic: SumoTraffic, reported: dict) -> None:
    """The "now" row equals what SUMO reported N steps earlier, converted by hand."""
    states, present = traffic.window()
    for slot, vid in enumerate(traffic.target_ids):
        assert present[0, slot] == (vid in reported)
        if vid in reported:
            np.testing.assert_allclose(states[0, slot, :3], reported[vid][:3], rtol=0, atol=1e-9)
            assert wrap_angle(states[0, slot, 3] - reported[vid][3]) == pytest.approx(0.0, abs=1e-12)


def test_frame_conversion_matches_sumo(fw, closing):
    """Our target centre is SUMO's front bumper moved back half a length along the heading, and
    our heading is pi/2 - radians(SUMO angle), at reset and while targets turn in the junction.

    SUMO runs N steps ahead of the ego: its current report is the window's newest row, and the
    "now" row (``window()[0][0]``) is its report from N steps earlier.
    """
    traffic = closing(SumoTraffic(fw.net_file))
    headings = set()
    for scenario in fw.scenarios[:3]:
        traffic.load(scenario)
        reported = [_sumo_centres(traffic)]
        lengths, widths = traffic.sizes
        for slot, t in enumerate(scenario.targets):
            vt = next(v for v in scenario.vtypes if v.id == t.vtype)
            assert (lengths[slot], widths[slot]) == (vt.length, vt.width)
            assert traffic.sumo.vehicle.getLength(traffic.target_ids[slot]) == vt.length
        assert not lengths[len(scenario.targets) :].any()
        assert _check_newest_row(traffic) == len(scenario.targets)
        for k in range(1, 61):
            traffic.advance()
            _check_newest_row(traffic)
            reported.append(_sumo_centres(traffic))
            if k >= N:
                _check_now_row(traffic, reported[k - N])
            states, present = traffic.window()
            headings.update(np.round(states[-1, present[-1], 3], 2))
    assert len(headings) > 8  # turning targets: not only the four axis headings


def test_lookahead_is_ground_truth(fw, closing):
    """The future state i in the window at ego step k is, bit for bit, the "now" state at k + i."""
    traffic = closing(SumoTraffic(fw.net_file))
    traffic.load(fw.scenarios[0])
    windows = []
    for _ in range(34):
        states, present = traffic.window()
        assert states.shape == (N + 1, 5, 4) and present.shape == (N + 1, 5)
        windows.append((states.copy(), present.copy()))
        traffic.advance()
    for k in range(30):
        for i in range(1, N + 1):
            np.testing.assert_array_equal(windows[k][0][i], windows[k + i][0][0])
            np.testing.assert_array_equal(windows[k][1][i], windows[k + i][1][0])
    # targets move: consecutive rows differ
    assert not np.array_equal(windows[0][0][0], windows[0][0][1])


def test_window_returns_copies(fw, closing):
    traffic = closing(SumoTraffic(fw.net_file))
    traffic.load(fw.scenarios[1])
    states, _ = traffic.window()
    before = states.copy()
    states[:] = 123.0
    np.testing.assert_array_equal(traffic.window()[0], before)


def _delay_second_target(set_dir: Path, scenario_id: str) -> None:
    """Give target t1 the route, lane, position and speed of t0: SUMO cannot insert it until t0
    has moved on, so it stays pending for some steps."""
    path = set_dir / "routes" / f"{scenario_id}.rou.xml"
    tree = etree.parse(str(path))
    root = tree.getroot()
    vehicles = {v.get("id"): v for v in root.iter("vehicle")}
    routes = {r.get("id"): r for r in root.iter("route")}
    t0, t1 = vehicles["t0"], vehicles["t1"]
    routes[t1.get("route")].set("edges", routes[t0.get("route")].get("edges"))
    for attr in ("departLane", "departPos", "departSpeed"):
        t1.set(attr, t0.get(attr))
    tree.write(str(path))


def test_absent_targets_are_zero_and_the_ego_is_not_a_sumo_vehicle(fourway_set, tmp_path, closing):
    """A target not yet inserted (pending) or gone from the network is absent: zero states and
    zero observation slots. SUMO only knows the targets, never the ego."""
    set_dir = tmp_path / "set"
    shutil.copytree(fourway_set, set_dir)
    scenarios = load_scenario_set(set_dir).scenarios
    sid = scenarios[1].id
    _delay_second_target(set_dir, sid)
    env = closing(JunctionEnv(set_dir, split=None, curriculum="c1", targets="live"))
    env.set_phase(0)  # observe every future state

    obs, _ = env.reset(options={"scenario": sid})
    traffic = env.targets.traffic
    sumo = traffic.sumo
    pending_vid = traffic.target_ids[1]
    assert pending_vid in sumo.simulation.getPendingVehicles()
    assert set(sumo.vehicle.getIDList()) == set(traffic.target_ids) - {pending_vid}
    states, present = traffic.window()
    assert not present[:, 1].any()
    np.testing.assert_array_equal(states[:, 1], 0.0)
    assert np.abs(obs).max() < 1e3  # no SUMO "invalid value" (-2**30) leaks into the observation
    n_targets = len(env.scenario.targets)
    for block in ("targets_now", *(f"targets_future_{i}" for i in range(1, N + 1))):
        rows = LAYOUT.view(obs, block).reshape(5, 4)
        assert np.count_nonzero(rows.any(axis=1)) == n_targets - 1, block
        np.testing.assert_array_equal(rows[n_targets - 1 :], 0.0)

    inserted_at = None
    for k in range(100):
        obs, *_ = env.step(np.zeros(2, np.float32))
        states, present = traffic.window()
        assert set(sumo.vehicle.getIDList()) <= set(traffic.target_ids)
        assert present[-1, 1] == (pending_vid in sumo.vehicle.getIDList())
        assert np.abs(obs).max() < 1e3
        if present[-1, 1] and inserted_at is None:
            inserted_at = k
        if present[0, 1]:
            break
    assert inserted_at is not None and inserted_at > 0
    rows = LAYOUT.view(obs, "targets_now").reshape(5, 4)
    assert np.count_nonzero(rows.any(axis=1)) == n_targets

    # resetting while a target is still pending must not leave a stale subscription behind
    env.reset(options={"scenario": sid})
    assert pending_vid not in sumo.vehicle.getIDList()
    env.reset(options={"scenario": scenarios[0].id})
    env.step(np.zeros(2, np.float32))
    assert set(sumo.vehicle.getIDList()) == set(traffic.target_ids)


def test_targets_gone_from_the_network_are_absent(fourway_set, closing):
    """Waiting at rest until the time-out, targets reach the end of their routes and leave: from
    then on their slots are zero, first in the future rows, then now."""
    env = closing(JunctionEnv(fourway_set, split=None, curriculum="c1", targets="live"))
    traffic = env.targets.traffic
    env.set_phase(0)
    gone_seen = future_first = False
    for scenario in env.scenario_set.scenarios[:4]:
        env.reset(options={"scenario": scenario.id})
        sumo = traffic.sumo
        was_present = np.zeros(5, dtype=bool)
        for _ in range(150):
            obs, _, terminated, _, _ = env.step(np.zeros(2, np.float32))
            states, present = traffic.window()
            alive = set(sumo.vehicle.getIDList())
            assert alive <= set(traffic.target_ids)  # the ego is never a SUMO vehicle
            for slot, vid in enumerate(traffic.target_ids):
                assert present[-1, slot] == (vid in alive)
            np.testing.assert_array_equal(states[~present], 0.0)
            now = LAYOUT.view(obs, "targets_now").reshape(5, 4)
            assert np.count_nonzero(now.any(axis=1)) == present[0].sum()
            np.testing.assert_array_equal(now[present[0].sum() :], 0.0)
            for i in range(1, N + 1):
                fut = LAYOUT.view(obs, f"targets_future_{i}").reshape(5, 4)
                assert np.count_nonzero(fut.any(axis=1)) == present[i].sum()
            if (was_present & ~present[0]).any():
                gone_seen = True
            if (present[0] & ~present[-1]).any():
                future_first = True
            was_present |= present[0]
            if terminated:
                break
        if gone_seen and future_first:
            break
    assert gone_seen and future_first


def test_sumo_starts_lazily_and_close_is_idempotent(fw, closing):
    traffic = closing(SumoTraffic(fw.net_file))
    assert not traffic.running and traffic.sumo is None
    traffic.close()  # closing what never started is fine
    traffic.load(fw.scenarios[0])
    assert traffic.running
    traffic.close()
    traffic.close()
    assert not traffic.running
    traffic.load(fw.scenarios[0])  # restartable after close
    assert traffic.running and len(traffic.sumo.vehicle.getIDList()) == len(fw.scenarios[0].targets)


def test_env_does_not_start_sumo_before_reset(fourway_set, closing):
    env = closing(JunctionEnv(fourway_set, targets="live"))
    assert not env.targets.running
    env.close()
    env.close()
    env.reset(seed=0)
    assert env.targets.running
    env.close()
    assert not env.targets.running
    env.close()


def test_second_simulation_in_one_process_is_refused(fourway_set, tjunction_set, closing):
    first = closing(JunctionEnv(fourway_set, targets="live"))
    second = closing(JunctionEnv(tjunction_set, targets="live"))  # constructing is fine: nothing starts
    first.reset(seed=1)
    with pytest.raises(SimulationAlreadyRunning, match="already running in this process") as err:
        second.reset(seed=1)
    msg = str(err.value)
    assert "one simulation per process" in msg and str(fourway_set) in msg and "SubprocVecEnv" in msg
    assert isinstance(err.value, RuntimeError)
    assert not second.targets.running
    first.step(np.zeros(2, np.float32))  # the first simulation is untouched
    assert first.targets.running
    with pytest.raises(SimulationAlreadyRunning):
        closing(SumoTraffic(first.targets.traffic.net_file)).start()
    first.close()
    obs, _ = second.reset(seed=1)  # once the first is closed, the second may start
    assert obs.shape == (129,) and second.targets.running


def test_missing_net_file(tmp_path):
    traffic = SumoTraffic(tmp_path / "nope.net.xml")
    with pytest.raises(FileNotFoundError, match=r"nope\.net\.xml"):
        traffic.start()
    assert not traffic.running


def test_too_many_targets_refused(fw, closing):
    traffic = closing(SumoTraffic(fw.net_file, max_targets=2))
    with pytest.raises(ValueError, match=f"{fw.scenarios[0].id} has 3 targets; at most 2"):
        traffic.load(fw.scenarios[0])
