"""Gymnasium registration of the namespaced ids (``gym.make`` and ``gym.make_vec``)."""

from __future__ import annotations

import gymnasium as gym

from generate.layouts import LAYOUTS

#: id -> the layout its scenario set must have; ZAMTJunction is the paper's T-junction (an imported CommonRoad set)
IDS = {f.gym_id: kind for kind, f in LAYOUTS.items()}


def register_envs() -> None:
    for env_id, layout in IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="env.adapters.junction_env:JunctionEnv",
                vector_entry_point="env.adapters.gym_vector:JunctionVectorEnv",
                kwargs={"layout": layout},
            )
