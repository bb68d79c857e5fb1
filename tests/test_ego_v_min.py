"""``EnvConfig.ego_v_min``: KS1's -13.9 m/s lets the ego reverse (the default); 0 is an ego without a
reverse gear (an ablation of issue 12). Real netconvert and libsumo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from env.task.config import EnvConfig
from env.task.observation import LAYOUT

BRAKE = np.array([0.0, -1.0], dtype=np.float32)  # no steering, full braking


def _brake(env, steps: int) -> list[float]:
    """The ego's speeds [m/s] over ``steps`` steps of full braking from a moving start."""
    obs, _ = env.reset(options={"scenario": env.scenario_set.split("train")[0].id})
    speeds = [float(obs[LAYOUT.slices["ego"]][0])]
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(BRAKE)
        speeds.append(float(obs[LAYOUT.slices["ego"]][0]))
        if terminated or truncated:
            break
    return speeds


@pytest.mark.parametrize("bad", [0.5, -60.0, math.nan])
def test_a_speed_floor_outside_minus_50_to_0_is_refused(bad):
    with pytest.raises(ValueError, match="ego_v_min"):
        EnvConfig(ego_v_min=bad)


def test_braking_stops_at_the_floor_and_never_crosses_it(tjunction_set, closing):
    from env.adapters.junction_env import JunctionEnv

    reversing = closing(JunctionEnv(tjunction_set, split="train"))
    speeds = _brake(reversing, 40)
    assert speeds[0] > 4.9  # the T-junction egos start moving
    assert min(speeds) == pytest.approx(-13.9)  # KS1's floor: full braking ends up reversing at it
    reversing.close()
    no_reverse = closing(JunctionEnv(tjunction_set, split="train", config=EnvConfig(ego_v_min=0.0)))
    speeds = _brake(no_reverse, 40)
    assert len(speeds) == 41 and min(speeds) == 0.0  # stops exactly, stays stopped, still on the road
    assert speeds[-1] == 0.0 and np.all(np.diff(speeds) <= 0.0)


def test_the_batched_training_envs_take_the_floor_from_the_run_config(tjunction_set, closing):
    """What ``--set env.ego_v_min=0`` reaches: the run config's env block builds the batched envs."""
    from sumo_net.config_io import from_dict
    from train.config import TrainConfig
    from train.envs import make_vec_env

    cfg = from_dict(TrainConfig, {"env": {"ego_v_min": 0.0}})
    venv = closing(make_vec_env(tjunction_set, 4, "none", cfg.env))
    venv.reset()
    low = np.inf
    for _ in range(40):
        obs, _, _, _ = venv.step(np.tile(BRAKE, (4, 1)))
        low = min(low, float(obs[:, LAYOUT.slices["ego"]][:, 0].min()))
    assert low == 0.0  # every ego braked to a stop and none reversed
