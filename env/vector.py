"""Many environments in one process, batched: a stable-baselines3 ``VecEnv``.

All E environments share one :class:`env.core.JunctionCore`: dynamics, observation, reward
and termination run once per step for all of them, with no per-env Python work except the
``info`` dicts. Target states come from a :class:`env.trajectories.TrajectoryBank` that SUMO
fills once per scenario, which is exact because targets never react to the ego. Each env
resets on its own when its episode ends (SB3 auto-reset, ``terminal_observation`` in its info).

Given the same seeds and actions it returns exactly what E separate :class:`JunctionEnv` give:
tests compare the observations, float32 rewards and outcomes bit for bit. (The one-env KS1 step
sums in another order, so float64 ego states may differ in the last digits, about 1e-14.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from env.actions import check_actions
from env.config import EnvConfig
from env.core import JunctionCore
from env.curriculum import Curriculum, resolve_curriculum
from env.observation import LAYOUT
from env import reward
from env.road import scenario_road
from env.termination import OUTCOMES
from env.trajectories import TrajectoryBank
from generate.scenario import ScenarioError, load_scenario_set
from sumo_net.geometry import drivable_area


class BatchedJunctionVecEnv(VecEnv):
    """E junction environments stepped together in this process."""

    def __init__(self, scenarios: str | Path, n_envs: int, split: str | None = "train",
                 curriculum: str | Curriculum = "none", evaluation: bool = False,
                 config: EnvConfig | None = None, progress=None):
        self.config = config or EnvConfig()
        self.scenario_set = load_scenario_set(scenarios)
        self.pool = self.scenario_set.split(split)
        if not self.pool:
            raise ScenarioError(f"{self.scenario_set.root}: split {split!r} has no scenarios")
        self.curriculum = resolve_curriculum(curriculum, evaluation)
        self.render_mode = None
        action_space = spaces.Box(-1.0, 1.0, (self.curriculum.action_dim,), np.float32)
        observation_space = spaces.Box(-np.inf, np.inf, (LAYOUT.size,), np.float32)
        super().__init__(n_envs, observation_space, action_space)
        net = self.scenario_set.net_file
        self.roads = [scenario_road(net, sc, self.config.path_resolution) for sc in self.pool]
        self.bank = TrajectoryBank(net, self.pool, self.config, progress=progress)
        self.core = JunctionCore(n_envs, self.config, drivable_area(net))
        self.rngs = [seeding.np_random(None)[0] for _ in range(n_envs)]
        self.scenario = np.zeros(n_envs, dtype=np.int64)  # index into pool
        self.step_index = np.zeros(n_envs, dtype=np.int64)  # ego steps since the episode began
        self._actions: np.ndarray | None = None
        self._all = np.arange(n_envs)
        self._closed = False

    # ------------------------------------------------------------ episodes
    def _start(self, e: int) -> None:
        i = int(self.rngs[e].integers(len(self.pool)))
        sc = self.pool[i]
        self.scenario[e] = i
        self.step_index[e] = 0
        self.core.reset(e, self.roads[i], sc.ego.s, sc.ego.speed, sc.goal.heading_tolerance)

    def _first_obs(self, idx: np.ndarray) -> np.ndarray:
        states, present = self.bank.windows(self.scenario[idx], self.step_index[idx])
        obs = self.core.observe(states, present, self.bank.sizes[self.scenario[idx]], first=True, idx=idx).obs
        drop, _ = self.curriculum.drop(None)
        return LAYOUT.drop_future(obs, drop)

    def reset(self) -> np.ndarray:
        for e in range(self.num_envs):
            if self._seeds[e] is not None:  # as gymnasium: a seed reseeds, None keeps the stream
                self.rngs[e], _ = seeding.np_random(self._seeds[e])
            self._start(e)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{"scenario": self.pool[i].id} for i in self.scenario]
        return self._first_obs(self._all)

    # ------------------------------------------------------------ stepping
    def step_async(self, actions: np.ndarray) -> None:
        """Actions of shape (E, A), real and finite (see :mod:`env.actions`); checked here, before any
        env moves."""
        if self._closed:
            raise RuntimeError(f"{type(self).__name__}: step on a closed VecEnv; make a new one")
        self._actions = check_actions(actions, (self.num_envs, self.action_space.shape[0]), what="actions")

    def step_wait(self):
        act = self._actions
        core = self.core
        core.apply(act)
        self.step_index += 1
        states, present = self.bank.windows(self.scenario, self.step_index)
        drop, bonus = self.curriculum.drop(act)
        res = core.observe(states, present, self.bank.sizes[self.scenario], bonus=bonus)
        code = res.code
        obs = LAYOUT.drop_future(res.obs, drop)
        rewards = reward.as_float32(res.total)
        dones = code != 0
        infos = [reward.info(row, b) for row, b in zip(res.terms.tolist(), bonus.tolist(), strict=True)]
        if self.curriculum.action_dim == 3:
            for e, p in enumerate(np.clip(act[:, 2], -1, 1).tolist()):
                infos[e]["pred"] = p
        done_idx = np.flatnonzero(dones)
        for e in done_idx:
            info = infos[e]
            info["outcome"] = OUTCOMES[code[e]]
            info["is_success"] = info["outcome"] == "goal"
            info["scenario"] = self.pool[self.scenario[e]].id
            info["terminal_observation"] = obs[e].copy()
            info["TimeLimit.truncated"] = False
            self._start(e)
            self.reset_infos[e] = {"scenario": self.pool[self.scenario[e]].id}
        if len(done_idx):
            obs[done_idx] = self._first_obs(done_idx)
        return obs, rewards, dones, infos

    # ------------------------------------------------------------ VecEnv plumbing
    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        if method_name != "set_phase":
            raise AttributeError(f"{type(self).__name__} supports env_method('set_phase') only, not {method_name!r}")
        self.curriculum.set_phase(*args, **kwargs)  # the curriculum is shared by all envs
        return [None] * len(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def close(self) -> None:
        """Nothing runs between steps (SUMO closed after filling the bank); safe to call twice.
        Later steps are refused."""
        self._closed = True
