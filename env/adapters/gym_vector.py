"""Gymnasium's vector API on the engine: ``gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point")``.

:class:`JunctionVectorEnv` is a ``gymnasium.vector.VectorEnv`` adapter of :class:`env.adapters.adapter.Engine`,
batched in one process and reading the set's trajectory bank, as
:class:`env.adapters.vector.BatchedJunctionVecEnv` does for SB3. Autoreset is Gymnasium 1.x's
``NEXT_STEP``: the step after an env terminates returns its reset observation with reward 0,
``terminated = truncated = False`` and that reset's info, and ignores its action. Given the same
seeds and actions it returns what ``gymnasium.vector.SyncVectorEnv`` of :class:`JunctionEnv` gives.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space
from gymnasium.vector.vector_env import AutoresetMode

from env.adapters.adapter import Engine, StepInfo, check_reset_args, effective_config
from env.targets import make_source
from env.task import reward
from env.task.actions import check_actions
from env.task.config import EnvConfig
from env.task.curriculum import Curriculum, resolve_curriculum
from env.task.termination import OUTCOMES
from generate.scenario import ScenarioError, load_scenario_set

GOAL = OUTCOMES.index("goal")


def _first(mask: np.ndarray) -> int | None:
    """The first True index of ``mask``, None if there is none."""
    i = int(np.argmax(mask))
    return i if mask[i] else None


class JunctionVectorEnv(VectorEnv):
    """``num_envs`` junction envs stepped together (arguments as :class:`env.adapters.junction_env.JunctionEnv`)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        scenarios: str | Path,
        num_envs: int,
        split: str | None = "train",
        layout: str | None = None,
        curriculum: str | Curriculum = "none",
        evaluation: bool = False,
        config: EnvConfig | None = None,
        progress=None,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.scenario_set = load_scenario_set(scenarios)
        self.config = effective_config(config or EnvConfig(), self.scenario_set)
        if layout is not None and self.scenario_set.layout.kind != layout:
            raise ScenarioError(
                f"{self.scenario_set.root}: holds {self.scenario_set.layout.kind} scenarios, this env is {layout}"
            )
        self.pool = self.scenario_set.split(split)
        if not self.pool:
            raise ScenarioError(f"{self.scenario_set.root}: split {split!r} has no scenarios")
        self.num_envs = int(num_envs)
        self.curriculum = resolve_curriculum(curriculum, evaluation)
        self.targets = make_source("bank", self.scenario_set, self.config, n_envs=self.num_envs)
        self.engine = Engine(
            self.scenario_set, self.pool, split, self.num_envs, self.curriculum, self.config, self.targets
        )
        self.single_observation_space = self.engine.observation_space
        self.single_action_space = self.engine.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        for i in self.engine.pool_index.tolist():
            self.engine.road(i)
        self.targets.prepare(self.engine.pool_index, progress=progress)
        self.rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._closed = False

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """``seed``: None, an int (env ``i`` gets ``seed + i``) or one per env; ``options``: as
        ``JunctionEnv.reset`` for every env, plus ``reset_mask`` (E,) bools to reset some envs only."""
        options = dict(check_reset_args(None, options))
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (self.num_envs,)):
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got {mask!r}")
        if seed is None or (isinstance(seed, int | np.integer) and not isinstance(seed, bool)):
            seeds = [None if seed is None else int(seed) + e for e in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be None, an int or {self.num_envs} seeds, got {seed!r}")
        idx = np.flatnonzero(mask)
        infos: dict = {}
        for e in idx.tolist():
            check_reset_args(seeds[e], None)
            if seeds[e] is not None:
                self.rngs[e], _ = seeding.np_random(seeds[e])
            self.engine.start(e, self.engine.choose(options, self.rngs[e]))
            infos = self._add_info(infos, {"scenario": self.engine.scenario_of(e).id}, e)
        self._autoreset[idx] = False
        if not hasattr(self, "_obs"):
            self._obs = np.zeros((self.num_envs, self.single_observation_space.shape[0]), np.float32)
        self._obs[idx] = self.engine.first_obs(idx)
        return self._obs.copy(), infos

    def step(self, actions):
        if self._closed:
            raise RuntimeError(f"{type(self).__name__}: step on a closed env; make a new one")
        act = check_actions(actions, (self.num_envs, self.single_action_space.shape[0]), what="actions")
        restart = np.flatnonzero(self._autoreset)
        obs, total, code, step_info = self.engine.step(act)  # restarting envs step too; their results are dropped
        rewards = total.copy()
        terminated = code != 0
        for e in restart.tolist():
            self.engine.start(e, self.engine.choose({}, self.rngs[e]))
        if len(restart):
            obs[restart] = self.engine.first_obs(restart)
            rewards[restart] = 0.0
            terminated[restart] = False
        infos = self._vector_info(step_info, self._autoreset)
        self._autoreset = terminated.copy()
        self._obs = obs
        return obs.copy(), rewards, terminated, np.zeros(self.num_envs, dtype=bool), infos

    def _vector_info(self, info: StepInfo, restarted: np.ndarray) -> dict:
        """The vector info of one step, built from the engine's arrays: what ``VectorEnv._add_info``
        builds from :meth:`Engine.info_dicts` for e = 0, 1, ..., with each restarted env's info
        replaced by its reset's (``{"scenario": id}``), without the per-env dicts (building and
        batching those cost about as much as the engine's whole step at 32 envs). The same keys in
        the same order, dtypes, values and ``_key`` masks (``tests/test_gym_vector_infos.py``)."""
        n = self.num_envs
        stepped = ~restarted
        ended = stepped & (info.code != 0)
        columns: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for j, name in enumerate(reward.REWARD_TERMS):
            values = info.terms[:, j] if j < len(reward.TERMS) else info.bonus
            columns[name] = (np.where(stepped, values, 0.0), stepped)
        columns["dropped"] = (info.dropped & stepped[:, None], stepped)
        if info.pred is not None:
            columns["pred"] = (np.where(stepped, info.pred, 0.0), stepped)
        outcome = np.full(n, None, dtype=object)
        scenario = np.full(n, None, dtype=object)
        for e in np.flatnonzero(ended | restarted).tolist():
            scenario[e] = self.engine.scenario_of(e).id
            if ended[e]:
                outcome[e] = OUTCOMES[info.code[e]]
        columns["outcome"] = (outcome, ended)
        columns["is_success"] = (ended & (info.code == GOAL), ended)
        columns["scenario"] = (scenario, ended | restarted)
        # keys in the order the env loop first meets them: a stepped env's (its outcome keys if it
        # ended), or a restarted env's scenario
        step_keys = [k for k in columns if k not in ("outcome", "is_success", "scenario")]
        kinds = [
            (_first(stepped), step_keys),
            (_first(ended), ["outcome", "is_success", "scenario"]),
            (_first(restarted), ["scenario"]),
        ]
        out: dict = {}
        for _, keys in sorted((k for k in kinds if k[0] is not None), key=lambda k: k[0]):
            for key in keys:
                if key not in out:
                    values, mask = columns[key]
                    out[key], out[f"_{key}"] = values, mask.copy()
        return out

    def set_weights(self, weights: dict[str, float] | None) -> None:
        """Scenario drawing weights; see :meth:`Engine.set_weights`."""
        self.engine.set_weights(weights)

    def set_phase(self, phase: int, lead: float = 0.0, seed: int = 0) -> None:
        """Curriculum 1's phase (shared by the envs); see :meth:`PhasedDropout.set_phase`."""
        self.engine.set_phase(phase, lead, seed)

    def close_extras(self, **kwargs) -> None:
        if not self._closed:
            self.targets.close()
        self._closed = True
