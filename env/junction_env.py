"""The Gymnasium adapter: wires traffic, dynamics, observation, reward and termination."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from env.actions import check_actions
from env.config import EnvConfig
from env.core import JunctionCore
from env.curriculum import Curriculum, resolve_curriculum
from env.observation import LAYOUT
from env import reward
from env.road import scenario_road
from env.termination import OUTCOMES
from env.traffic import SumoTraffic
from generate.scenario import ScenarioError, load_scenario_set
from sumo_net.geometry import GeometryError, drivable_area


class JunctionEnv(gym.Env):
    """One ego at one unsignalized junction; targets are SUMO vehicles (libsumo).

    Args:
        scenarios: a scenario directory made by ``junction generate``.
        split: ``"train"``, ``"test"`` or None (all).
        layout: if given, the set's layout kind must match (``four-way`` / ``t-junction``).
        curriculum: ``none`` | ``c1`` | ``c2`` (see :mod:`env.curriculum`), or an instance.
        evaluation: no future state is ever observed.
        config: :class:`EnvConfig`.
        render_mode: None or ``"rgb_array"`` (a top-down frame, see :mod:`env.render`).

    ``reset(options={"scenario": id})`` starts scenario ``id`` of this env's split (another
    split's id is refused unless ``options["any_split"]`` is true). ``step`` accepts what
    :mod:`env.actions` documents: a real array of shape ``(A,)``. After ``close()``, ``step``
    is refused and ``reset`` starts SUMO again.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(self, scenarios: str | Path, split: str | None = "train", layout: str | None = None,
                 curriculum: str | Curriculum = "none", evaluation: bool = False,
                 config: EnvConfig | None = None, sumo_api: str = "libsumo", render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self._renderer = None
        self._dropped = None
        self.config = config or EnvConfig()
        self.scenario_set = load_scenario_set(scenarios)
        if layout is not None and self.scenario_set.layout.kind != layout:
            raise ScenarioError(
                f"{self.scenario_set.root}: holds {self.scenario_set.layout.kind} scenarios, this env is {layout}"
            )
        self.split = split
        self.pool = self.scenario_set.split(split)
        if not self.pool:
            raise ScenarioError(f"{self.scenario_set.root}: split {split!r} has no scenarios")
        self.curriculum = resolve_curriculum(curriculum, evaluation)
        a = self.curriculum.action_dim
        self.action_space = gym.spaces.Box(-1.0, 1.0, (a,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (LAYOUT.size,), np.float32)
        self._net = self.scenario_set.net_file
        self._core: JunctionCore | None = None
        self.traffic = SumoTraffic(self._net, self.config.max_targets, self.config.lookahead,
                                   self.config.step_length, api=sumo_api)
        self.scenario = None
        self._sizes = np.zeros((1, self.config.max_targets, 2))
        self._done = True
        self._closed = False

    # ------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0):
            raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {options!r}")
        super().reset(seed=seed)
        options = options or {}
        if "scenario" in options:
            self.scenario = self._chosen(options["scenario"], bool(options.get("any_split", False)))
        else:
            self.scenario = self.pool[int(self.np_random.integers(len(self.pool)))]
        try:
            road = scenario_road(self._net, self.scenario, self.config.path_resolution)
        except GeometryError as exc:
            raise ScenarioError(
                f"{self.scenario_set.root / 'manifest.json'}: scenario {self.scenario.id!r} field 'goal.lane' = "
                f"{self.scenario.goal.lane!r}: {exc}"
            ) from None
        if self._core is None:
            self._core = JunctionCore(1, self.config, drivable_area(self._net))
        self.traffic.load(self.scenario)
        sc = self.scenario
        self._core.reset(0, road, sc.ego.s, sc.ego.speed, sc.goal.heading_tolerance)
        lengths, widths = self.traffic.sizes
        self._sizes[0, :, 0], self._sizes[0, :, 1] = lengths, widths
        obs = self._observe(first=True).obs
        drop, _ = self.curriculum.drop(None)
        self._dropped = drop[0].copy()
        self._done = False
        self._closed = False
        return LAYOUT.drop_future(obs, drop)[0], {"scenario": sc.id}

    def step(self, action):
        if self._closed:
            raise RuntimeError("step() called on a closed env; call reset() to start SUMO again")
        if self._done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        act = check_actions(action, self.action_space.shape)[None]
        self._core.apply(act)
        self.traffic.advance()
        drop, bonus = self.curriculum.drop(act)
        res = self._observe(first=False, bonus=bonus)
        self._dropped = drop[0].copy()
        c = int(res.code[0])
        terminated = c != 0
        self._done = terminated
        info = reward.info(res.terms[0].tolist(), float(bonus[0]))
        info["dropped"] = drop[0].copy()
        if self.curriculum.action_dim == 3:
            info["pred"] = float(np.clip(act[0, 2], -1, 1))
        if terminated:
            info["outcome"] = OUTCOMES[c]
            info["is_success"] = OUTCOMES[c] == "goal"
            info["scenario"] = self.scenario.id
        return LAYOUT.drop_future(res.obs, drop)[0], float(res.total[0]), terminated, False, info

    def render(self):
        """A top-down RGB frame (H, W, 3) uint8 with ``render_mode="rgb_array"``, else None."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from env.render import EnvRenderer

            self._renderer = EnvRenderer(self)
        return self._renderer.frame()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.traffic.close()
        self._done = self._closed = True
        super().close()

    # ------------------------------------------------------------ helpers
    def _chosen(self, scenario_id, any_split: bool):
        """``reset(options={"scenario": id})``: a scenario of this env's split; one of another
        split only with ``options["any_split"] = True``."""
        sc = self.scenario_set.by_id(scenario_id)
        if not any_split and sc not in self.pool:
            raise ScenarioError(
                f"{self.scenario_set.root / 'manifest.json'}: scenario {sc.id!r} is in split {sc.split!r}, this env "
                f"draws from split {self.split!r}; pass options={{'scenario': ..., 'any_split': True}} "
                "to use it anyway"
            )
        return sc

    def _observe(self, first: bool, bonus: np.ndarray | None = None):
        states, present = self.traffic.window()
        return self._core.observe(states[None], present[None], self._sizes, first=first, bonus=bonus)

    def set_phase(self, phase: int) -> None:
        """Curriculum 1's phase (for ``VecEnv.env_method``)."""
        self.curriculum.set_phase(phase)

    @property
    def ego_state(self) -> np.ndarray:
        """KS state [x, y, steer, v, yaw] at the rear axle (a copy)."""
        return self._core.x[0].copy()

