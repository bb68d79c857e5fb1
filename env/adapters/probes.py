"""Scripted egos that check a scenario set rather than drive it: the data's own properties.

:func:`constant_speed_outcome` moves the ego along its reference path's centre line at its start
speed, with the heading of the path, and lets the env's own checks (collision, off-road, goal,
time-out) judge each step. On CommonRoad's ZAM_Tjunction-1 such an ego reaches the goal without
contact in every file (the scenarios were synthesised around it), so it is a fidelity check of an
import: the map, the obstacles' states and sizes, the goal region and the episode's length.
"""

from __future__ import annotations

import numpy as np

from env.task.termination import OUTCOMES


def constant_speed_outcome(env, scenario_id: str) -> tuple[str, int]:
    """(outcome, steps) of a constant-speed ego along the path of ``scenario_id`` in ``env`` (a
    :class:`env.adapters.junction_env.JunctionEnv` with bank targets)."""
    env.reset(options={"scenario": scenario_id, "any_split": True})
    eng = env.unwrapped._engine
    core = eng.core
    sc = env.unwrapped.scenario_set.by_id(scenario_id)
    s0, v, dt, b = float(core.prev_s[0]), float(sc.ego.speed), env.unwrapped.config.step_length, core.params.b
    sizes = eng.source.sizes(eng.scenario)
    k = 0
    while True:
        k += 1
        x, y, h = core.paths.sample(np.array([[s0 + v * k * dt]]), np.array([0]))[0, 0, :3]
        core.x[0] = (x - b * np.cos(h), y - b * np.sin(h), 0.0, v, h)
        core.prev_accel[0] = 0.0
        core.t[0] = k * dt
        eng.step_index[0] = k
        states, present = eng.windows()
        code = int(core.observe(states, present, sizes).code[0])
        if code:
            return OUTCOMES[code], k
