"""``JunctionVectorEnv``'s batched infos equal what Gymnasium's own ``VectorEnv._add_info`` builds.

``JunctionVectorEnv.step`` batches the engine's per-env info dicts a key at a time (Gymnasium's loop, an env
and a key at a time, made ``gym.make_vec`` about half as fast as the SB3 adapter at 32 envs). The result must
be the same dict: the same keys in the same order, each array of the same dtype, shape and values, the same
``_key`` masks. Checked on real steps (real SUMO fills the bank) and on hand-made infos of every value kind.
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
        if isinstance(w, dict):
            _assert_same(g, w)
            continue
        assert (g.dtype, g.shape) == (w.dtype, w.shape), key
        if w.dtype == object:
            assert g.tolist() == w.tolist(), key
        else:
            np.testing.assert_array_equal(g, w, err_msg=key)


@pytest.mark.parametrize("curriculum", ["none", "c2"])
def test_real_steps_batch_as_gymnasium_does(fourway_set, curriculum):
    venv = gym.make_vec("junction/FourWay-v0", num_envs=8, vectorization_mode="vector_entry_point",
                        scenarios=fourway_set, curriculum=curriculum)  # fmt: skip
    seen = {"steps": 0, "ended": 0, "restarted": 0}
    batch = venv._batch_infos

    def checked(step_infos):  # every step's infos, through both
        got = batch(step_infos)
        _assert_same(got, _gymnasium(venv, step_infos))
        seen["steps"] += 1
        seen["ended"] += sum("outcome" in info for info in step_infos)
        seen["restarted"] += sum(list(info) == ["scenario"] for info in step_infos)
        return got

    venv._batch_infos = checked
    try:
        venv.reset(seed=3)
        venv.action_space.seed(3)
        for _ in range(200):
            venv.step(venv.action_space.sample())
        assert seen["steps"] == 200 and seen["ended"] >= 2 and seen["restarted"] >= 2
    finally:
        venv.close()


def test_every_value_kind_and_missing_keys(fourway_set):
    venv = gym.make_vec("junction/FourWay-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        scenarios=fourway_set)  # fmt: skip
    try:
        cases = [
            [
                {"a": 1.0, "b": np.zeros(2, np.float32)},
                {"a": 2.0, "b": np.ones(2, np.float32)},
                {"a": 3.0, "b": np.ones(2, np.float32)},
            ],
            [{"a": 1}, {"a": 2, "s": "x"}, {"a": 3, "t": True, "s": "y"}],  # ints; keys some envs lack
            [{"z": np.float32(1.5), "o": (1, 2)}, {"z": np.float32(2.5)}, {}],  # numpy scalars; a tuple; an empty info
            [{"p": np.array(1.0)}, {"p": np.array(2.0)}, {"p": np.array(3.0)}],  # 0-d arrays
            [{"k": 1.0}, {"m": 2.0}, {"k": 3.0, "m": 4.0}],  # the shortest info's key is missing elsewhere
            [{"d": {"x": 1.0}}, {"d": {"x": 2.0}}, {"e": 1}],  # nested dicts: Gymnasium's own path
            [{"a": True}, {"a": 2.5}, {"a": False}],  # the first value decides the dtype
        ]
        for env_infos in cases:
            _assert_same(venv._batch_infos(env_infos), _gymnasium(venv, env_infos))
    finally:
        venv.close()
