"""Episode recording: what EpisodeRecorder writes equals what the env saw, files are written
atomically and one per episode, and load_episode refuses truncated, corrupt or foreign files.

libsumo runs one simulation per process: every env made here is closed before the test ends.
"""

from __future__ import annotations

import json
import os
import struct
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from env.adapters.junction_env import JunctionEnv
from env.adapters.registration import register_envs
from env.physics.dynamics import VEHICLE1, center_pose
from env.playback.recording import (
    FIELDS,
    FORMAT,
    REWARD_TERMS,
    VERSION,
    EpisodeFormatError,
    EpisodeRecorder,
    load_episode,
)

register_envs()

SCENARIO = "fw-00003"


@pytest.fixture(scope="module")
def small_set(tmp_path_factory) -> Path:
    """20 four-way scenarios (seed 0)."""
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return generate_set(default_settings("four-way", count=20), tmp_path_factory.mktemp("rec") / "set")


def scripted(k: int) -> np.ndarray:
    """Accelerate while weaving a little: ends off the road after ~70 steps."""
    return np.array([0.3 * np.sin(k / 6.0), 0.6], dtype=np.float32)


@pytest.fixture(scope="module")
def recorded(small_set, tmp_path_factory):
    """One scripted episode through EpisodeRecorder, and what the env showed at every row."""
    out = tmp_path_factory.mktemp("episodes")
    env = JunctionEnv(small_set, split=None, curriculum="c1")
    seen = {"ego": [], "targets": [], "present": [], "terms": [], "actions": [], "rewards": []}

    def snap():
        states, present = env.target_window()
        seen["ego"].append(env.ego_state)
        seen["targets"].append(states[0].copy())
        seen["present"].append(present[0].copy())
        return states, present

    try:
        rec = EpisodeRecorder(env, out)
        rec.reset(options={"scenario": SCENARIO})
        snap()
        for k in range(200):
            a = scripted(k)
            _, reward, terminated, truncated, info = rec.step(a)
            seen["actions"].append(a)
            seen["rewards"].append(reward)
            seen["terms"].append([info[t] for t in REWARD_TERMS])
            last_window = snap()
            if terminated or truncated:
                break
        seen["info"], seen["window"], seen["sizes"] = info, last_window, env.target_sizes().T
        assert rec.paths and len(rec.paths) == 1, "one file per finished episode"
    finally:
        env.close()
    return rec.last_path, seen


def test_episode_holds_what_the_env_saw(recorded, small_set):
    path, seen = recorded
    ep = load_episode(path)
    t = len(seen["actions"])
    assert ep.steps == t == len(ep.time) - 1 and t > 20
    assert ep.scenario == SCENARIO and ep.outcome == seen["info"]["outcome"]
    np.testing.assert_array_equal(ep.ego_state, np.array(seen["ego"]))
    np.testing.assert_array_equal(ep.ego_pose, np.stack(center_pose(np.array(seen["ego"]), VEHICLE1), axis=-1))
    n = len(ep.target_ids)
    assert n == 3 and list(ep.target_ids) == ["t0", "t1", "t2"]
    np.testing.assert_array_equal(ep.target_state, np.array(seen["targets"])[:, :n])
    np.testing.assert_array_equal(ep.target_present, np.array(seen["present"])[:, :n])
    np.testing.assert_array_equal(ep.target_length, seen["sizes"][0][:n])
    np.testing.assert_array_equal(ep.target_width, seen["sizes"][1][:n])
    np.testing.assert_array_equal(ep.action, np.array(seen["actions"], dtype=np.float64))
    np.testing.assert_array_equal(ep.reward, seen["rewards"])
    np.testing.assert_array_equal(ep.reward_terms, seen["terms"])
    np.testing.assert_allclose(ep.reward, ep.reward_terms.sum(axis=1), atol=1e-9)
    assert ep.term("terminal")[-1] == -1000.0 and not ep.term("terminal")[:-1].any()
    states, present = seen["window"]
    np.testing.assert_array_equal(ep.lookahead_state, states[1:, :n])
    np.testing.assert_array_equal(ep.lookahead_present, present[1:, :n])
    future, future_present = ep.future(t - 2)  # rows t-1, t, then the look-ahead
    np.testing.assert_array_equal(future[:2], ep.target_state[t - 1 :])
    np.testing.assert_array_equal(future[2:], states[1:3, :n])
    assert future_present.shape == (4, n)
    assert not ep.dropped.any()  # curriculum 1, phase 0: every future state observed
    np.testing.assert_allclose(ep.time, np.arange(t + 1) * 0.1, atol=1e-12)

    h = ep.header
    assert (h["format"], h["version"]) == (FORMAT, VERSION)
    assert Path(h["scenarios_dir"]) == Path(small_set).resolve()
    assert h["step_length"] == 0.1 and h["lookahead"] == 4 and h["steps"] == t
    assert h["ego"]["length"] == VEHICLE1.length and h["ego"]["width"] == VEHICLE1.width
    assert set(h["fields"]) == set(FIELDS) and all(f["doc"] for f in h["fields"].values())
    assert h["reward_terms"] == list(REWARD_TERMS)


def test_files_are_written_atomically_one_per_episode(small_set, tmp_path, monkeypatch):
    env = gym.make("junction/FourWay-v0", scenarios=small_set, split=None)
    try:
        rec = EpisodeRecorder(env, tmp_path / "eps")
        rec.reset(options={"scenario": SCENARIO})
        rec.reset(options={"scenario": SCENARIO})  # no step: nothing to save
        assert rec.paths == []
        for k in range(5):
            rec.step(scripted(k))
        rec.reset(options={"scenario": SCENARIO})  # cut after 5 steps: saved as unfinished
        assert [p.name for p in rec.paths] == [f"{SCENARIO}-000.npz"]
        ep = load_episode(rec.paths[0])
        assert ep.outcome == "unfinished" and ep.steps == 5

        rec.step(scripted(0))
        import env.playback.recording as recording

        def broken(*args, **kwargs):
            raise OSError("disk full")

        monkeypatch.setattr(recording.np, "savez_compressed", broken)
        with pytest.raises(OSError, match="disk full"):
            rec.close()
        monkeypatch.undo()
        rec.close()  # a second close is harmless
    finally:
        env.close()
    assert sorted(p.name for p in (tmp_path / "eps").iterdir()) == [f"{SCENARIO}-000.npz"], (
        "a failed write leaves neither a file nor a temporary behind"
    )
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "eps" / f"{SCENARIO}-000.npz").stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def _rewrite(src: Path, dst: Path, header_edit=None, drop: str | None = None, reshape: str | None = None) -> Path:
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(str(arrays["header"][()]))
    if header_edit:
        header_edit(header)
    arrays["header"] = np.array(json.dumps(header))
    if drop:
        del arrays[drop]
    if reshape:
        arrays[reshape] = arrays[reshape][:-1]
    with open(dst, "wb") as f:
        np.savez_compressed(f, **arrays)
    return dst


def test_load_refuses_truncated_corrupt_and_foreign_files(recorded, tmp_path):
    path, _ = recorded
    raw = path.read_bytes()
    cases = {}
    cases["truncated"] = tmp_path / "truncated.npz"
    cases["truncated"].write_bytes(raw[: len(raw) // 2])
    cases["corrupt"] = tmp_path / "corrupt.npz"
    with zipfile.ZipFile(path) as z:  # flip bytes inside the compressed data of one array
        info = z.getinfo("ego_state.npy")
    name_len, extra_len = struct.unpack("<HH", raw[info.header_offset + 26 : info.header_offset + 30])
    data0 = info.header_offset + 30 + name_len + extra_len
    # Whether flipped bytes make zlib fail ("invalid distance too far back") or decompress to
    # wrong bytes caught by the CRC depends on the bytes zlib wrote, which differ between zlib
    # builds: flip at 16 spread positions of the member so that every run meets both kinds.
    for k in range(16):
        start = data0 + (info.compress_size - 8) * k // 15
        bad = bytearray(raw)
        bad[start : start + 8] = bytes(b ^ 0xFF for b in bad[start : start + 8])
        cases[f"corrupt{k}"] = tmp_path / f"corrupt{k}.npz"
        cases[f"corrupt{k}"].write_bytes(bytes(bad))
    del cases["corrupt"]
    cases["not_a_zip"] = tmp_path / "text.npz"
    cases["not_a_zip"].write_text("hello")
    cases["empty"] = tmp_path / "empty.npz"
    cases["empty"].write_bytes(b"")
    cases["wrong_format"] = _rewrite(path, tmp_path / "fmt.npz", lambda h: h.update(format="other/thing"))
    cases["wrong_version"] = _rewrite(path, tmp_path / "ver.npz", lambda h: h.update(version=VERSION + 1))
    cases["missing_field"] = _rewrite(path, tmp_path / "missing.npz", drop="target_state")
    cases["wrong_shape"] = _rewrite(path, tmp_path / "shape.npz", reshape="ego_pose")
    cases["no_header"] = _rewrite(path, tmp_path / "nohdr.npz", drop="header")
    expect = {
        "wrong_format": "format",
        "wrong_version": "version",
        "missing_field": "target_state",
        "wrong_shape": "ego_pose",
        "no_header": "header",
        "truncated": "truncated or corrupt",
        "corrupt": "truncated or corrupt",
        "not_a_zip": "truncated or corrupt",
        "empty": "truncated or corrupt",
    }
    for name, p in cases.items():
        with pytest.raises(EpisodeFormatError) as err:
            load_episode(p)
        assert str(p) in str(err.value), name
        assert expect[name.rstrip("0123456789")] in str(err.value), (name, str(err.value))
    with pytest.raises(EpisodeFormatError, match="no such episode file"):
        load_episode(tmp_path / "absent.npz")
