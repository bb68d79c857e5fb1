"""The batched vector env against separate JunctionEnvs with live SUMO: bit for bit (real SUMO)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from env.adapters.junction_env import JunctionEnv
from env.adapters.vector import BatchedJunctionVecEnv


@pytest.mark.parametrize("curriculum", ["none", "c1", "c2"])
def test_batched_equals_separate_envs_bit_for_bit(fourway_set, curriculum):
    n_envs, steps, seed = 4, 400, 7
    vec = BatchedJunctionVecEnv(fourway_set, n_envs, curriculum=curriculum)
    if curriculum == "c1":
        vec.env_method("set_phase", 2)
    vec.seed(seed)
    rng = np.random.default_rng(0)
    actions = np.clip(rng.normal(scale=0.4, size=(steps, n_envs, vec.action_space.shape[0])), -1, 1).astype(np.float32)
    obs0 = vec.reset()
    trace = []
    for t in range(steps):
        obs, rew, done, infos = vec.step(actions[t])
        trace.append((obs.copy(), rew.copy(), done.copy(), infos))
    vec.close()
    episodes = 0
    for e in range(n_envs):
        env = JunctionEnv(fourway_set, split="train", curriculum=curriculum)
        if curriculum == "c1":
            env.set_phase(2)
        try:
            obs, _ = env.reset(seed=seed + e)
            np.testing.assert_array_equal(obs, obs0[e])
            for t in range(steps):
                obs, rew, term, trunc, info = env.step(actions[t, e])
                v_obs, v_rew, v_done, v_infos = trace[t]
                assert v_done[e] == term and not trunc
                assert np.float32(rew) == v_rew[e], (t, e)
                if term:
                    episodes += 1
                    assert v_infos[e]["outcome"] == info["outcome"]
                    assert v_infos[e]["scenario"] == info["scenario"]
                    np.testing.assert_array_equal(v_infos[e]["terminal_observation"], obs)
                    obs, _ = env.reset()
                np.testing.assert_array_equal(v_obs[e], obs, err_msg=f"step {t} env {e}")
        finally:
            env.close()
    assert episodes >= 4  # auto-resets were exercised


def test_vector_env_errors(fourway_set):
    vec = BatchedJunctionVecEnv(fourway_set, 2)
    vec.reset()
    with pytest.raises(ValueError, match="NaN"):
        vec.step(np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(AttributeError, match="'set_phase', 'set_weights' or 'set_mid_start'"):
        vec.env_method("render")
    with pytest.raises(TypeError):
        vec.env_method("set_phase", 1)  # curriculum "none" has no phases
    for bad in (np.zeros(4), np.zeros((1, 4)), np.zeros((4, 1)), np.zeros((2, 2, 1))):  # 4 values, but not (E, A)
        with pytest.raises(
            ValueError,
            match=r"actions must have 2 values for each of 2 envs \(shape \(2, 2\)\), got "
            rf"shape {re.escape(str(bad.shape))}",
        ):
            vec.step(bad)
    with pytest.raises(ValueError, match="real numbers"):
        vec.step(np.zeros((2, 2), dtype=complex))
    obs, *_ = vec.step(np.zeros((2, 2), dtype=np.int64))  # any real dtype of the right shape
    assert np.isfinite(obs).all()
    vec.close()
    vec.close()
    with pytest.raises(RuntimeError, match="closed"):
        vec.step(np.zeros((2, 2)))


def test_scenario_weights_steer_the_draws_and_infos_name_the_finished_episode(fourway_set):
    """``oversample_failures``' hook: ``env_method("set_weights", w)`` draws new episodes from the
    weighted scenarios only, and the terminal info names the scenario of the episode that ended."""
    vec = BatchedJunctionVecEnv(fourway_set, 4, split="train")
    pool = [sc.id for sc in vec.engine.pool]
    chosen = set(pool[:2])
    vec.env_method("set_weights", {sid: 1.0 for sid in chosen})
    vec.seed(3)
    vec.reset()
    started = [vec.engine.scenario_of(e).id for e in range(4)]
    assert set(started) <= chosen
    ended = []
    rng = np.random.default_rng(0)
    for _ in range(400):
        _, _, dones, infos = vec.step(rng.uniform(-1, 1, (4, 2)))
        for e in np.flatnonzero(dones):
            ended.append(infos[e]["scenario"])
            assert infos[e]["scenario"] == started[e]
            started[e] = vec.engine.scenario_of(e).id
    assert ended and set(ended) <= chosen
    with pytest.raises(ValueError, match="weights"):
        vec.env_method("set_weights", {pool[0]: float("nan")})
    vec.env_method("set_weights", None)
    assert vec.engine.pool_p is None
    vec.close()


def test_mid_route_starts_are_drawn_episodes_only_and_put_ego_and_targets_at_one_time(fourway_set):
    """``mid_start``: drawn episodes start part-way along the route, moving, with the ego clock and
    the targets' time advanced together; ``options["scenario"]`` resets and share 0 start as the paper."""
    vec = BatchedJunctionVecEnv(fourway_set, 8, split="train")
    vec.seed(5)
    vec.reset()
    assert (vec.engine.step_index == 0).all() and (vec.engine.core.x[:, 3] == 0).all()
    vec.env_method("set_mid_start", 0.9)
    vec.seed(5)
    vec.reset()
    eng = vec.engine
    moved = np.flatnonzero(eng.step_index > 0)
    assert len(moved) >= 4
    np.testing.assert_allclose(eng.core.t[moved], eng.step_index[moved] * eng.config.step_length)
    for e in moved:
        sc, road = eng.scenario_of(e), eng.road(int(eng.scenario[e]))
        s = float(eng.core.prev_s[e])
        assert sc.ego.s < s < road.goal_s[0] and 0 <= eng.core.x[e, 3] <= eng.MID_START_SPEED
    obs, *_ = vec.step(np.zeros((8, 2)))
    assert np.isfinite(obs).all()
    vec.set_options({"scenario": eng.pool[0].id})
    vec.reset()
    assert (eng.step_index == 0).all()
    with pytest.raises(ValueError, match="mid_start"):
        vec.env_method("set_mid_start", 1.0)
    vec.close()


def test_failure_sampler_weighs_failing_scenarios_up_and_keeps_a_uniform_share():
    """Pure unit test of train/prioritize.py (no SUMO)."""
    from train.prioritize import FailureSampler

    s = FailureSampler(["a", "b", "c", "d"], share=0.5)
    assert s.weights() == pytest.approx(dict.fromkeys("abcd", 0.25))  # nothing seen: all count as failed
    for sid in "abc":
        for _ in range(20):
            s.record(sid, True)
    w = s.weights()
    assert sum(w.values()) == pytest.approx(1.0)
    assert w["d"] == pytest.approx(0.5 / 4 + 0.5, abs=1e-5) and w["a"] == pytest.approx(0.125, abs=1e-5)
    s.record("unknown", False)  # another split's scenario: ignored
    with pytest.raises(ValueError, match="oversample_failures"):
        FailureSampler(["a"], share=1.0)


def test_failure_sampler_state_round_trips_and_a_foreign_one_is_refused():
    """Pure unit test of train/prioritize.py (no SUMO): what a checkpoint keeps of the sampler."""
    from train.prioritize import FailureSampler

    s = FailureSampler(["a", "b", "c"], share=0.5)
    s.record("a", True)
    s.record("b", True)
    s.record("b", True)
    state = json.loads(json.dumps(s.state()))  # it is plain JSON
    t = FailureSampler(["a", "b", "c"], share=0.5)
    t.load_state(state, "ck/state.json")
    assert t.weights() == s.weights() and t.failure.tolist() == [0.5, 0.25, 1.0]
    for bad, message in (
        ({**state, "ids": ["a", "b"]}, "not for this run's 3 scenarios"),
        ([1], "not for this run's 3 scenarios"),
        ({**state, "failure": [0.5]}, "one rate per scenario"),
        ({**state, "failure": [0.5, 2.0, 1.0]}, r"numbers in \[0, 1\]"),
        ({**state, "failure": [0.5, "x", 1.0]}, r"numbers in \[0, 1\]"),
    ):
        with pytest.raises(ValueError, match=message) as info:
            t.load_state(bad, "ck/state.json")
        assert "ck/state.json" in str(info.value)


def test_worker_processes_give_the_same_as_one_batched_env(fourway_set):
    from env.adapters.vector_workers import WorkerVecEnv

    workers = WorkerVecEnv(2, 2, scenarios=fourway_set, split="train", curriculum="c2")
    single = BatchedJunctionVecEnv(fourway_set, 4, curriculum="c2")
    try:
        workers.seed(3)
        single.seed(3)
        np.testing.assert_array_equal(workers.reset(), single.reset())
        rng = np.random.default_rng(1)
        for _ in range(200):
            a = np.clip(rng.normal(scale=0.4, size=(4, 3)), -1, 1).astype(np.float32)
            for x, y in zip(workers.step(a)[:3], single.step(a)[:3], strict=True):
                np.testing.assert_array_equal(x, y)
    finally:
        workers.close()
        workers.close()


def test_worker_errors_reach_the_parent_with_their_traceback(tmp_path):
    from env.adapters.vector_workers import WorkerError, WorkerVecEnv

    with pytest.raises(WorkerError, match=r"manifest\.json"):
        WorkerVecEnv(1, 2, scenarios=tmp_path / "missing", split="train")
