"""A target exactly ``collision_radius`` away is not yet a collision for the TTC driver (issue 36's mutation
run: ``<`` against ``<=``)."""

from __future__ import annotations

import numpy as np

from env.task.observation import LAYOUT
from train.ttc import TTCConfig, TTCPolicy


def test_a_target_exactly_at_the_collision_radius_is_not_a_collision():
    cfg = TTCConfig()
    o = np.zeros(LAYOUT.size)
    o[LAYOUT.slices["path"]] = np.column_stack([[2.0, 5.0, 10.0, 15.0, 25.0], np.zeros(5), np.zeros(5)]).ravel()
    o[LAYOUT.slices["targets_now"].start] = cfg.collision_radius  # stationary, 4.5 m ahead at t = 0
    ttc = TTCPolicy(cfg).time_to_collision(o)
    assert ttc == float(np.arange(0.0, cfg.horizon + 1e-9, cfg.time_step)[1]) and ttc > 0.0  # the next step
    o[LAYOUT.slices["targets_now"].start] = cfg.collision_radius - 1e-9
    assert TTCPolicy(cfg).time_to_collision(o) == 0.0
