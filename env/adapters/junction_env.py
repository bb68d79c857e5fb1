"""The Gymnasium env: the E = 1 adapter of the engine (:mod:`env.adapters.adapter`)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from env.adapters.adapter import Engine, check_reset_args, effective_config
from env.targets import LiveSource, make_source
from env.task.actions import check_actions
from env.task.config import EnvConfig
from env.task.curriculum import Curriculum, resolve_curriculum
from generate.scenario import ScenarioError, load_scenario_set


class JunctionEnv(gym.Env):
    """One ego at one unsignalized junction; targets are SUMO vehicles.

    Args:
        scenarios: a scenario directory made by ``junction generate``.
        split: ``"train"``, ``"test"`` or None (all).
        layout: if given, the set's layout kind must match (``four-way`` / ``t-junction``).
        curriculum: ``none`` | ``c1`` | ``c2`` (see :mod:`env.task.curriculum`), or an instance.
        evaluation: no future state is ever observed.
        config: :class:`EnvConfig`.
        sumo_api: ``libsumo`` or ``traci`` (what runs SUMO: live, or to fill the bank).
        render_mode: None or ``"rgb_array"`` (a top-down frame, see :mod:`env.playback.render`).
        targets: ``"bank"`` (default: the set's trajectory bank, see :mod:`env.targets`; any number
            of envs per process) or ``"live"`` (a running SUMO simulation; libsumo allows one per
            process). With ``config.traffic="reactive"`` leave it at ``"bank"``: the targets are then a
            running simulation in which the ego is a SUMO vehicle (:mod:`env.targets.reactive`).

    ``reset(options={"scenario": id})`` starts scenario ``id`` of this env's split (another
    split's id is refused unless ``options["any_split"]`` is true). ``step`` accepts what
    :mod:`env.task.actions` documents: a real array of shape ``(A,)``. After ``close()``, ``step``
    is refused and ``reset`` starts again.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        scenarios: str | Path,
        split: str | None = "train",
        layout: str | None = None,
        curriculum: str | Curriculum = "none",
        evaluation: bool = False,
        config: EnvConfig | None = None,
        sumo_api: str = "libsumo",
        render_mode: str | None = None,
        targets: str = "bank",
    ):
        # an instance copy: gymnasium's SyncVectorEnv adopts its first env's metadata dict and writes
        # "autoreset_mode" into it, which would otherwise change the class attribute for every env
        self.metadata = dict(type(self).metadata)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self._renderer = None
        self.scenario_set = load_scenario_set(scenarios)
        self.config = effective_config(config or EnvConfig(), self.scenario_set)
        if layout is not None and self.scenario_set.layout.kind != layout:
            raise ScenarioError(
                f"{self.scenario_set.root}: holds {self.scenario_set.layout.kind} scenarios, this env is {layout}"
            )
        self.split = split
        self.pool = self.scenario_set.split(split)
        if not self.pool:
            raise ScenarioError(f"{self.scenario_set.root}: split {split!r} has no scenarios")
        self.curriculum = resolve_curriculum(curriculum, evaluation)
        #: where target states come from (:class:`env.targets.BankSource` or :class:`env.targets.LiveSource`)
        self.targets = make_source(targets, self.scenario_set, self.config, api=sumo_api)
        self._engine = Engine(self.scenario_set, self.pool, split, 1, self.curriculum, self.config, self.targets)
        self.observation_space, self.action_space = self._engine.observation_space, self._engine.action_space
        self.scenario = None
        self._started = False
        self._done = True
        self._closed = False

    # ------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = check_reset_args(seed, options)
        super().reset(seed=seed)
        eng = self._engine
        i = eng.choose(options, self.np_random)
        self.scenario = self.scenario_set.scenarios[i]
        eng.start(0, i)
        obs = eng.first_obs(np.array([0]))
        self._started = True
        self._done = False
        self._closed = False
        return obs[0], {"scenario": self.scenario.id}

    def step(self, action):
        if self._closed:
            raise RuntimeError("step() called on a closed env; call reset() to start again")
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        act = check_actions(action, self.action_space.shape)[None]
        obs, total, code, info = self._engine.step(act)
        terminated = bool(code[0] != 0)
        self._done = terminated
        return obs[0], float(total[0]), terminated, False, self._engine.info_dicts(info)[0]

    def render(self):
        """A top-down RGB frame (H, W, 3) uint8 with ``render_mode="rgb_array"``, else None."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from env.playback.render import EnvRenderer

            self._renderer = EnvRenderer(self)
        return self._renderer.frame()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.targets.close()
        self._done = self._closed = True
        self._started = False
        super().close()

    # ------------------------------------------------------------ curriculum hooks
    def set_weights(self, weights: dict[str, float] | None) -> None:
        """Scenario drawing weights (for ``VecEnv.env_method``); see :meth:`Engine.set_weights`."""
        self._engine.set_weights(weights)

    def set_phase(self, phase: int, lead: float = 0.0, seed: int = 0) -> None:
        """Curriculum 1's phase (for ``VecEnv.env_method``); see :meth:`PhasedDropout.set_phase`."""
        self._engine.set_phase(phase, lead, seed)

    # ------------------------------------------------------------ the state, for recording and rendering
    @property
    def started(self) -> bool:
        """An episode has been started and the env not closed since."""
        return self._started

    @property
    def live(self) -> bool:
        """Targets come from a running SUMO simulation (``targets="live"``)."""
        return isinstance(self.targets, LiveSource)

    @property
    def ego_state(self) -> np.ndarray:
        """KS state [x, y, steer, v, yaw] at the rear axle (a copy)."""
        return self._engine.core.x[0].copy()

    @property
    def episode_time(self) -> float:
        """[s] since the episode began (0 before the first reset)."""
        return float(self._engine.core.t[0]) if self._started else 0.0

    @property
    def dropped(self) -> np.ndarray | None:
        """(N,) bools: the future states the last observation dropped (None before the first reset)."""
        return self._engine.dropped[0].copy() if self._started else None

    def target_window(self) -> tuple[np.ndarray, np.ndarray]:
        """The targets now and in the look-ahead: states (N+1, M, 4) [x, y, v, heading] and
        presence (N+1, M) (copies). Only during an episode."""
        if not self._started:
            raise RuntimeError("target_window() before reset(); call reset() first")
        eng = self._engine
        states, present = eng.windows()
        return states[0].copy(), present[0].copy()

    def target_sizes(self) -> np.ndarray:
        """(M, 2) target [length, width] [m] of the episode's slots (0 for empty slots; a copy)."""
        if not self._started:
            raise RuntimeError("target_sizes() before reset(); call reset() first")
        return self.targets.sizes(self._engine.scenario)[0].copy()
