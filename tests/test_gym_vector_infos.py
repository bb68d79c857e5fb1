"""``JunctionVectorEnv``'s vector infos equal what Gymnasium's own ``VectorEnv._add_info`` builds.

``JunctionVectorEnv.step`` builds its info dict straight from the engine's arrays (per-env dicts, batched by
Gymnasium's loop an env and a key at a time, made ``gym.make_vec`` about half as fast as the SB3 adapter at 32
envs). The result must be the dict Gymnasium builds from the per-env infos (``Engine.info_dicts``, a restarted
env's replaced by its reset's): the same keys in the same order, each array of the same dtype, shape and values,
the same ``_key`` masks. Checked on real steps (real SUMO fills the bank) with episodes ending and restarting.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from env.adapters.registration import register_envs

register_envs()


def _gymnasium(venv, env_infos: list[dict]) -> dict:
    out: dict = {}
    for e, info in enumerate(env_infos):
        out = venv._add_info(out, info, e)
    return out


def _assert_same(got: dict, want: dict) -> None:
    assert list(got) == list(want)
    for key, w in want.items():
        g = got[key]
        assert (g.dtype, g.shape) == (w.dtype, w.shape), key
        if w.dtype == object:
            assert g.tolist() == w.tolist(), key
        else:
            np.testing.assert_array_equal(g, w, err_msg=key)


@pytest.mark.parametrize("curriculum", ["none", "c2"])
def test_real_steps_batch_as_gymnasium_does(fourway_set, curriculum):
    venv = gym.make_vec("junction/FourWay-v0", num_envs=8, vectorization_mode="vector_entry_point",
                        scenarios=fourway_set, curriculum=curriculum)  # fmt: skip
    seen = {"steps": 0, "ended": 0, "restarted": 0, "first_restarted": 0}
    build = venv._vector_info

    def checked(step_info, restarted):  # every step's infos, both ways
        got = build(step_info, restarted)
        env_infos = venv.engine.info_dicts(step_info)
        for e in np.flatnonzero(restarted).tolist():
            env_infos[e] = {"scenario": venv.engine.scenario_of(e).id}
        _assert_same(got, _gymnasium(venv, env_infos))
        seen["steps"] += 1
        seen["ended"] += sum("outcome" in info for info in env_infos)
        seen["restarted"] += int(restarted.sum())
        seen["first_restarted"] += bool(restarted[0])
        return got

    venv._vector_info = checked
    try:
        venv.reset(seed=3)
        venv.action_space.seed(3)
        for _ in range(300):
            venv.step(venv.action_space.sample())
        assert seen["steps"] == 300 and seen["ended"] >= 2 and seen["restarted"] >= 2
        assert seen["first_restarted"] >= 1  # a step whose key order starts with the reset's "scenario"
    finally:
        venv.close()


def test_every_env_restarting_gives_only_the_reset_info(fourway_set):
    venv = gym.make_vec("junction/FourWay-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        scenarios=fourway_set)  # fmt: skip
    try:
        venv.reset(seed=0)
        _, _, _, _, info = venv.step(np.zeros((3, 2), np.float32))
        restarted = np.ones(3, dtype=bool)
        step_info = venv.engine.step(np.zeros((3, 2)))[3]
        got = venv._vector_info(step_info, restarted)
        want = _gymnasium(venv, [{"scenario": venv.engine.scenario_of(e).id} for e in range(3)])
        _assert_same(got, want)
        assert list(got) == ["scenario", "_scenario"] and "advance_long" in info
    finally:
        venv.close()
