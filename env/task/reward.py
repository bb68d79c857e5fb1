"""The paper's reward (section IV-A): advancement each step plus one terminal term, plus the
curriculum's dropout bonus and the optional reward for motion. This module owns the term names
and the total; :func:`step_reward` is the one place a step's reward is put together (a new term
goes there, with its name in :data:`REWARD_TERMS`).

The helpers take Python floats or numpy arrays alike.
"""

from __future__ import annotations

import numpy as np

from env.task.config import RewardConfig
from env.task.termination import OUTCOMES

#: The terms :class:`env.task.core.JunctionCore` computes, in this order.
TERMS = ("advance_long", "advance_lat", "terminal")
#: The step's bonus: curriculum 2's psi, plus ``RewardConfig.moving`` where set (zero otherwise).
BONUS = "dropout_bonus"
#: Every term of a step's reward: the keys of the info dicts and the columns of a recording.
REWARD_TERMS = (*TERMS, BONUS)


def terminal_table(cfg: RewardConfig) -> np.ndarray:
    """Terminal reward per outcome code."""
    values = {
        "none": 0.0,
        "collision": cfg.collision,
        "off_road": cfg.off_road,
        "dynamics": cfg.dynamics,
        "goal": cfg.goal,
        "time_out": cfg.time_out,
    }
    return np.array([values[o] for o in OUTCOMES])


def terms(cfg: RewardConfig, table: np.ndarray, d_long, d_lat, code) -> tuple:
    """The values of :data:`TERMS`, one float or (E,) array each: rho1 * d_long, rho2 * d_lat and
    the terminal term of the outcome."""
    return cfg.rho_long * d_long, cfg.rho_lat * d_lat, table[code]


def step_reward(cfg: RewardConfig, table: np.ndarray, d_long, d_lat, code, speed, psi) -> tuple:
    """Every term of a step's reward and their total, for E envs: ``(values, bonus, total)``, the
    :data:`TERMS` values (one (E,) array each), the :data:`BONUS` (curriculum 2's dropout bonus
    ``psi`` (E,), decided by the curriculum, plus :func:`moving_bonus` of the ego's signed speed
    ``speed`` (E,) [m/s]) and :func:`total`."""
    values = terms(cfg, table, d_long, d_lat, code)
    bonus = psi + moving_bonus(cfg, speed)
    return values, bonus, total(values, bonus)


def while_moving(value, speed, min_speed: float) -> np.ndarray:
    """(E,) ``value`` where the ego's signed speed (E,) is at least ``min_speed``, else 0: the one gate
    of curriculum 2's ``psi_min_speed`` and of :func:`moving_bonus`."""
    return np.where(np.asarray(speed) >= min_speed, value, 0.0)


def moving_bonus(cfg: RewardConfig, speed: np.ndarray) -> np.ndarray | float:
    """(E,) ``RewardConfig.moving`` on the steps the ego drives at ``moving_speed`` or more; 0 when
    the setting is off (the paper's reward), without touching the speeds."""
    return while_moving(cfg.moving, speed, cfg.moving_speed) if cfg.moving else 0.0


def total(values, bonus):
    """The reward: the :data:`TERMS` values (one float or (E,) array each, in that order) summed
    left to right, then the bonus. That is numpy's order for ``terms.sum(axis=-1) + bonus``."""
    acc = values[0]
    for v in values[1:]:
        acc = acc + v
    return acc + bonus


def as_float32(reward: np.ndarray) -> np.ndarray:
    """The rewards a vector env returns (SB3 stores them as float32): the only cast of the total."""
    return np.asarray(reward, dtype=np.float32)


def info(values, bonus: float) -> dict[str, float]:
    """The reward part of a step's info dict: every term of :data:`REWARD_TERMS` by name."""
    return dict(zip(REWARD_TERMS, (*values, bonus), strict=True))
