"""Reactive traffic on real SUMO (libsumo): the ego is a SUMO vehicle and the targets answer it.

Hand-made four-way scenarios (the fixture set's net, east-west the major road) put the ego where a
replayed target would hit it; the fixture sets check that an ego out of every target's way changes
nothing, on one net and on a tiled one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from reactive_helpers import scenario, target, write_set

from env.adapters.junction_env import JunctionEnv
from env.adapters.vector import BatchedJunctionVecEnv
from env.task.config import EnvConfig
from generate.scenario import Ego

REACTIVE, REPLAY = EnvConfig(traffic="reactive"), EnvConfig()
STILL = np.zeros(2, dtype=np.float32)  # no steering, no acceleration: an ego at rest stays at rest


@pytest.fixture(scope="module")
def crafted(tmp_path_factory, fourway_set: Path) -> Path:
    scenarios = [
        # the ego stands in the major road's lane, 50 m ahead of a target doing 8 m/s
        scenario(
            "stand", Ego("E_in_0", 70.0, 0.0), "W_out_0", "straight", [target("t0", ("E_in", "W_out"), 20.0, 8.0)]
        ),
        # the ego crosses on the major road at 8 m/s; a minor-road target would reach the junction with it
        scenario(
            "cross", Ego("W_in_0", 50.0, 8.0), "E_out_0", "straight", [target("t0", ("N_in", "S_out"), 50.0, 8.0)]
        ),
    ]
    return write_set(fourway_set, tmp_path_factory.mktemp("reactive") / "set", scenarios)


def drive(env: JunctionEnv, sid: str, steps: int, action=STILL) -> tuple[str | None, list[np.ndarray]]:
    """Outcome (None if still running after ``steps``) and the target window's current states per step."""
    env.reset(options={"scenario": sid})
    frames = []
    for _ in range(steps):
        _, _, terminated, _, info = env.step(action)
        frames.append(env.target_window()[0][0])
        if terminated:
            return info["outcome"], frames
    return None, frames


def test_target_stops_behind_a_standing_ego(crafted: Path):
    env = JunctionEnv(crafted, split=None, config=REPLAY)
    try:
        outcome, _ = drive(env, "stand", 150)
    finally:
        env.close()
    assert outcome == "collision"  # blind to the ego, the replayed target drives into it
    env = JunctionEnv(crafted, split=None, config=REACTIVE)
    try:
        outcome, frames = drive(env, "stand", 150)
        ego_x = env.ego_state[0] + env._engine.core.params.b * np.cos(env.ego_state[4])
    finally:
        env.close()
    assert outcome is None  # no collision in 15 s
    x, _, v, _ = frames[-1][0]
    gap = x - ego_x - 0.5 * 4.5 - 0.5 * 4.298  # the target drives west: its front is at the smaller x
    assert v < 0.05 and 2.0 < gap < 3.0, (v, gap)  # stopped behind the ego, about SUMO's minGap (2.5 m) away


def test_minor_road_target_yields_to_the_ego_with_right_of_way(crafted: Path):
    env = JunctionEnv(crafted, split=None, config=REPLAY)
    try:
        outcome, frames = drive(env, "cross", 150)
    finally:
        env.close()
    assert outcome == "collision"
    assert min(f[0, 2] for f in frames) > 5.0  # it never slowed much
    env = JunctionEnv(crafted, split=None, config=REACTIVE)
    try:
        outcome, frames = drive(env, "cross", 150)
    finally:
        env.close()
    assert outcome == "goal"  # the ego crossed at 8 m/s and left the junction untouched
    assert min(f[0, 2] for f in frames) < 1.0  # the minor-road target waited for it


def test_an_ego_out_of_every_targets_way_changes_nothing(fourway_set: Path):
    """The four-way ego stands still on its own arm, where no target drives: each target frame equals
    the replay's bit for bit (the future states differ: a prediction)."""
    ids = [f"fw-{i:05d}" for i in range(8)]
    runs = {}
    for name, cfg in (("replay", REPLAY), ("reactive", REACTIVE)):
        env = JunctionEnv(fourway_set, split=None, config=cfg)
        try:
            runs[name] = [drive(env, sid, 120) for sid in ids]
        finally:
            env.close()
    for sid, (o1, f1), (o2, f2) in zip(ids, runs["replay"], runs["reactive"], strict=True):
        assert o1 == o2, sid
        np.testing.assert_array_equal(np.array(f1), np.array(f2), err_msg=sid)


def test_tiles_reset_on_their_own_and_match_the_replay(fourway_set: Path):
    """Three envs on a 3-tile net, every episode reset on its own by SB3-style autoreset: with still egos
    each tile's targets follow the replay's frames (to rounding: the tiles are translated copies)."""
    venv = BatchedJunctionVecEnv(fourway_set, n_envs=3, config=EnvConfig(traffic="reactive", time_out=5.0))
    try:
        venv.seed(0)
        venv.reset()
        bank, eng = venv.bank, venv.engine
        done_any = False
        for _ in range(120):  # time-outs at 50 steps: each env begins two more episodes
            _, _, dones, _ = venv.step(np.zeros((3, 2), dtype=np.float32))
            done_any |= bool(dones.any())
            states, present = eng.windows()
            truth, truth_present = bank.windows(eng.scenario, eng.step_index)
            np.testing.assert_array_equal(present[:, 0], truth_present[:, 0])
            np.testing.assert_allclose(states[:, 0], truth[:, 0], atol=1e-6)
    finally:
        venv.close()
    assert done_any  # at least one env began a new episode on its tile meanwhile


def _rollout(root: Path, seed: int, steps: int = 80) -> np.ndarray:
    env = JunctionEnv(root, split="train", config=REACTIVE)
    rng = np.random.default_rng(seed)
    try:
        out = [env.reset(seed=seed)[0]]
        for _ in range(steps):
            obs, _, terminated, _, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            out.append(obs)
            if terminated:
                out.append(env.reset()[0])
        return np.array(out)
    finally:
        env.close()


def test_determinism(fourway_set: Path):
    a, b = _rollout(fourway_set, 3), _rollout(fourway_set, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _rollout(fourway_set, 4))


def test_reactive_config_errors(tmp_path: Path):
    with pytest.raises(ValueError, match="traffic must be one of replay, reactive"):
        EnvConfig(traffic="blind")
    from generate.commonroad import import_set

    files = sorted((Path(__file__).parent / "data" / "commonroad").glob("*.xml"))
    zam = import_set(files, tmp_path / "zam", n_train=2, seed=0)
    with pytest.raises(ValueError, match="replay-only"):
        JunctionEnv(zam, config=REACTIVE)


@pytest.mark.slow
def test_cli_train_and_eval_in_reactive_traffic(tmp_path: Path, fourway_set: Path):
    """``--set env.traffic=reactive`` trains on reactive traffic (stored in the run's config); ``junction eval``
    evaluates in the run's traffic, or the one its ``--set`` asks for, and its report says which."""
    from cli_helpers import junction

    from train.report_io import read_report

    tiny = ["--envs", "2", "--n-steps", "32", "--batch-size", "32", "--no-progress"]
    r = junction("train", "--scenarios", fourway_set, "--iterations", "1", "--out", tmp_path, "--name", "re", *tiny,
                 "--set", "env.traffic=reactive")  # fmt: skip
    assert r.returncode == 0, r.stderr
    run = tmp_path / "re"
    assert json.loads((run / "config.json").read_text())["env"]["traffic"] == "reactive"
    out = tmp_path / "eval.json"
    r = junction("eval", run, "--scenarios", fourway_set, "--limit", "2", "--out", out, "--set", "env.time_out=3")
    assert r.returncode != 0 and "only env.traffic=replay|reactive can be set" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    r = junction("eval", run, "--scenarios", fourway_set, "--limit", "2", "--out", out)
    assert r.returncode == 0, r.stderr
    assert read_report(out)["traffic"] == "reactive" and "reactive traffic" in r.stdout


def test_eval_traffic_setting(fourway_set: Path):
    from sumo_net.errors import UsageError
    from train.evaluate import eval_traffic, evaluate_chunk

    assert eval_traffic([]) is None
    assert eval_traffic(["env.traffic=reactive"]) == "reactive"
    for bad in (["env.traffic=blind"], ["env.time_out=3"], ["env.traffic"]):
        with pytest.raises(UsageError, match="eval --set"):
            eval_traffic(bad)
    ids = ["fw-00000", "fw-00001"]
    rows = evaluate_chunk("ttc", str(fourway_set), ids, traffic="reactive")
    assert [r["scenario"] for r in rows] == ids
    assert all(r["outcome"] in ("goal", "collision", "off_road", "dynamics", "time_out") for r in rows)
