"""The policy network of a run's :class:`train.config.PPOConfig`, built empty to load tensors into."""

from __future__ import annotations

import numpy as np


def make_policy(p, observation_shape, action_low, action_high):
    """An SB3 ``ActorCriticPolicy`` of the network of ``p`` (a :class:`train.config.PPOConfig`) for these
    spaces (observations unbounded), untrained: the shape of a run's policy, to load tensors into."""
    import gymnasium as gym
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    obs_space = gym.spaces.Box(-np.inf, np.inf, tuple(int(n) for n in observation_shape), np.float32)
    act_space = gym.spaces.Box(
        np.asarray(action_low, dtype=np.float32), np.asarray(action_high, dtype=np.float32), dtype=np.float32
    )
    arch = [p.hidden_units] * p.hidden_layers
    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[p.activation]
    return ActorCriticPolicy(
        obs_space,
        act_space,
        lambda _: 0.0,
        net_arch={"pi": arch, "vf": arch},
        activation_fn=activation,
        log_std_init=p.log_std_init,
        ortho_init=False,
        use_sde=p.use_sde,
    )
