"""The Gymnasium env end to end on the real SUMO (libsumo): hand-checked observations, one
scripted episode per outcome, determinism in and across processes, the Gymnasium and SB3 env
checkers, curricula through the env, and errors that name their cause.

libsumo runs one simulation per process: every env made here is closed at teardown.
"""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import shapely
import sumolib.geomhelper as gh
from kernel_calls import to_frame
from shapely.geometry import Polygon

from env.adapters.junction_env import JunctionEnv
from env.adapters.registration import IDS, register_envs
from env.physics.collision import corners
from env.physics.coordinates import wrap_angle
from env.physics.dynamics import VEHICLE1, center_pose
from env.physics.road import scenario_road
from env.task.config import EnvConfig
from env.task.observation import LAYOUT
from env.task.reward import TERMS
from generate.scenario import load_scenario_set
from sumo_net.geometry import drivable_area, read_net

# ``import env`` registers the ids, but under plain ``pytest`` the editable install may resolve
# ``env`` as a namespace package (its __init__ never runs), so register explicitly.
register_envs()

ROOT = Path(__file__).resolve().parents[1]
S = LAYOUT.slices
CFG = EnvConfig()
ZERO = np.zeros(2, dtype=np.float32)


def act(steer: float, accel: float, *extra: float) -> np.ndarray:
    return np.array([steer, accel, *extra], dtype=np.float32)


def run(env, scenario_id: str, policy: Callable[[np.ndarray, int], np.ndarray], max_steps: int = 400):
    """Reset to ``scenario_id`` and step ``policy(obs, k)`` until the episode ends.

    Returns the list of (obs, reward, terminated, truncated, info), the reset observation first
    with reward None.
    """
    obs, info = env.reset(options={"scenario": scenario_id})
    assert info == {"scenario": scenario_id}
    out = [(obs, None, False, False, info)]
    for k in range(max_steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs, k))
        out.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            break
    return out


def search(env, policy, outcome: str, direction: str | None = None, limit: int = 60):
    """The first scenario (in set order) whose episode under ``policy`` ends with ``outcome``."""
    tried = []
    for sc in env.scenario_set.scenarios[:limit]:
        if direction is not None and sc.goal.direction != direction:
            continue
        trace = run(env, sc.id, policy)
        tried.append((sc.id, trace[-1][4].get("outcome")))
        if trace[-1][4].get("outcome") == outcome:
            return sc, trace
    pytest.fail(f"no scenario ended with {outcome!r} under this policy; tried {tried}")


def check_reward(reward: float, info: dict) -> None:
    """The reward is the sum of its reported terms (and the dropout bonus)."""
    assert set(TERMS) <= set(info)
    assert reward == pytest.approx(sum(info[t] for t in TERMS) + info["dropout_bonus"], abs=1e-9)


def check_final(trace, outcome: str, terminal: float) -> dict:
    for _, _, terminated, truncated, info in trace[1:-1]:
        assert not terminated and not truncated and "outcome" not in info
    _, _, terminated, truncated, info = trace[-1]
    assert terminated is True and truncated is False
    assert info["outcome"] == outcome
    assert info["is_success"] is (outcome == "goal")
    assert info["terminal"] == terminal
    for _, r, _, _, inf in trace[1:]:
        check_reward(r, inf)
    return info


def ego_polygon(env) -> Polygon:
    cx, cy, yaw = center_pose(env.ego_state)
    return Polygon(corners(cx, cy, yaw, VEHICLE1.length, VEHICLE1.width))


def combined_accel_sq(env, obs) -> float:
    x = env.ego_state
    lateral = x[3] * x[3] / VEHICLE1.wheelbase * math.tan(x[2])
    return float(obs[S["ego"]][1]) ** 2 + lateral**2


# ---------------------------------------------------------------- registration


def test_gym_ids_and_spaces(fourway_set, tjunction_set, closing):
    assert set(IDS) == {"junction/FourWay-v0", "junction/TJunction-v0", "junction/ZAMTJunction-v0"}
    for env_id, set_dir in (("junction/FourWay-v0", fourway_set), ("junction/TJunction-v0", tjunction_set)):
        env = closing(gym.make(env_id, scenarios=set_dir))
        assert env.spec.id == env_id
        assert env.observation_space.shape == (129,) and env.observation_space.dtype == np.float32
        assert env.action_space.shape == (2,)
        np.testing.assert_array_equal(env.action_space.low, -1.0)
        np.testing.assert_array_equal(env.action_space.high, 1.0)
        assert not env.unwrapped.started  # nothing starts before reset
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        assert env.unwrapped.scenario.split == "train"
        env.close()


# ---------------------------------------------------------------- hand-computed observation


def _lane_pose(net, lane_id: str, s: float) -> tuple[float, float, float]:
    """Point and heading [rad] at arc length ``s`` of a (straight) lane, from the net."""
    shape = net.getLane(lane_id).getShape()
    x, y = gh.positionAtShapeOffset(shape, s)
    (x0, y0), (x1, y1) = shape[0][:2], shape[-1][:2]
    return x, y, math.atan2(y1 - y0, x1 - x0)


def test_reset_observation_matches_hand_computation(fourway_set, closing):
    """At reset the ego is at rest on its lane, heading along it: every block is known by hand,
    the targets from their departure (now) and from SUMO's report (future state 4)."""
    sset = load_scenario_set(fourway_set)
    layout = sset.layout
    net = read_net(str(sset.net_file))
    lane_len = net.getLane("S_in_0").getLength()
    sc = next(s for s in sset.scenarios if s.goal.direction == "straight" and s.ego.s < lane_len - 20)
    env = closing(JunctionEnv(fourway_set, split=None, curriculum="c1", targets="live"))  # SUMO is asked below
    env.set_phase(0)  # keep every future state
    obs, _ = env.reset(options={"scenario": sc.id})
    assert obs.dtype == np.float32 and obs.shape == (129,)

    ex, ey, eh = _lane_pose(net, sc.ego.lane, sc.ego.s)
    assert eh == pytest.approx(math.pi / 2)  # the ego arm S points north
    cx, cy, yaw = center_pose(env.ego_state)
    assert (cx, cy, yaw) == (pytest.approx(ex), pytest.approx(ey), pytest.approx(eh))

    np.testing.assert_allclose(obs[S["ego"]], [0.0, 0.0, 0.0, 0.0], atol=1e-6)  # heading from the start lane
    # the waypoints sit CFG.waypoint_offsets along the (straight) path from the ego's projection,
    # clamped to the path's ends (e.g. -1000 m would be the path's start, sc.ego.s behind the ego)
    path_len = scenario_road(sset.net_file, sc, CFG.path_resolution).length
    along = np.clip(CFG.waypoint_offsets, -sc.ego.s, path_len - sc.ego.s)
    expected_path = np.column_stack([along, np.zeros(5), np.zeros(5)]).ravel()
    np.testing.assert_allclose(obs[S["path"]], expected_path, atol=1e-5)
    np.testing.assert_allclose(obs[S["goal"]], [0.0, 0.0, 0.0, CFG.time_out], atol=1e-6)
    half = layout.lane_width / 2  # 1.75
    road_left = layout.lane_width * layout.lanes + half  # across the opposite lanes: 5.25
    np.testing.assert_allclose(obs[S["road"]], [0.0, 0.0, road_left, half, half, half], atol=1e-5)
    assert (half, road_left) == (1.75, 5.25)

    # targets now: just inserted at their departure position, front bumper at departPos
    now = []
    for t in sc.targets:
        fx, fy, h = _lane_pose(net, f"{t.edges[0]}_{t.depart_lane}", t.depart_pos)
        length = next(v.length for v in sc.vtypes if v.id == t.vtype)
        tx, ty = fx - 0.5 * length * math.cos(h), fy - 0.5 * length * math.sin(h)
        # ego heading north: ahead is +y, left is -x
        now.append((math.hypot(tx - ex, ty - ey), [ty - ey, -(tx - ex), t.depart_speed, wrap_angle(h - eh)]))
    now.sort(key=lambda d: d[0])  # nearest first
    expected_now = np.zeros((5, 4))
    expected_now[: len(now)] = [r for _, r in now]
    np.testing.assert_allclose(obs[S["targets_now"]].reshape(5, 4), expected_now, atol=1e-4)

    # future state 4 is what SUMO reports right now (it runs N steps ahead of the ego)
    traffic = env.targets.traffic
    sumo = traffic.sumo
    fut = {}
    for vid in traffic.target_ids:
        fx, fy = sumo.vehicle.getPosition(vid)
        h = math.pi / 2 - math.radians(sumo.vehicle.getAngle(vid))
        half_len = 0.5 * sumo.vehicle.getLength(vid)
        tx, ty = fx - half_len * math.cos(h), fy - half_len * math.sin(h)
        rx, ry = to_frame(tx - ex, ty - ey, eh)
        fut[vid] = [rx, ry, sumo.vehicle.getSpeed(vid), wrap_angle(h - eh)]
    # same slot order as now (nearest now first)
    states, _ = env.target_window()
    dist_now = np.hypot(states[0, : len(sc.targets), 0] - ex, states[0, : len(sc.targets), 1] - ey)
    expected_fut = np.zeros((5, 4))
    expected_fut[: len(sc.targets)] = [fut[traffic.target_ids[j]] for j in np.argsort(dist_now, kind="stable")]
    np.testing.assert_allclose(obs[S["targets_future_4"]].reshape(5, 4), expected_fut, atol=1e-4)
    assert not np.allclose(expected_fut[:3], expected_now[:3], atol=0.1)  # 0.4 s later: moved


# ---------------------------------------------------------------- outcomes


def test_collision_with_a_crossing_target(fw_env):
    """Straight ahead at 90 % throttle into the junction: some scenario's crossing target is hit."""
    sc, trace = search(fw_env, lambda o, k: act(0.0, 0.9), "collision")
    info = check_final(trace, "collision", -1000.0)
    assert trace[-1][1] == pytest.approx(-1000.0 + info["advance_long"] + info["advance_lat"] + info["dropout_bonus"])
    # independent check: the footprints intersect (shapely), in the target's "now" state
    ego = ego_polygon(fw_env)
    states, present = fw_env.target_window()
    lengths, widths = fw_env.target_sizes().T
    hits = [
        ego.intersects(Polygon(corners(*states[0, j, [0, 1, 3]], lengths[j], widths[j])))
        for j in range(len(sc.targets))
        if present[0, j]
    ]
    assert any(hits)
    assert ego.within(drivable_area(fw_env.scenario_set.net_file))  # not an off-road in disguise


def test_off_road_when_steering_hard_at_low_speed(fw_env):
    sc, trace = search(fw_env, lambda o, k: act(-1.0, 0.3), "off_road")
    info = check_final(trace, "off_road", -1000.0)
    obs = trace[-1][0]
    assert obs[S["ego"]][0] < 5.0  # slow
    assert combined_accel_sq(fw_env, obs) < VEHICLE1.a_max**2  # well inside the friction circle
    area = drivable_area(fw_env.scenario_set.net_file)
    shapely.prepare(area)
    assert not ego_polygon(fw_env).within(area)
    assert info["advance_lat"] < 0  # drifting away from the path
    # one step earlier the ego was still on the road
    fw_env.reset(options={"scenario": sc.id})
    for _ in range(len(trace) - 2):
        fw_env.step(act(-1.0, 0.3))
    assert ego_polygon(fw_env).within(area)


def test_dynamics_violation_when_steering_hard_at_speed(fw_env):
    """Friction circle: a^2 + (v * yaw_rate)^2 > 11.5^2 after reaching 10 m/s and steering hard."""

    def policy(obs, k):
        return act(0.0, 0.9) if obs[S["ego"]][0] < 10.0 else act(1.0, 0.0)

    _, trace = search(fw_env, policy, "dynamics")
    check_final(trace, "dynamics", -1000.0)
    obs = trace[-1][0]
    assert obs[S["ego"]][0] >= 10.0
    assert combined_accel_sq(fw_env, obs) > VEHICLE1.a_max**2
    assert ego_polygon(fw_env).within(drivable_area(fw_env.scenario_set.net_file))
    prev = trace[-2][0]
    v, steer = prev[S["ego"]][0], prev[S["ego"]][2]
    assert prev[S["ego"]][1] ** 2 + (v * v / VEHICLE1.wheelbase * math.tan(steer)) ** 2 <= VEHICLE1.a_max**2 + 1e-3


def test_full_throttle_straight_is_not_a_dynamics_violation(fw_env):
    fw_env.reset(options={"scenario": fw_env.scenario_set.scenarios[0].id})
    for _ in range(6):  # 0.6 s: no target is near yet
        *_, info = fw_env.step(act(0.0, 1.0))
        assert info.get("outcome") != "dynamics"


def test_time_out_after_1500_steps_at_rest(fw_env):
    """The paper's "time-out of 150 sec": 1,500 steps of 0.1 s (see EnvConfig.time_out)."""
    sc = fw_env.scenario_set.scenarios[2]
    trace = run(fw_env, sc.id, lambda o, k: ZERO, max_steps=2000)
    assert len(trace) - 1 == round(CFG.time_out / CFG.step_length) == 1500
    info = check_final(trace, "time_out", -100.0)
    assert trace[-1][1] == pytest.approx(-100.0)
    assert info["advance_long"] == 0.0 and info["advance_lat"] == 0.0
    for k, (obs, *_) in enumerate(trace):
        assert obs[S["goal"]][3] == pytest.approx(CFG.time_out - k * CFG.step_length, abs=1e-5)
        assert obs[S["ego"]][0] == 0.0
    with pytest.raises(RuntimeError, match="call reset"):
        fw_env.step(ZERO)


def pursuit(v_target: float, look: int) -> Callable[[np.ndarray, int], np.ndarray]:
    """Pure pursuit on the observation's waypoint ``look`` (ego frame) with a P speed control."""

    def policy(obs, k):
        ego, path = obs[S["ego"]], obs[S["path"]].reshape(5, 3)
        x, y = path[look, 0], path[look, 1]
        want = math.atan(VEHICLE1.wheelbase * 2 * y / (x * x + y * y))  # steering for the arc
        steer_rate = np.clip((want - ego[2]) / CFG.step_length / VEHICLE1.steer_rate_max, -1, 1)
        accel = np.clip(2 * (v_target - ego[0]) / VEHICLE1.a_max, -1, 1)
        return act(steer_rate, accel)

    return policy


LOOK_5M = CFG.waypoint_offsets.index(5.0)  # pure pursuit on the 5 m waypoint


@pytest.mark.parametrize(
    ("direction", "v_target", "look"), [("straight", 6.0, LOOK_5M), ("left", 6.0, LOOK_5M), ("right", 3.0, LOOK_5M)]
)
def test_scripted_drive_reaches_the_goal(fw_env, direction, v_target, look):
    sc, trace = search(fw_env, pursuit(v_target, look), "goal", direction=direction)
    info = check_final(trace, "goal", 2000.0)
    obs, reward = trace[-1][0], trace[-1][1]
    assert reward == pytest.approx(2000.0 + info["advance_long"] + info["advance_lat"] + info["dropout_bonus"])
    assert reward > 2000.0 - 10.0
    assert abs(obs[S["goal"]][0]) <= sc.goal.heading_tolerance
    assert abs(obs[S["road"]][1]) <= 1.75
    # advancement telescopes: the summed d_long is the arc length driven along the path
    road = scenario_road(fw_env.scenario_set.net_file, sc, CFG.path_resolution)
    s_end = sc.ego.s + sum(inf["advance_long"] for *_, inf in trace[1:]) / CFG.reward.rho_long
    assert road.goal_s[0] <= s_end <= road.goal_s[1]
    np.testing.assert_allclose(
        [o[S["goal"]][1] * CFG.reward.rho_long for o, *_ in trace[1:]],
        [inf["advance_long"] for *_, inf in trace[1:]],
        rtol=1e-5,
        atol=1e-5,
    )


# ---------------------------------------------------------------- determinism

EPISODE_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from env.adapters.junction_env import JunctionEnv

    def episode(set_dir, seed, steps=60):
        env = JunctionEnv(set_dir, split=None, curriculum="c1")
        env.set_phase(0)
        try:
            rng = np.random.default_rng(seed)
            obs, info = env.reset(seed=seed)
            out, rewards = [obs], []
            for _ in range(steps):
                a = (rng.uniform(-1, 1, 2) * [0.3, 1.0]).astype(np.float32)
                obs, r, terminated, truncated, info = env.step(a)
                out.append(obs)
                rewards.append(r)
                if terminated:
                    break
            return env.scenario.id, np.stack(out), np.array(rewards)
        finally:
            env.close()

    if __name__ == "__main__":
        sid, obs, rewards = episode(sys.argv[1], int(sys.argv[2]))
        np.save(sys.argv[3], obs)
        np.save(sys.argv[4], rewards)
        print(sid)
""")


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(a.tobytes())
    return h.hexdigest()


def _episode_in_process(env, seed: int, steps: int = 60):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for _ in range(steps):
        obs, r, terminated, _, _ = env.step((rng.uniform(-1, 1, 2) * [0.3, 1.0]).astype(np.float32))
        out.append(obs)
        rewards.append(r)
        if terminated:
            break
    return env.scenario.id, np.stack(out), np.array(rewards)


@pytest.mark.slow
def test_same_seed_same_actions_bit_identical_in_and_across_processes(fourway_set, tmp_path, closing):
    seed = 7
    script = tmp_path / "episode.py"
    script.write_text(EPISODE_SCRIPT)
    digests, ids = [], []
    for run_no in range(2):
        o, r = tmp_path / f"obs{run_no}.npy", tmp_path / f"rew{run_no}.npy"
        proc = subprocess.run(
            [sys.executable, str(script), str(fourway_set), str(seed), str(o), str(r)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert proc.returncode == 0, proc.stderr
        ids.append(proc.stdout.strip())
        digests.append(hashlib.sha256(o.read_bytes() + r.read_bytes()).hexdigest())
    assert ids[0] == ids[1] and digests[0] == digests[1]
    sub_obs, sub_rew = np.load(tmp_path / "obs0.npy"), np.load(tmp_path / "rew0.npy")
    assert len(sub_obs) > 10 and np.abs(LAYOUT.view(sub_obs, "targets_future_4")).sum() > 0

    # in this process: twice in a row (with another episode between), and equal to the subprocesses
    env = closing(JunctionEnv(fourway_set, split=None, curriculum="c1"))
    env.set_phase(0)
    first = _episode_in_process(env, seed)
    other = _episode_in_process(env, seed + 1)
    second = _episode_in_process(env, seed)
    assert first[0] == second[0] == ids[0]
    assert _digest(*first[1:]) == _digest(*second[1:]) == _digest(sub_obs, sub_rew)
    assert other[0] != first[0] or _digest(*other[1:]) != _digest(*first[1:])


def test_reset_seed_picks_scenarios_reproducibly(fourway_set, closing):
    env = closing(JunctionEnv(fourway_set))
    env.reset(seed=11)
    picks = [env.scenario.id] + [env.reset()[1]["scenario"] for _ in range(5)]
    env.reset(seed=11)
    again = [env.scenario.id] + [env.reset()[1]["scenario"] for _ in range(5)]
    assert picks == again and len(set(picks)) > 1
    assert all(env.scenario_set.by_id(p).split == "train" for p in picks)
