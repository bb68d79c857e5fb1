"""The Gymnasium and SB3 env checkers on the real SUMO-backed env, and the curricula through the
env (real SUMO, libsumo; every env closed at teardown)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from env.adapters.junction_env import JunctionEnv
from env.adapters.registration import register_envs
from env.task.curriculum import C2Config
from env.task.observation import LAYOUT
from env.task.reward import TERMS

register_envs()

S = LAYOUT.slices
ZERO = np.zeros(2, dtype=np.float32)


def check_reward(reward: float, info: dict) -> None:
    """The reward is the sum of its reported terms (and the dropout bonus)."""
    assert set(TERMS) <= set(info)
    assert reward == pytest.approx(sum(info[t] for t in TERMS) + info["dropout_bonus"], abs=1e-9)


def act(steer: float, accel: float, *extra: float) -> np.ndarray:
    return np.array([steer, accel, *extra], dtype=np.float32)


# ---------------------------------------------------------------- env checkers


@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is:UserWarning")
@pytest.mark.parametrize(
    ("env_id", "set_name", "curriculum"),
    [("junction/FourWay-v0", "fourway_set", "none"), ("junction/TJunction-v0", "tjunction_set", "c2")],
)
def test_gymnasium_and_sb3_env_checkers(request, closing, env_id, set_name, curriculum):
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = closing(gym.make(env_id, scenarios=request.getfixturevalue(set_name), curriculum=curriculum))
    gym_check_env(env.unwrapped)  # the render check makes a second env: fine on the bank
    sb3_check_env(env)
    assert env.action_space.shape == ((3,) if curriculum == "c2" else (2,))


# ---------------------------------------------------------------- curricula through the env


def _has_target_rows(obs, block: str) -> bool:
    return bool(np.any(LAYOUT.view(obs, block)))


def test_c1_phase_two_zeroes_future_states_three_and_four(fourway_set, closing):
    env = closing(gym.make("junction/FourWay-v0", scenarios=fourway_set, curriculum="c1"))
    env.unwrapped.set_phase(2)
    obs, _ = env.reset(seed=0)
    for k in range(10):
        assert _has_target_rows(obs, "targets_now")
        assert _has_target_rows(obs, "targets_future_1") and _has_target_rows(obs, "targets_future_2")
        assert not _has_target_rows(obs, "targets_future_3") and not _has_target_rows(obs, "targets_future_4")
        obs, _, terminated, _, info = env.step(ZERO)
        assert info["dropped"].tolist() == [False, False, True, True]
        assert info["dropout_bonus"] == 0.0
        assert not terminated, k
    env.unwrapped.set_phase(4)
    obs, *_ = env.step(ZERO)
    assert not any(_has_target_rows(obs, f"targets_future_{i}") for i in range(1, 5))
    env.unwrapped.set_phase(0)
    obs, *_ = env.step(ZERO)
    assert all(_has_target_rows(obs, f"targets_future_{i}") for i in range(1, 5))
    with pytest.raises(ValueError, match="phase"):
        env.unwrapped.set_phase(5)


def test_c2_pred_chooses_the_dropout_and_earns_psi(fourway_set, closing):
    cfg = C2Config()
    env = closing(JunctionEnv(fourway_set, curriculum="c2"))
    assert env.action_space.shape == (3,)
    obs, _ = env.reset(seed=0)
    assert all(_has_target_rows(obs, f"targets_future_{i}") for i in range(1, 5))  # no pred yet at reset
    # kappa = (0.25, 0, -0.25, -0.75): a growing pred drops the farthest future states first
    assert cfg.kappa == (0.25, 0.0, -0.25, -0.75)
    for pred, dropped in (
        (1.0, [True] * 4),
        (0.0, [False, True, True, True]),
        (-1.0, [False] * 4),
        (0.1, [False, True, True, True]),
        (0.5, [True] * 4),
        (-0.5, [False, False, False, True]),
        (-0.25, [False, False, True, True]),
        (3.0, [True] * 4),
    ):
        obs, reward, terminated, _, info = env.step(act(0.0, 0.0, pred))
        assert not terminated
        assert info["dropped"].tolist() == dropped
        assert info["pred"] == pytest.approx(max(-1.0, min(1.0, pred)))  # float32
        assert info["dropout_bonus"] == pytest.approx(sum(p for p, d in zip(cfg.psi, dropped, strict=True) if d))
        check_reward(reward, info)
        for i in range(1, 5):
            assert _has_target_rows(obs, f"targets_future_{i}") != dropped[i - 1]
    with pytest.raises(ValueError, match="action must have 3 values"):
        env.step(ZERO)


def test_c2_psi_min_speed_pays_no_bonus_to_a_standing_ego(fourway_set, closing):
    """Through the env: the four-way ego starts at rest, so with ``psi_min_speed`` it earns no
    bonus until it drives at that speed; full throttle gets there within 2 s."""
    from env.task.config import EnvConfig, RewardConfig
    from env.task.curriculum import PredictedDropout

    paper = EnvConfig(reward=RewardConfig(moving=0.0))  # psi alone, without the reward for motion
    env = closing(
        JunctionEnv(fourway_set, curriculum=PredictedDropout(config=C2Config(psi_min_speed=2.0)), config=paper)
    )
    env.reset(seed=0)
    obs, reward, _, _, info = env.step(act(0.0, 0.0, 1.0))
    assert info["dropped"].all() and info["dropout_bonus"] == 0.0 and obs[S["ego"]][0] == 0.0
    check_reward(reward, info)
    bonuses = []
    for _ in range(20):
        obs, reward, terminated, _, info = env.step(act(0.0, 0.3, 1.0))
        assert not terminated
        check_reward(reward, info)
        speed = float(obs[S["ego"]][0])  # the ego's speed after the action, which the gate reads
        assert info["dropout_bonus"] == (pytest.approx(1.0) if speed >= 2.0 else 0.0), speed
        bonuses.append(info["dropout_bonus"])
    assert bonuses[0] == 0.0 and bonuses[-1] == pytest.approx(1.0)  # both sides of the gate were seen


def test_moving_reward_is_paid_only_to_a_moving_ego(fourway_set, closing):
    """``reward.moving``: standard PPO (no psi) earns it as the step's bonus on steps where the ego's
    speed after the action is at least ``moving_speed``, and never while it stands."""
    from env.task.config import EnvConfig, RewardConfig

    cfg = EnvConfig(reward=RewardConfig(moving=0.7, moving_speed=2.0))
    env = closing(JunctionEnv(fourway_set, curriculum="none", config=cfg))
    env.reset(seed=0)
    obs, reward, _, _, info = env.step(act(0.0, 0.0))
    assert info["dropout_bonus"] == 0.0 and obs[S["ego"]][0] == 0.0
    check_reward(reward, info)
    bonuses = []
    for _ in range(20):
        obs, reward, terminated, _, info = env.step(act(0.0, 0.3))
        assert not terminated
        check_reward(reward, info)
        speed = float(obs[S["ego"]][0])
        assert info["dropout_bonus"] == (pytest.approx(0.7) if speed >= 2.0 else 0.0), speed
        bonuses.append(info["dropout_bonus"])
    assert bonuses[0] == 0.0 and bonuses[-1] == pytest.approx(0.7)


def test_evaluation_mode_never_shows_the_future(fourway_set, closing):
    env = closing(JunctionEnv(fourway_set, curriculum="c2", evaluation=True))
    obs, _ = env.reset(seed=0)
    for pred in (None, -1.0, 1.0):
        if pred is not None:
            obs, _, _, _, info = env.step(act(0.0, 0.0, pred))
            assert info["dropout_bonus"] == 0.0 and info["pred"] == pred
        assert _has_target_rows(obs, "targets_now")
        assert not any(_has_target_rows(obs, f"targets_future_{i}") for i in range(1, 5))


def test_no_curriculum_has_no_phases(fw_env):
    obs, _ = fw_env.reset(seed=0)
    assert not any(_has_target_rows(obs, f"targets_future_{i}") for i in range(1, 5))
    with pytest.raises(TypeError, match="no phases"):
        fw_env.set_phase(1)
