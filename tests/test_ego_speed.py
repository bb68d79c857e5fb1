"""The ego's start speed: at rest in the four-way set, moving in the T-junction set (the paper's
ZAM_Tjunction egos are "initialized at different positions with different velocities"). Real
netconvert and libsumo."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from env.task.observation import LAYOUT
from generate.sampling import T_EGO_SPEED, default_settings
from generate.scenario import load_scenario_set, scenario_set_hash
from generate.writer import generate_set
from sumo_net.errors import UsageError


@pytest.fixture(scope="module")
def at_rest_tset(tmp_path_factory: pytest.TempPathFactory, tjunction_set: Path) -> Path:
    """The T-junction set of ``tjunction_set`` (same count and seed) with the egos at rest."""
    count = load_scenario_set(tjunction_set).settings["count"]
    out = tmp_path_factory.mktemp("t-at-rest") / "t-junction"
    return generate_set(default_settings("t-junction", count=count, seed=0, ego_speed=(0.0, 0.0)), out)


def test_only_the_t_junction_ego_speed_differs_from_an_at_rest_set(tjunction_set, at_rest_tset):
    moving, rest = load_scenario_set(tjunction_set).scenarios, load_scenario_set(at_rest_tset).scenarios
    lo, hi = T_EGO_SPEED
    assert all(lo <= s.ego.speed <= hi for s in moving)
    assert np.ptp([s.ego.speed for s in moving]) > 0.5 * (hi - lo)  # spread over the range, not one value
    assert all(s.ego.speed == 0.0 for s in rest)
    for m, r in zip(moving, rest, strict=True):  # the speed has its own stream: the rest is the same
        assert (m.id, m.split, m.ego.lane, m.ego.s) == (r.id, r.split, r.ego.lane, r.ego.s)
        assert (m.goal, m.targets) == (r.goal, r.targets)
    # sets made before the setting existed (the four-way, at rest) keep their manifest, so their hash
    assert "ego_speed" not in default_settings("four-way").to_dict()
    assert "ego_speed" not in load_scenario_set(at_rest_tset).settings
    assert scenario_set_hash(tjunction_set) != scenario_set_hash(at_rest_tset)


def test_the_episode_starts_at_the_scenario_ego_speed(tjunction_set, closing):
    from env.adapters.junction_env import JunctionEnv

    env = closing(JunctionEnv(tjunction_set, split=None))
    for sc in load_scenario_set(tjunction_set).scenarios[:3]:
        obs, _ = env.reset(options={"scenario": sc.id, "any_split": True})
        assert obs[LAYOUT.slices["ego"]][0] == pytest.approx(sc.ego.speed, abs=1e-5)
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))  # zero action: it rolls on at that speed
        assert obs[LAYOUT.slices["ego"]][0] == pytest.approx(sc.ego.speed, abs=1e-4)


def test_reproduce_refuses_a_default_set_from_other_settings(at_rest_tset, tmp_path):
    """``junction reproduce`` trains on scenarios/LAYOUT; one an older release generated there (egos
    at rest) is refused with what differs, instead of training on it."""
    from train.reproduce import resolve_sets

    root = tmp_path / "scenarios"
    root.mkdir()
    (root / "t-junction").symlink_to(at_rest_tset, target_is_directory=True)
    args = argparse.Namespace(scenarios=[], scenarios_root=root)
    with pytest.raises(UsageError, match=r"than the paper's t-junction defaults \(differs in count, ego_speed\)"):
        resolve_sets(args, ["t-junction"])
    given = argparse.Namespace(scenarios=[f"t-junction={at_rest_tset}"], scenarios_root=root)
    assert resolve_sets(given, ["t-junction"])["t-junction"][0] == at_rest_tset.resolve()  # named: used as is


def test_junction_train_refuses_a_default_set_from_other_settings(at_rest_tset, tmp_path, monkeypatch):
    from train.run import default_scenarios

    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "t-junction").symlink_to(at_rest_tset, target_is_directory=True)
    with pytest.raises(UsageError, match=r"differs in count, ego_speed\).*--scenarios DIR"):
        default_scenarios("t-junction")


@pytest.mark.parametrize(
    ("speed", "msg"), [((0.0, float("inf")), "finite interval"), ((5.0, 50.0), "above the ego's top speed")]
)
def test_an_ego_speed_out_of_range_is_refused_by_name(speed, msg):
    with pytest.raises(ValueError, match=f"ego_speed.*{msg}|{msg}.*ego_speed|ego_speed 50.0 m/s is {msg}"):
        default_settings("t-junction", ego_speed=speed)
    assert default_settings("t-junction", ego_speed=[5, 10]).to_dict()["ego_speed"] == (5.0, 10.0)
