"""Our collision outcomes against CommonRoad's drivability checker, on recorded ZAM episodes.

The judge is ``commonroad_dc.pycrcc.RectOBB.collide`` (commonroad-drivability-checker 2025.4.0, the
compiled collision library CommonRoad-RL checks collisions with; installed by ``.ci/run``). For each
recorded row, the ego's VEHICLE1 rectangle about its centre and every present target's rectangle go
to the checker; an episode agrees when it was recorded as a collision exactly when the checker sees
an overlap, at the episode's last row (the env ends an episode at its first contact). The episodes:
four drivers (TTC, random actions, full brake, full throttle) on the three fixtures, and on the 167
test scenarios of the whole set where ``../shared`` has it. The 500-plus-episode measurement with
commonroad-io's own shapes as a second route: ``experiments/drivability_check.py`` (docs/commonroad.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from env.physics.dynamics import VEHICLE1
from env.playback.recording import EpisodeRecorder, load_episode
from generate.commonroad import import_set
from tests.test_commonroad import FILES

pycrcc = pytest.importorskip("commonroad_dc.pycrcc", reason="commonroad-drivability-checker is not installed")


def checker_first_overlap(ep) -> int | None:
    """The first recorded row where the checker sees the ego overlap a target, or None."""
    length, width = VEHICLE1.length, VEHICLE1.width
    for k in range(ep.steps + 1):
        cx, cy, yaw = (float(v) for v in ep.ego_pose[k])
        ego = pycrcc.RectOBB(length / 2, width / 2, yaw, cx, cy)
        for j in np.flatnonzero(ep.target_present[k]):
            x, y, _, h = (float(v) for v in ep.target_state[k, j])
            box = pycrcc.RectOBB(float(ep.target_length[j]) / 2, float(ep.target_width[j]) / 2, h, x, y)
            if ego.collide(box):
                return k
    return None


def record(root: Path, out: Path, ids: list[str]) -> list[Path]:
    """Record every scenario of ``ids`` under four drivers; the episode files."""
    from env.adapters.junction_env import JunctionEnv
    from train.ttc import TTCPolicy, ttc_config

    env = JunctionEnv(root, split=None)
    rng = np.random.default_rng(0)
    ttc = TTCPolicy(ttc_config(env.scenario_set.layout.kind), waypoint_offsets=env.config.waypoint_offsets)
    drivers = {
        "ttc": lambda obs: ttc.predict(obs[None])[0][0],
        "random": lambda obs: rng.uniform(-1, 1, 2).astype(np.float32),
        "brake": lambda obs: np.array([-1.0, 0.0], dtype=np.float32),
        "throttle": lambda obs: np.array([1.0, 0.0], dtype=np.float32),
    }
    paths = []
    for name, drive in drivers.items():
        rec = EpisodeRecorder(env, out / name)
        for sid in ids:
            obs, _ = rec.reset(options={"scenario": sid, "any_split": True})
            done = False
            while not done:
                obs, _, terminated, truncated, _ = rec.step(drive(obs))
                done = terminated or truncated
        paths += rec.paths
    env.close()
    return paths


def disagreements(paths: list[Path]) -> tuple[list[str], dict[str, int]]:
    bad, outcomes = [], {}
    for p in paths:
        ep = load_episode(p)
        outcomes[ep.outcome] = outcomes.get(ep.outcome, 0) + 1
        first = checker_first_overlap(ep)
        if (ep.outcome == "collision") != (first is not None) or (first is not None and first != ep.steps):
            bad.append(f"{p.parent.name}/{ep.scenario}: {ep.outcome} at row {ep.steps}, checker overlap at {first}")
    return bad, outcomes


def test_fixture_collisions_agree_with_the_checker(tmp_path):
    root = import_set(FILES, tmp_path / "set", n_train=2, seed=0)
    paths = record(root, tmp_path / "episodes", [p.stem for p in FILES])
    bad, outcomes = disagreements(paths)
    assert len(paths) == 12 and bad == []
    assert outcomes.get("collision", 0) >= 2 and sum(outcomes.values()) - outcomes["collision"] >= 2


@pytest.mark.slow
def test_test_split_collisions_agree_with_the_checker(zam_whole_set, tmp_path):
    whole_set = zam_whole_set
    from generate.scenario import load_scenario_set

    ids = [s.id for s in load_scenario_set(whole_set).split("test")]
    paths = record(whole_set, tmp_path / "episodes", ids)
    bad, outcomes = disagreements(paths)
    assert len(paths) == 4 * 167
    assert bad == [], bad[:10]
    assert outcomes["collision"] >= 20 and len(paths) - outcomes["collision"] >= 20  # both kinds, many of each
