"""CommonRoad scenarios as a scenario source (``junction import-commonroad``), on real files.

The three fixtures of ``tests/data/commonroad`` always; the whole ZAM_Tjunction-1 set (547 files)
where ``../shared/data/commonroad/ZAM_Tjunction-1.tar.xz`` (or ``$JUNCTION_COMMONROAD_TAR``) exists.
commonroad-io is the reference for the obstacles' states; it runs in a subprocess with protobuf's
pure-Python implementation (see :func:`generate.commonroad.read_files`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from generate.commonroad import CommonRoadError, import_set, split_ids
from generate.scenario import ScenarioError, load_scenario_set, read_tracks, scenario_set_hash

FIXTURES = Path(__file__).parent / "data" / "commonroad"
FILES = sorted(FIXTURES.glob("*.xml"))


@pytest.fixture(scope="module")
def zam_set(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("zam") / "set"
    return import_set(FILES, out, n_train=2, seed=0)


def _reference_states(files: list[Path]) -> dict:
    """{scenario id: {obstacle id: [[step, x, y, v, heading], ...]}} read by commonroad-io itself."""
    code = (
        "import json, sys, contextlib, io, warnings\n"
        "from commonroad.common.file_reader import CommonRoadFileReader\n"
        "out = {}\n"
        "for f in sys.argv[1:]:\n"
        "    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):\n"
        "        warnings.simplefilter('ignore')\n"
        "        sc, _ = CommonRoadFileReader(f).open()\n"
        "    out[str(sc.scenario_id)] = {str(o.obstacle_id): [[s.time_step, *map(float, s.position), float(s.velocity),"
        " float(s.orientation)] for s in [o.initial_state, *o.prediction.trajectory.state_list]]"
        " for o in sc.dynamic_obstacles}\n"
        "print(json.dumps(out))\n"
    )
    env = {**os.environ, "PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION": "python"}
    proc = subprocess.run([sys.executable, "-c", code, *map(str, files)], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------- the set


def test_import_writes_a_set_every_command_reads(zam_set):
    sset = load_scenario_set(zam_set)
    assert sset.layout.kind == "zam-tjunction" and sset.recorded
    assert [s.id for s in sset.scenarios] == sorted(f.stem for f in FILES)
    assert len(sset.split("train")) == 2 and len(sset.split("test")) == 1
    assert sset.time_out == pytest.approx(14.7)  # the goals' time window ends at step 147
    goals = {s.id: s.goal.lane for s in sset.scenarios}
    assert goals["ZAM_Tjunction-1_158_T-1"] == "50209" and goals["ZAM_Tjunction-1_1_T-1"] == "50203"
    for s in sset.scenarios:  # the route runs on past a goal inside the junction
        assert s.recorded.route == ("50195", "50209", "50203") and s.goal.direction == "left"
    assert (zam_set / "net.net.xml").exists() and (zam_set / "map.json").exists()


def test_import_is_deterministic(zam_set, tmp_path):
    again = import_set(list(reversed(FILES)), tmp_path / "again", n_train=2, seed=0)
    assert scenario_set_hash(again) == scenario_set_hash(zam_set)
    other = import_set(FILES, tmp_path / "other", n_train=2, seed=1)
    assert scenario_set_hash(other) != scenario_set_hash(zam_set)


def test_split_rule():
    ids = [f"s{i}" for i in range(547)]
    split = split_ids(ids, 380, seed=0)
    assert sum(v == "train" for v in split.values()) == 380
    assert split == split_ids(list(reversed(ids)), 380, seed=0)  # the input order does not matter
    assert split != split_ids(ids, 380, seed=1)


def test_tracks_are_the_files_states_exactly(zam_set):
    """Every obstacle's position, speed and heading at every step equal commonroad-io's."""
    ref = _reference_states(FILES)
    sset = load_scenario_set(zam_set)
    for sc in sset.scenarios:
        states, present, sizes, ids = read_tracks(zam_set / sc.tracks_file, 5)
        assert sorted(ids) == sorted(ref[sc.id])
        for slot, oid in enumerate(ids):
            rows = np.asarray(ref[sc.id][oid])
            steps = rows[:, 0].astype(int)
            np.testing.assert_array_equal(states[steps, slot], rows[:, 1:])
            assert present[steps, slot].all() and present[:, slot].sum() == len(steps)
            np.testing.assert_array_equal(sizes[slot], [5.0, 2.0])


def test_bank_holds_the_recorded_states(zam_set):
    from env.targets.trajectories import TrajectoryBank
    from env.task.config import EnvConfig

    sset = load_scenario_set(zam_set)
    cfg = EnvConfig(time_out=sset.time_out)
    bank = TrajectoryBank(sset, cfg, cache=False)
    bank.fill(range(len(sset.scenarios)))
    for i, sc in enumerate(sset.scenarios):
        states, present, _, _ = read_tracks(zam_set / sc.tracks_file, 5)
        held, held_present = bank.dense(i)
        n = min(len(states), len(held))
        np.testing.assert_array_equal(held[:n], states[:n])
        np.testing.assert_array_equal(held_present[:n], present[:n])
        assert not held_present[n:].any()


def test_env_starts_at_the_planning_problem_and_ends_at_the_time_window(zam_set):
    from env.adapters.junction_env import JunctionEnv
    from env.physics.dynamics import VEHICLE1

    env = JunctionEnv(zam_set, split=None)
    sc = env.scenario_set.by_id("ZAM_Tjunction-1_1_T-1")
    env.reset(options={"scenario": sc.id})
    x, y, _, v, yaw = env.ego_state
    assert (x + VEHICLE1.b * np.cos(yaw), y + VEHICLE1.b * np.sin(yaw)) == pytest.approx((sc.ego.x, sc.ego.y), abs=1e-9)
    assert (v, yaw) == pytest.approx((sc.ego.speed, sc.ego.heading))
    steps, info = 0, {}
    while "outcome" not in info:  # brake to a stand and wait: the follower does not yield
        info = env.step(np.array([0.0, -1.0], dtype=np.float32))[4]
        steps += 1
    assert env.config.time_out == pytest.approx(14.7)
    assert info["outcome"] in ("collision", "time_out") and steps <= 147
    env.close()


def test_constant_speed_ego_reaches_every_goal(zam_set):
    """The data's property: an ego at its start speed along the route reaches the goal without contact."""
    from env.adapters.junction_env import JunctionEnv
    from env.adapters.probes import constant_speed_outcome

    env = JunctionEnv(zam_set, split=None)
    results = {s.id: constant_speed_outcome(env, s.id) for s in env.scenario_set.scenarios}
    assert {sid: o for sid, (o, _) in results.items()} == dict.fromkeys(results, "goal")
    # the goal on the junction's turn lanelet is reached inside the junction, before the stem's
    s158 = env.scenario_set.by_id("ZAM_Tjunction-1_158_T-1")
    road = env.unwrapped._engine.road(env.unwrapped._engine.index[s158.id])
    assert road.goal_s[1] < road.length - 10.0
    env.close()


def test_strict_goal_needs_the_time_window(zam_set):
    from env.adapters.junction_env import JunctionEnv
    from env.adapters.probes import constant_speed_outcome
    from env.task.config import EnvConfig

    env = JunctionEnv(zam_set, split=None, config=EnvConfig(goal_check="strict"))
    outcome, steps = constant_speed_outcome(env, "ZAM_Tjunction-1_1_T-1")
    assert outcome != "goal" or steps >= 146  # only inside the goal's time steps [146, 147]
    env.close()


@pytest.mark.slow
def test_whole_zam_set(zam_whole_set):
    whole_set = zam_whole_set
    """All 547: 380 / 167 split, the constant-speed property, the goal lanelets (399 / 148)."""
    from env.adapters.junction_env import JunctionEnv
    from env.adapters.probes import constant_speed_outcome

    sset = load_scenario_set(whole_set)
    assert len(sset.scenarios) == 547 and len(sset.split("train")) == 380
    lanes = [s.goal.lane for s in sset.scenarios]
    assert (lanes.count("50203"), lanes.count("50209")) == (399, 148)
    env = JunctionEnv(whole_set, split=None)
    bad = [(s.id, o) for s in sset.scenarios if (o := constant_speed_outcome(env, s.id)[0]) != "goal"]
    env.close()
    assert bad == []


# ---------------------------------------------------------------- bad input


def _variant(tmp_path: Path, name: str, edit) -> Path:
    text = FILES[0].read_text(encoding="utf-8")
    path = tmp_path / name
    path.write_text(edit(text), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("name", "edit", "message"),
    [
        ("not-xml.xml", lambda t: "this is not XML", "malformed XML"),
        ("other.xml", lambda t: "<?xml version='1.0'?><scenario/>", "not a CommonRoad file"),
        ("old.xml", lambda t: t.replace('commonRoadVersion="2020a"', 'commonRoadVersion="2018b"'), "2018b"),
        (
            "no-problem.xml",
            lambda t: t[: t.index("<planningProblem")] + t[t.index("</planningProblem>") + len("</planningProblem>") :],
            "0 planning problems",
        ),
        (
            "two-problems.xml",
            lambda t: t.replace(
                "</commonRoad>",
                t[t.index("<planningProblem") : t.index("</planningProblem>") + len("</planningProblem>")].replace(
                    'id="60000"', 'id="60001"'
                )
                + "</commonRoad>",
            ),
            "2 planning problems",
        ),
        ("pedestrian.xml", lambda t: _circle_obstacle(t), "shape"),
        ("unreachable.xml", lambda t: _goal_lanelet(t, "50197"), "cannot be reached"),
    ],
)
def test_bad_files_are_refused_naming_the_file(tmp_path, name, edit, message):
    path = _variant(tmp_path, name, edit)
    out = tmp_path / "out"
    with pytest.raises(CommonRoadError, match=message) as exc:
        import_set([path], out, n_train=1)
    assert name in str(exc.value) and "\n" not in str(exc.value)
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


def _circle_obstacle(text: str) -> str:
    start = text.index("<shape>", text.index("<dynamicObstacle"))
    end = text.index("</shape>", start) + len("</shape>")
    return text[:start] + "<shape><circle><radius>0.4</radius></circle></shape>" + text[end:]


def _goal_lanelet(text: str, lanelet: str) -> str:
    """The goal moved onto ``lanelet`` (its position given by that lanelet's reference)."""
    g = text.index("<goalState>")
    p0 = text.index("<position>", g)
    p1 = text.index("</position>", p0) + len("</position>")
    return text[:p0] + f'<position><lanelet ref="{lanelet}"/></position>' + text[p1:]


def test_static_obstacle_stands_for_the_whole_episode(tmp_path):
    def to_static(t: str) -> str:
        start = t.index("<dynamicObstacle")
        end = t.index("</dynamicObstacle>", start) + len("</dynamicObstacle>")
        block = t[start:end]
        traj0 = block.index("<trajectory>")
        traj1 = block.index("</trajectory>") + len("</trajectory>")
        block = block[:traj0] + block[traj1:]
        return t[:start] + block.replace("dynamicObstacle", "staticObstacle") + t[end:]

    path = _variant(tmp_path, "static.xml", to_static)
    out = import_set([path], tmp_path / "out", n_train=1)
    sc = load_scenario_set(out).scenarios[0]
    states, present, _, _ = read_tracks(out / sc.tracks_file, 5)
    slot = int(np.flatnonzero(present[-1] & (states[-1, :, 2] == 0.0))[0])
    assert present[:, slot].all() and (states[:, slot] == states[0, slot]).all()


def test_files_of_two_maps_are_refused(tmp_path):
    def moved(t: str) -> str:  # the same map, one vertex moved 1 m
        i = t.index("<x>", t.index("<lanelet"))
        j = t.index("</x>", i)
        return t[: i + 3] + str(float(t[i + 3 : j]) + 1.0) + t[j:]

    other = _variant(tmp_path, "ZAM_Tjunction-1_9999_T-1.xml", moved)
    with pytest.raises(CommonRoadError, match="lanelet network differs"):
        import_set([FILES[0], other], tmp_path / "out", n_train=1)


def test_a_damaged_tracks_file_names_itself(zam_set, tmp_path):
    import shutil

    copy = tmp_path / "set"
    shutil.copytree(zam_set, copy)
    sc = load_scenario_set(copy).scenarios[0]
    (copy / sc.tracks_file).write_text("obstacle,time_step,x,y,v,heading,length,width\n1,0,nan,0,0,0,5,2\n")
    with pytest.raises(ScenarioError, match=sc.tracks_file.split("/")[-1]):
        read_tracks(copy / sc.tracks_file, 5)


def test_cli_import_and_eval(tmp_path):
    from tests.cli_helpers import junction

    out = tmp_path / "set"
    res = junction("import-commonroad", *map(str, FILES), "--out", str(out), "--train", "2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "3 zam-tjunction scenarios (2 train, 1 test" in res.stdout
    res = junction("import-commonroad", str(FILES[0]), "--out", str(out), "--train", "1", cwd=tmp_path)
    assert res.returncode == 2 and "exists" in res.stderr and "Traceback" not in res.stderr
    res = junction(
        "eval", "--policy", "ttc", "--scenarios", str(out), "--split", "test", "--out", str(tmp_path / "t.json")
    )
    assert res.returncode == 0, res.stderr
    report = json.loads((tmp_path / "t.json").read_text())
    assert report["layout"] == "zam-tjunction" and report["episodes"] == 1


def test_gym_make_zam(zam_set):
    import gymnasium as gym

    import env  # noqa: F401 (registers the ids)

    e = gym.make("junction/ZAMTJunction-v0", scenarios=str(zam_set), split="test")
    obs, _ = e.reset(seed=0)
    assert obs.shape == (129,)
    e.close()
    with pytest.raises(ScenarioError, match="zam-tjunction"):
        gym.make("junction/TJunction-v0", scenarios=str(zam_set))


def test_live_sumo_moves_the_obstacles_along_their_tracks(zam_set):
    """``targets="live"``: SUMO vehicles placed at the recorded poses every step (nothing drives them);
    the windows equal the bank's, and SUMO's vehicles stand where the tracks say (SUMO runs the
    look-ahead's N steps ahead of the ego, as for generated sets: at the window's last frame)."""
    from env.adapters.junction_env import JunctionEnv
    from env.physics.coordinates import sumo_to_centre

    sid = "ZAM_Tjunction-1_158_T-1"
    bank = JunctionEnv(zam_set, split=None)
    live = JunctionEnv(zam_set, split=None, targets="live")
    try:
        for e in (bank, live):
            e.reset(options={"scenario": sid})
        traffic = live.targets.traffic
        for steps in range(150):  # noqa: B007 (counted)
            sb, pb = bank.target_window()
            sl, pl = live.target_window()
            np.testing.assert_array_equal(pl, pb)
            np.testing.assert_array_equal(sl[pl], sb[pb])
            sumo = traffic.sumo
            for slot, vid in enumerate(traffic.target_ids):
                if pl[-1, slot]:
                    x, y = sumo.vehicle.getPosition(vid)
                    cx, cy, _ = sumo_to_centre(x, y, sumo.vehicle.getAngle(vid), traffic.sizes[0][slot])
                    assert (cx, cy) == pytest.approx(tuple(sl[-1, slot, :2]), abs=1e-6)
                else:
                    assert vid not in sumo.vehicle.getIDList()
            action = np.array([0.0, 0.0], dtype=np.float32)
            outs = [e.step(action) for e in (bank, live)]
            assert outs[0][1] == outs[1][1]
            if outs[0][2] or outs[0][3]:
                break
        assert steps > 20
    finally:
        bank.close()
        live.close()


@pytest.mark.slow  # sumo-gui under Xvfb
def test_sumo_gui_replays_a_zam_episode(zam_set, tmp_path):
    """A recorded episode of an imported scenario replays in sumo-gui on the converted net: the ego and
    the obstacles at their recorded poses, the goal region drawn, a screenshot that shows them."""
    from env.adapters.junction_env import JunctionEnv
    from env.playback.display import virtual_display
    from env.playback.recording import EpisodeRecorder, load_episode
    from env.playback.replay import SumoGuiReplay
    from tests.test_replay import check_screenshot, expected_sumo_poses

    env = JunctionEnv(zam_set, split=None)
    rec = EpisodeRecorder(env, tmp_path / "episodes")
    rec.reset(options={"scenario": "ZAM_Tjunction-1_1_T-1"})
    for _ in range(40):
        rec.step(np.array([0.0, 0.2], dtype=np.float32))
    rec.close()
    env.close()
    ep = load_episode(rec.last_path)
    assert len(ep.target_ids) == 5
    readbacks, shot = {}, tmp_path / "shot.png"
    with virtual_display(force=True), SumoGuiReplay(ep, speed=0) as replay:
        replay.run(screenshot=shot, screenshot_step=20, on_row=lambda k, r: readbacks.__setitem__(k, r))
        np.testing.assert_allclose(replay.conn.polygon.getShape("goal"), replay.goal_xy, atol=1e-6)
    for k, got in readbacks.items():
        for vid, (x, y, _) in expected_sumo_poses(ep, k).items():
            assert got[vid][:2] == pytest.approx((x, y), abs=1e-6), (k, vid)
    check_screenshot(shot)


def test_exact_resume_restores_the_goal_regions(zam_set):
    """A resumed run's envs get back each episode's goal region (geometry, derived from the scenario, not
    saved) and then step exactly as the uninterrupted envs. The model is a stand-in holding what
    ``train.resume_state`` reads of SB3's PPO (its env and last observation): a pure unit test of the envs."""
    import types

    from env.task.config import EnvConfig
    from train.envs import make_vec_env
    from train.resume_state import capture, restore

    def model(venv, obs=None):
        return types.SimpleNamespace(get_env=lambda: venv, _last_obs=obs, _last_episode_starts=np.zeros(2, bool))

    a = make_vec_env(zam_set, 2, "none", EnvConfig(), split=None)
    a.seed(7)
    obs = a.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, *_ = a.step(rng.uniform(-0.3, 0.3, (2, 2)).astype(np.float32))
    arrays, info = capture(model(a, obs), [np.nan] * 10)
    b = make_vec_env(zam_set, 2, "none", EnvConfig(), split=None)
    restore(model(b), arrays, info, "test")
    ca, cb = a.unwrapped.engine.core, b.unwrapped.engine.core
    assert all(x is not None and x.equals(y) for x, y in zip(ca.goal_area, cb.goal_area, strict=True))
    assert np.array_equal(ca.goal_bounds, cb.goal_bounds) and np.array_equal(ca.goal_window, cb.goal_window)
    for _ in range(200):  # through the episodes' ends (147 steps) and the resets after them
        act = rng.uniform(-0.3, 0.3, (2, 2)).astype(np.float32)
        ra, rb = a.step(act), b.step(act)
        for x, y in zip(ra[:3], rb[:3], strict=True):
            assert np.array_equal(x, y)
    a.close()
    b.close()


def test_a_missing_reader_names_the_install(monkeypatch, tmp_path):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "commonroad" else real(name, *a))
    with pytest.raises(CommonRoadError, match=r"^commonroad-io is not installed: pip install --no-deps commonroad-io"):
        import_set(FILES, tmp_path / "set", n_train=2, seed=0)
    assert not (tmp_path / "set").exists()
