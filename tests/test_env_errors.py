"""Errors of the Gymnasium env that name their cause: bad actions, missing or corrupt scenario
files, unreachable goals, layout mismatches (real SUMO, libsumo; every env closed at teardown)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from env.adapters.junction_env import JunctionEnv
from env.adapters.registration import register_envs
from env.task.config import EnvConfig
from generate.scenario import ScenarioError, load_scenario_set

register_envs()

ZERO = np.zeros(2, dtype=np.float32)


def act(steer: float, accel: float, *extra: float) -> np.ndarray:
    return np.array([steer, accel, *extra], dtype=np.float32)


# ---------------------------------------------------------------- errors


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 0.5]])
def test_non_finite_action_is_refused_showing_it(fw_env, bad):
    fw_env.reset(seed=0)
    with pytest.raises(ValueError, match=r"NaN or infinite") as err:
        fw_env.step(np.array(bad, dtype=np.float32))
    assert ("nan" if np.isnan(bad).any() else "inf") in str(err.value)
    assert "array(" in str(err.value)
    obs, *_ = fw_env.step(ZERO)  # the episode goes on
    assert np.isfinite(obs).all()


@pytest.mark.parametrize("bad", [[0.0], [0.0, 0.0, 0.0], [], [[0.0, 0.0]], [[0.0], [0.0]]])
def test_wrong_action_shape_is_refused(fw_env, bad):
    """(1, 2) and (2, 1) hold two values but are not what the action space holds: refused too."""
    fw_env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have 2 values \(shape \(2,\)\), got shape .*: array\("):
        fw_env.step(np.array(bad, dtype=np.float32))


@pytest.mark.parametrize(
    "bad",
    [np.array([0.1 + 1j, 0.0]), np.array([True, False]), np.array(["0", "0"]), np.array([0.0, None], dtype=object)],
)
def test_non_real_action_is_refused(fw_env, bad):
    fw_env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"action must hold real numbers \(float or int\), got dtype {bad.dtype}"):
        fw_env.step(bad)
    obs, *_ = fw_env.step([0, 0])  # a list of ints is a real array of shape (2,): accepted
    assert np.isfinite(obs).all()


def test_step_on_a_closed_env_is_refused(fourway_set, closing):
    env = closing(JunctionEnv(fourway_set, split=None))
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match="closed env"):
        env.step(ZERO)
    env.reset(seed=0)  # reset starts SUMO again
    obs, *_ = env.step(ZERO)
    assert np.isfinite(obs).all()


def test_reset_to_a_scenario_of_another_split_is_refused(fourway_set, closing):
    env = closing(JunctionEnv(fourway_set, split="train"))
    test_id = next(s.id for s in env.scenario_set.scenarios if s.split == "test")
    with pytest.raises(
        ScenarioError,
        match=rf"scenario '{test_id}' is in split 'test', this env draws from split "
        r"'train'; pass .*any_split",
    ) as err:
        env.reset(options={"scenario": test_id})
    assert str(fourway_set / "manifest.json") in str(err.value)
    _, info = env.reset(options={"scenario": test_id, "any_split": True})
    assert info == {"scenario": test_id}


def test_step_before_reset_is_refused(fw_env):
    with pytest.raises(RuntimeError, match="reset"):
        fw_env.step(ZERO)


def test_out_of_range_action_is_clipped(fw_env):
    fw_env.reset(options={"scenario": fw_env.scenario_set.scenarios[0].id})
    a, *_ = fw_env.step(act(0.0, 0.5))
    fw_env.reset(options={"scenario": fw_env.scenario_set.scenarios[0].id})
    b, *_ = fw_env.step(act(0.0, 0.5))
    fw_env.reset(options={"scenario": fw_env.scenario_set.scenarios[0].id})
    c, *_ = fw_env.step(act(-5.0, 0.5))
    fw_env.reset(options={"scenario": fw_env.scenario_set.scenarios[0].id})
    d, *_ = fw_env.step(act(-1.0, 0.5))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(c, d)


def test_missing_scenario_dir_names_the_manifest(tmp_path):
    missing = tmp_path / "no-such-set"
    with pytest.raises(ScenarioError, match="not a scenario set") as err:
        JunctionEnv(missing)
    assert str(missing / "manifest.json") in str(err.value)
    with pytest.raises(ScenarioError, match="not a scenario set"):
        gym.make("junction/FourWay-v0", scenarios=missing)


@pytest.fixture
def set_copy(fourway_set, tmp_path) -> Path:
    dest = tmp_path / "copy"
    shutil.copytree(fourway_set, dest)
    return dest


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('{"schema": ', "malformed JSON"),
        ('{"schema": "something-else", "version": 1}', "field 'schema' must be"),
        ("[1, 2]", "field 'schema' must be"),
    ],
)
def test_corrupt_manifest_names_the_file(set_copy, text, match):
    (set_copy / "manifest.json").write_text(text)
    with pytest.raises(ScenarioError, match=match) as err:
        JunctionEnv(set_copy)
    assert str(set_copy / "manifest.json") in str(err.value)


def test_manifest_entry_errors_name_the_file_and_field(set_copy):
    mpath = set_copy / "manifest.json"
    data = json.loads(mpath.read_text())
    del data["scenarios"][4]["ego"]
    mpath.write_text(json.dumps(data))
    with pytest.raises(ScenarioError, match=r"scenarios\[4\]: missing or unknown field") as err:
        JunctionEnv(set_copy)
    assert str(mpath) in str(err.value)


def test_missing_routes_file_names_it(set_copy):
    sset = load_scenario_set(set_copy)
    routes = set_copy / sset.scenarios[3].routes_file
    routes.unlink()
    with pytest.raises(ScenarioError, match="routes file missing") as err:
        JunctionEnv(set_copy)
    assert str(routes) in str(err.value)


def _unreachable_goal(set_copy: Path, index: int = 3) -> str:
    """Point scenario ``index``'s goal at S_out_0: the ego's own arm, reachable only by a U-turn
    (which the nets disable). The lane exists, so the set still loads."""
    mpath = set_copy / "manifest.json"
    data = json.loads(mpath.read_text())
    assert data["scenarios"][index]["ego"]["lane"] == "S_in_0"
    data["scenarios"][index]["goal"]["lane"] = "S_out_0"
    mpath.write_text(json.dumps(data))
    return data["scenarios"][index]["id"]


def test_unreachable_goal_lane_is_an_error_naming_the_scenario(set_copy, closing):
    sid = _unreachable_goal(set_copy)
    env = closing(JunctionEnv(set_copy, split=None))
    with pytest.raises(ScenarioError, match="goal lane unreachable") as err:
        env.reset(options={"scenario": sid})
    msg = str(err.value)
    assert "'S_in_0'" in msg and "'S_out_0'" in msg and sid in msg and str(set_copy) in msg
    assert not env.started  # failed before the episode started
    obs, _ = env.reset(options={"scenario": env.scenario_set.scenarios[0].id})  # the others still work
    assert obs.shape == (129,)


def test_unreachable_goal_error_names_the_manifest(set_copy, closing):
    sid = _unreachable_goal(set_copy)
    env = closing(JunctionEnv(set_copy, split=None))
    with pytest.raises(ScenarioError) as err:
        env.reset(options={"scenario": sid})
    assert "manifest.json" in str(err.value)


def test_unknown_scenario_id(fw_env):
    with pytest.raises(ScenarioError, match="no scenario 'fw-99999'"):
        fw_env.reset(options={"scenario": "fw-99999"})


@pytest.mark.parametrize(
    ("env_id", "set_name", "holds", "is_"),
    [
        ("junction/FourWay-v0", "tjunction_set", "t-junction", "four-way"),
        ("junction/TJunction-v0", "fourway_set", "four-way", "t-junction"),
    ],
)
def test_layout_mismatch_is_refused(request, env_id, set_name, holds, is_):
    set_dir = request.getfixturevalue(set_name)
    with pytest.raises(ScenarioError, match=f"holds {holds} scenarios, this env is {is_}") as err:
        gym.make(env_id, scenarios=set_dir)
    assert str(set_dir) in str(err.value)


def test_bad_split_and_config(fourway_set):
    with pytest.raises(ScenarioError, match="unknown split 'validation'"):
        JunctionEnv(fourway_set, split="validation")
    with pytest.raises(ValueError, match="unknown curriculum"):
        JunctionEnv(fourway_set, curriculum="c9")
    with pytest.raises(ValueError, match="lookahead=4"):
        EnvConfig(lookahead=3)
    with pytest.raises(ValueError, match="waypoint_offsets"):
        EnvConfig(waypoint_offsets=(1.0, 2.0))
