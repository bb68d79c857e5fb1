"""Curriculum 1 and 2 in a user's own stable-baselines3 loop (:class:`train.schedule.CurriculumCallback`).

Real SUMO (the envs fill their trajectory bank through libsumo) and real SB3 PPO, on tiny
budgets: 2 envs x 8 steps = 16 samples an iteration.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import DummyVecEnv

from env.adapters.vector import BatchedJunctionVecEnv
from env.task.curriculum import make_curriculum
from train.config import TrainConfig, c1_lead, c1_phase
from train.schedule import CurriculumCallback

N_ENVS, N_STEPS = 2, 8


class _Seen(BaseCallback):
    """What the env's curriculum holds at each rollout's start (runs after the schedule)."""

    def __init__(self):
        super().__init__()
        self.seen: list[tuple[int, float]] = []

    def _on_rollout_start(self) -> None:
        cur = self.training_env.get_attr("curriculum")[0]
        self.seen.append((cur.phase, cur.lead) if cur.name == "c1" else (None, None))

    def _on_step(self) -> bool:
        return True


def _learn(venv, iterations: int, schedule: CurriculumCallback) -> list[tuple[int, float]]:
    seen = _Seen()
    model = PPO("MlpPolicy", venv, n_steps=N_STEPS, batch_size=N_ENVS * N_STEPS, n_epochs=1, seed=0, device="cpu")
    model.learn(iterations * N_ENVS * N_STEPS, callback=CallbackList([schedule, seen]))
    return seen.seen


def test_without_the_callback_curriculum_1_stays_in_phase_0(fourway_set):
    """The trap: the user's loop never leaves phase 0 on its own."""
    venv = BatchedJunctionVecEnv(fourway_set, N_ENVS, curriculum=make_curriculum("c1"))
    seen = _Seen()
    PPO("MlpPolicy", venv, n_steps=N_STEPS, batch_size=16, n_epochs=1, seed=0, device="cpu").learn(
        5 * N_ENVS * N_STEPS, callback=seen
    )
    assert seen.seen == [(0, 0.0)] * 5


def test_the_callback_advances_the_phases_over_the_budget(fourway_set):
    """10 iterations, a fifth each: phases 0, 0, 1, 1, ..., 4, 4, as ``junction train`` schedules them."""
    venv = BatchedJunctionVecEnv(fourway_set, N_ENVS, curriculum=make_curriculum("c1"))
    seen = _learn(venv, 10, CurriculumCallback(ramp=0))
    assert [p for p, _ in seen] == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    assert [p for p, _ in seen] == [c1_phase(i, 10, TrainConfig().c1_phase_shares) for i in range(10)]
    assert all(lead == 0.0 for _, lead in seen)


def test_the_ramp_follows_junction_trains_schedule(fourway_set):
    """With a ramp the share of early drops rises before each change, as :func:`train.config.c1_lead` says."""
    shares = TrainConfig().c1_phase_shares
    venv = BatchedJunctionVecEnv(fourway_set, N_ENVS, curriculum=make_curriculum("c1"))
    seen = _learn(venv, 20, CurriculumCallback(ramp=2, seed=3))
    want = []
    for i in range(20):
        phase = c1_phase(i, 20, shares)
        want.append((phase, c1_lead(i, 20, shares, 2, phase)))
    assert seen == want
    assert any(lead > 0 for _, lead in seen) and seen[-1] == (4, 0.0)


def test_a_given_budget_spans_several_learn_calls(fourway_set):
    """``total_timesteps`` fixes the budget: two ``learn`` calls of 5 iterations walk one schedule of 10."""
    venv = BatchedJunctionVecEnv(fourway_set, N_ENVS, curriculum=make_curriculum("c1"))
    schedule, seen = CurriculumCallback(total_timesteps=10 * N_ENVS * N_STEPS, ramp=0), _Seen()
    model = PPO("MlpPolicy", venv, n_steps=N_STEPS, batch_size=16, n_epochs=1, seed=0, device="cpu")
    for first in (True, False):
        model.learn(5 * N_ENVS * N_STEPS, callback=CallbackList([schedule, seen]), reset_num_timesteps=first)
    assert [p for p, _ in seen.seen] == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]


def test_gym_make_envs_in_a_dummy_vec_env(fourway_set):
    """The Gymnasium form (``gym.make("env:junction/FourWay-v0", ...)``) in SB3's DummyVecEnv."""
    venv = DummyVecEnv(
        [lambda: gym.make("env:junction/FourWay-v0", scenarios=str(fourway_set), curriculum="c1")] * N_ENVS
    )
    seen = _learn(venv, 5, CurriculumCallback(ramp=0))
    assert [p for p, _ in seen] == [0, 1, 2, 3, 4]
    phases = {e.unwrapped.curriculum.phase for e in venv.envs}
    assert phases == {4}  # every env, not only the first


@pytest.mark.parametrize("name", ["c2", "none"])
def test_curriculum_2_and_none_train_with_the_callback_as_a_no_op(fourway_set, name):
    """Curriculum 2's pred chooses its dropout (3 action components, info["pred"]); the callback leaves it alone."""
    venv = BatchedJunctionVecEnv(fourway_set, N_ENVS, curriculum=make_curriculum(name))
    schedule = CurriculumCallback()
    seen = _learn(venv, 3, schedule)
    assert seen == [(None, None)] * 3 and schedule.phase is None
    assert venv.action_space.shape == ((3,) if name == "c2" else (2,))
    if name == "c2":
        venv.reset()
        _, _, _, infos = venv.step(np.zeros((N_ENVS, 3), dtype=np.float32))
        assert all("pred" in info for info in infos)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="c1_phase_shares"):
        CurriculumCallback(shares=(0.5, 0.5))
    with pytest.raises(ValueError, match="c1_ramp"):
        CurriculumCallback(ramp=-1)
    with pytest.raises(ValueError, match="total_timesteps"):
        CurriculumCallback(total_timesteps=0)
