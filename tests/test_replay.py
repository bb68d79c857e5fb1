"""Replay of a recorded episode in the real sumo-gui under Xvfb: the poses SUMO reports back
equal the recorded ones in SUMO's frame, the screenshot shows the scene, the FCD export parses
with sumolib and matches, and ``junction replay`` works end to end.

Tolerance of the pose check: moveToXY with keepRoute=2 puts a vehicle at exactly the given
position and angle; positions travel as IEEE doubles both ways (observed error 0), and SUMO
keeps angles in radians internally, so compass degrees come back with ~1e-14 deg of round-off.
We allow 1e-6 m and 1e-6 deg: far above round-off, and far below any convention error (a
front-bumper/centre mix-up is 2.1 m, a frame mix-up tens of degrees).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from env.adapters.junction_env import JunctionEnv
from env.physics.coordinates import centre_to_front, heading_to_sumo_angle
from env.playback.display import ReplayError, virtual_display
from env.playback.outputs import write_fcd
from env.playback.recording import EpisodeRecorder, load_episode
from env.playback.replay import EGO_ID, SumoGuiReplay

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "fw-00001"
STEPS = 40
SHOT_ROW = 30

pytestmark = [
    pytest.mark.slow,  # sumo-gui under Xvfb, screenshots, a recorded episode
    pytest.mark.skipif(
        shutil.which("Xvfb") is None and not os.environ.get("DISPLAY"),
        reason="needs Xvfb (apt-get install xvfb, see .ci/apt-packages.txt)",
    ),
]


@pytest.fixture(scope="module")
def episode_file(tmp_path_factory) -> Path:
    """A scripted STEPS-step episode on a 20-scenario four-way set (cut: outcome unfinished)."""
    from generate.sampling import default_settings
    from generate.writer import generate_set

    root = tmp_path_factory.mktemp("replay")
    sset = generate_set(default_settings("four-way", count=20), root / "set")
    env = JunctionEnv(sset, split=None)
    try:
        rec = EpisodeRecorder(env, root / "episodes")
        rec.reset(options={"scenario": SCENARIO})
        for k in range(STEPS):
            _, _, terminated, _, _ = rec.step(np.array([0.0, 0.3], dtype=np.float32))
            assert not terminated, f"the scripted episode ended early, at step {k + 1}"
        rec.close()
    finally:
        env.close()
    return rec.last_path


def expected_sumo_poses(ep, k: int) -> dict[str, tuple[float, float, float]]:
    """Row k in SUMO's frame, converted here with env.physics.coordinates (not with env.playback.replay)."""
    x, y, yaw = ep.ego_pose[k]
    out = {EGO_ID: (*centre_to_front(x, y, yaw, ep.header["ego"]["length"]), heading_to_sumo_angle(yaw))}
    for i in np.flatnonzero(ep.target_present[k]):
        x, y, _, h = ep.target_state[k, i]
        out[str(ep.target_ids[i])] = (*centre_to_front(x, y, h, ep.target_length[i]), heading_to_sumo_angle(h))
    return out


def _angle_diff(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def check_screenshot(path: Path) -> None:
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    rgb = (img[..., :3] * 255).round().astype(np.int32)
    assert rgb.std() > 0.1 * 255
    assert len(np.unique(rgb.reshape(-1, 3) @ [65536, 256, 1])) >= 5
    red = (rgb[..., 0] > 180) & (rgb[..., 1] < 70) & (rgb[..., 2] < 70)
    assert red.sum() > 100, "the red ego is visible"
    blue = (rgb[..., 2] > 170) & (rgb[..., 0] < 110)
    assert blue.sum() > 100, "targets are visible"


def test_sumo_gui_replay_puts_vehicles_at_the_recorded_poses(episode_file, tmp_path):
    ep = load_episode(episode_file)
    assert ep.steps == STEPS
    readbacks = {}
    shot = tmp_path / "shot.png"
    with virtual_display(force=True), SumoGuiReplay(ep, speed=0) as replay:
        replay.run(screenshot=shot, screenshot_step=SHOT_ROW, on_row=lambda k, r: readbacks.__setitem__(k, r))
        assert replay.conn.polygon.getIDList() == ("goal", "reference_path")
        np.testing.assert_allclose(replay.conn.polygon.getShape("goal"), replay.goal_xy, atol=1e-6)
        assert replay.conn.vehicle.getTypeID(EGO_ID) == "replay_ego"
        assert replay.conn.vehicletype.getColor("replay_ego")[:3] == (230, 20, 20)
        assert replay.conn.vehicletype.getLength("replay_ego") == pytest.approx(4.298)
    assert sorted(readbacks) == list(range(STEPS + 1))
    checked = 0
    for k, got in readbacks.items():
        want = expected_sumo_poses(ep, k)
        assert set(got) == set(want), f"row {k}: vehicles in SUMO {sorted(got)} != recorded {sorted(want)}"
        for vid, (x, y, angle) in want.items():
            gx, gy, ga = got[vid]
            assert abs(gx - x) <= 1e-6 and abs(gy - y) <= 1e-6, (k, vid, (gx, gy), (x, y))
            assert _angle_diff(ga, angle) <= 1e-6, (k, vid, ga, angle)
            checked += 1
    assert checked > 3 * STEPS
    check_screenshot(shot)


def test_fcd_export_parses_with_sumolib_and_matches(episode_file, tmp_path):
    import sumolib

    ep = load_episode(episode_file)
    out = write_fcd(ep, tmp_path / "ep.fcd.xml")
    steps = list(
        sumolib.xml.parse_fast_nested(
            str(out), "timestep", ["time"], "vehicle", ["id", "x", "y", "angle", "type", "speed"]
        )
    )
    rows: dict[float, dict] = {}
    for timestep, vehicle in steps:
        rows.setdefault(float(timestep.time), {})[vehicle.id] = vehicle
    assert sorted(rows) == pytest.approx(list(ep.time))
    for k, t in enumerate(ep.time):
        got = rows[min(rows, key=lambda s: abs(s - t))]
        want = expected_sumo_poses(ep, k)
        assert set(got) == set(want)
        for vid, (x, y, angle) in want.items():
            v = got[vid]
            assert (float(v.x), float(v.y), float(v.angle)) == pytest.approx((x, y, angle), abs=1e-9)
            assert v.type == ("ego" if vid == EGO_ID else "target")
        assert float(got[EGO_ID].speed) == pytest.approx(ep.ego_state[k, 3], abs=1e-9)
    # SUMO's own reader of FCD files in sumolib.output agrees on the vehicles
    parsed = list(sumolib.output.parse(str(out), "timestep"))
    assert len(parsed) == STEPS + 1 and parsed[0].vehicle[0].id == EGO_ID


def test_junction_replay_screenshot_end_to_end(episode_file, tmp_path):
    shot, fcd = tmp_path / "cli.png", tmp_path / "cli.xml"
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}  # headless: the command starts Xvfb
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "train.cli",
            "replay",
            str(episode_file),
            "--speed",
            "0",
            "--screenshot",
            str(shot),
            "--fcd",
            str(fcd),
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"scenario {SCENARIO}" in proc.stdout and "screenshot:" in proc.stdout
    check_screenshot(shot)
    assert fcd.stat().st_size > 1000


def test_junction_replay_refuses_a_bad_file(episode_file, tmp_path, capsys):
    from train.cli import main

    bad = tmp_path / "bad.npz"
    bad.write_bytes(episode_file.read_bytes()[:200])
    assert main(["replay", str(bad), "--no-gui"]) == 2
    err = capsys.readouterr().err
    assert "junction replay: error:" in err and str(bad) in err and "truncated or corrupt" in err
    assert main(["replay", str(episode_file), "--scenarios", str(tmp_path / "nowhere"), "--no-gui"]) == 2
    assert "not a scenario set" in capsys.readouterr().err


def test_no_display_and_no_xvfb_is_a_clear_error(monkeypatch):
    import env.playback.display as display

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(display.shutil, "which", lambda name: None)
    with pytest.raises(ReplayError, match="apt-get install xvfb"), virtual_display():
        pass
