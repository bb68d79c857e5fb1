"""Many environments in one process, batched: a stable-baselines3 ``VecEnv``.

The E-env adapter of the engine (:mod:`env.adapters.adapter`) that :class:`env.adapters.junction_env.JunctionEnv`
runs with E = 1: dynamics, observation, reward and termination run once per step for all E
envs, with no per-env Python work except the ``info`` dicts. Target states come from the set's
trajectory bank (:class:`env.targets.BankSource`), filled for the pool at construction (or
loaded from its disk cache), which is exact because targets never react to the ego. Each env
resets on its own when its episode ends (SB3 auto-reset, ``terminal_observation`` in its info).

Given the same seeds and actions it returns exactly what E separate :class:`JunctionEnv` give
(the same compiled kernels, env/physics/kernels.py, run for every E): tests compare the observations,
float32 rewards and outcomes bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from env.adapters.adapter import Engine, effective_config
from env.targets import make_source
from env.task import reward
from env.task.actions import check_actions
from env.task.config import EnvConfig
from env.task.curriculum import Curriculum, resolve_curriculum
from generate.scenario import ScenarioError, load_scenario_set


class BatchedJunctionVecEnv(VecEnv):
    """E junction environments stepped together in this process.

    ``set_options({"scenario": id, "any_split": bool})`` before ``reset()`` picks the scenario of
    that reset, as ``JunctionEnv.reset(options=...)`` does.
    """

    def __init__(
        self,
        scenarios: str | Path,
        n_envs: int,
        split: str | None = "train",
        curriculum: str | Curriculum = "none",
        evaluation: bool = False,
        config: EnvConfig | None = None,
        progress=None,
        cache: bool = True,
    ):
        self.scenario_set = load_scenario_set(scenarios)
        self.config = effective_config(config or EnvConfig(), self.scenario_set)
        self.pool = self.scenario_set.split(split)
        if not self.pool:
            raise ScenarioError(f"{self.scenario_set.root}: split {split!r} has no scenarios")
        self.curriculum = resolve_curriculum(curriculum, evaluation)
        self.render_mode = None
        self.targets = make_source("bank", self.scenario_set, self.config, n_envs=n_envs, cache=cache)
        self.engine = Engine(self.scenario_set, self.pool, split, n_envs, self.curriculum, self.config, self.targets)
        super().__init__(n_envs, self.engine.observation_space, self.engine.action_space)
        for i in self.engine.pool_index.tolist():
            self.engine.road(i)
        self.targets.prepare(self.engine.pool_index, progress=progress)
        self.bank = self.targets.bank
        self.core = self.engine.core
        self.rngs = [seeding.np_random(None)[0] for _ in range(n_envs)]
        self._actions: np.ndarray | None = None
        self._all = np.arange(n_envs)
        self._closed = False

    @property
    def scenario(self) -> np.ndarray:
        """(E,) the scenarios' indices in the set (``scenario_set.scenarios``)."""
        return self.engine.scenario

    @property
    def step_index(self) -> np.ndarray:
        """(E,) ego steps since each env's episode began."""
        return self.engine.step_index

    # ------------------------------------------------------------ episodes
    def _start(self, e: int, options: dict | None = None) -> None:
        options = options or {}
        rng = self.rngs[e]
        self.engine.start(e, self.engine.choose(options, rng), None if "scenario" in options else rng)

    def reset(self) -> np.ndarray:
        for e in range(self.num_envs):
            if self._seeds[e] is not None:  # as gymnasium: a seed reseeds, None keeps the stream
                self.rngs[e], _ = seeding.np_random(self._seeds[e])
            self._start(e, self._options[e])
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{"scenario": self.engine.scenario_of(e).id} for e in range(self.num_envs)]
        return self.engine.first_obs(self._all)

    # ------------------------------------------------------------ stepping
    def step_async(self, actions: np.ndarray) -> None:
        """Actions of shape (E, A), real and finite (see :mod:`env.task.actions`); checked here, before any
        env moves."""
        if self._closed:
            raise RuntimeError(f"{type(self).__name__}: step on a closed VecEnv; make a new one")
        self._actions = check_actions(actions, (self.num_envs, self.action_space.shape[0]), what="actions")

    def step_wait(self):
        obs, total, code, step_info = self.engine.step(self._actions)
        infos = self.engine.info_dicts(step_info)
        rewards = reward.as_float32(total)
        dones = code != 0
        done_idx = np.flatnonzero(dones)
        for e in done_idx:
            info = infos[e]
            info["terminal_observation"] = obs[e].copy()
            info["TimeLimit.truncated"] = False
            self._start(e)
            self.reset_infos[e] = {"scenario": self.engine.scenario_of(e).id}
        if len(done_idx):
            obs[done_idx] = self.engine.first_obs(done_idx)
        return obs, rewards, dones, infos

    # ------------------------------------------------------------ VecEnv plumbing
    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        if method_name not in ("set_phase", "set_weights", "set_mid_start"):
            raise AttributeError(
                f"{type(self).__name__} supports env_method('set_phase', 'set_weights' or 'set_mid_start') only, "
                f"not {method_name!r}"
            )
        getattr(self.engine, method_name)(*args, **kwargs)  # the curriculum and the pool are shared by all envs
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
        if not self._closed:
            self.targets.close()
        self._closed = True
