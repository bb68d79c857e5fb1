"""The env's ``rgb_array`` renderer: frame shape and content (the ego where it is, targets,
goal region), Gymnasium's render checks and wrappers, and videos of recorded episodes.

libsumo runs one simulation per process: every env made here is closed before the test ends.
Gymnasium's ``check_env`` on an env made by ``gym.make`` would make a second env for each
render mode while the first is open, which libsumo refuses; such callers pass
``skip_render_check=True`` and the render mode is checked here on an env made directly.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from env.adapters.junction_env import JunctionEnv
from env.physics.dynamics import center_pose
from env.playback.display import ReplayError
from env.playback.outputs import write_video
from env.playback.recording import EpisodeRecorder, load_episode
from env.playback.render import EGO_COLOUR, TARGET_COLOUR, FrameRenderer, episode_frames, junction_centre

SCENARIO = "fw-00003"
STEPS = 25


@pytest.fixture(scope="module")
def small_set(tmp_path_factory) -> Path:
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return generate_set(default_settings("four-way", count=20), tmp_path_factory.mktemp("render") / "set")


def _rgb(hex_colour: str) -> np.ndarray:
    return np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)])


def _mask(frame: np.ndarray, hex_colour: str, tol: int = 12) -> np.ndarray:
    return np.all(np.abs(frame.astype(int) - _rgb(hex_colour)) <= tol, axis=-1)


@pytest.fixture(scope="module")
def rendered(small_set, tmp_path_factory):
    """STEPS scripted steps of a rendering env under RenderCollection and EpisodeRecorder."""
    from gymnasium.wrappers import RenderCollection

    out = tmp_path_factory.mktemp("episodes")
    env = JunctionEnv(small_set, split=None, curriculum="c1", render_mode="rgb_array")
    poses = []
    try:
        before_reset = env.render()
        rec = EpisodeRecorder(RenderCollection(env), out)
        rec.reset(options={"scenario": SCENARIO})
        poses.append(np.array(center_pose(env.ego_state)))
        for _ in range(STEPS):
            rec.step(np.array([0.02, 0.6], dtype=np.float32))
            poses.append(np.array(center_pose(env.ego_state)))
        frames = rec.render()  # RenderCollection: every frame since reset
        rec.close()  # saves the cut episode (outcome "unfinished")
    finally:
        env.close()
    return {
        "before_reset": before_reset,
        "frames": frames,
        "poses": poses,
        "episode": rec.last_path,
        "net": env.scenario_set.net_file,
        "set": env.scenario_set,
    }


def test_frames_show_ego_targets_and_goal(rendered):
    frames = rendered["frames"]
    assert len(frames) == STEPS + 1
    w = h = 640
    cx0, cy0 = junction_centre(str(rendered["net"]))
    for frame, (x, y, _) in zip(frames, rendered["poses"], strict=True):
        assert frame.shape == (h, w, 3) and frame.dtype == np.uint8
        assert frame.std() > 20 and len(np.unique(frame.reshape(-1, 3).astype(np.int32) @ [65536, 256, 1])) > 6
        ego = _mask(frame, EGO_COLOUR)
        assert 80 < ego.sum() < 400  # 4.3 x 1.7 m at 5.33 px/m (~200 px)
        rows, cols = np.nonzero(ego)
        px_per_m = w / 120.0  # 60 m from the junction centre to each edge
        assert cols.mean() == pytest.approx(w / 2 + (x - cx0) * px_per_m, abs=2.0)
        assert rows.mean() == pytest.approx(h / 2 - (y - cy0) * px_per_m, abs=2.0)
        assert _mask(frame, TARGET_COLOUR).sum() > 150  # at least one target in view
    assert not np.array_equal(frames[0], frames[-1])
    goal = np.abs(frames[0].astype(int) - (0.45 * _rgb("#2ca02c") + 0.55 * _rgb("#4a4a4a"))).max(axis=-1) <= 6
    assert goal.sum() > 1000  # the goal region (20 m x 3.5 m) over the road


def test_frame_before_reset_shows_only_the_road(rendered):
    frame = rendered["before_reset"]
    assert frame.shape == (640, 640, 3) and frame.std() > 20
    assert not _mask(frame, EGO_COLOUR).any() and not _mask(frame, TARGET_COLOUR).any()


def test_gymnasium_checks_the_render_mode(small_set):
    from gymnasium.utils.env_checker import check_env

    with pytest.raises(ValueError, match="render_mode"):
        JunctionEnv(small_set, render_mode="human")
    assert JunctionEnv.metadata == {"render_modes": ["rgb_array"], "render_fps": 10}
    env = JunctionEnv(small_set, render_mode="rgb_array")  # made directly: no spec, no second env
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # unbounded Box observation, "no spec" notices
            check_env(env)
    finally:
        env.close()


def test_episode_frames_show_observed_future_states(rendered):
    ep = load_episode(rendered["episode"])
    assert ep.outcome == "unfinished" and ep.steps == STEPS and not ep.dropped.any()
    with_future = list(episode_frames(ep))
    without = list(episode_frames(ep, show_future=False))
    assert len(with_future) == len(without) == STEPS + 1
    # the recorded frames are the live env's frames (the text line differs only at the last row)
    np.testing.assert_array_equal(with_future[5], rendered["frames"][5])
    assert all(not np.array_equal(a, b) for a, b in zip(with_future, without, strict=True))


def test_gif_of_an_episode(rendered, tmp_path, monkeypatch):
    from PIL import Image

    ep = load_episode(rendered["episode"])
    gif = write_video(ep, tmp_path / "ep.gif", size=(320, 240))
    with Image.open(gif) as im:
        assert im.size == (320, 240) and im.n_frames == STEPS + 1
        assert im.info["duration"] == 100  # 10 fps: the step length
    assert not list(tmp_path.glob(".*"))  # no partial file left
    with pytest.raises(ReplayError, match=r"\.gif or \.mp4"):
        write_video(ep, tmp_path / "ep.avi")
    import env.playback.outputs as outputs

    monkeypatch.setattr(outputs.shutil, "which", lambda name: None)
    with pytest.raises(ReplayError, match="ffmpeg"):
        write_video(ep, tmp_path / "ep.mp4")


def test_renderer_refuses_too_many_targets(rendered):
    r = FrameRenderer(rendered["set"], 64, 64, max_targets=1)
    with pytest.raises(ValueError, match="at most 1"):
        r.draw(targets=np.zeros((2, 4)), present=np.ones(2, bool), sizes=np.ones((2, 2)))
    r.close()


@pytest.mark.skipif(__import__("shutil").which("ffmpeg") is None, reason="ffmpeg not installed (mp4 is optional)")
def test_mp4_of_an_episode(rendered, tmp_path):
    ep = load_episode(rendered["episode"])
    mp4 = write_video(ep, tmp_path / "ep.mp4", size=(160, 120))
    head = mp4.read_bytes()[:12]
    assert head[4:8] == b"ftyp" and mp4.stat().st_size > 1000
