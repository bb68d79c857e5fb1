"""The paper's reward (section IV-A): advancement each step plus one terminal term."""

from __future__ import annotations

import numpy as np

from env.config import RewardConfig
from env.termination import OUTCOMES

TERMS = ("advance_long", "advance_lat", "terminal")


def terminal_table(cfg: RewardConfig) -> np.ndarray:
    """Terminal reward per outcome code."""
    values = {"none": 0.0, "collision": cfg.collision, "off_road": cfg.off_road, "dynamics": cfg.dynamics,
              "goal": cfg.goal, "time_out": cfg.time_out}
    return np.array([values[o] for o in OUTCOMES])


def reward_terms(cfg: RewardConfig, table: np.ndarray, d_long: np.ndarray, d_lat: np.ndarray,
                 code: np.ndarray) -> np.ndarray:
    """(E, 3): rho1 * d_long, rho2 * d_lat, and the terminal term of the outcome."""
    return np.stack([cfg.rho_long * d_long, cfg.rho_lat * d_lat, table[code]], axis=-1)
