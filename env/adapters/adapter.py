"""The engine every env runs, and what its adapters share.

:class:`Engine` steps E environments of one scenario set: the batched
:class:`env.task.core.JunctionCore`, a target source (:mod:`env.targets`) and the curriculum's
dropout. :class:`env.adapters.junction_env.JunctionEnv` is its E = 1 adapter (Gymnasium),
:class:`env.adapters.vector.BatchedJunctionVecEnv` its E-env adapter (stable-baselines3). Written once,
here: the spaces, the info dicts, the curriculum hooks and
the reset arguments (seed, ``options={"scenario": id, "any_split": bool}``).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import gymnasium as gym
import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.ops import unary_union

from env.physics.road import set_area, set_road
from env.task import reward
from env.task.config import EnvConfig
from env.task.core import JunctionCore
from env.task.curriculum import Curriculum, N
from env.task.observation import LAYOUT
from env.task.termination import OUTCOMES
from generate.scenario import Scenario, ScenarioError, ScenarioSet
from sumo_net.geometry import GeometryError


@functools.lru_cache(maxsize=4096)
def goal_region(task):
    """The union of a CommonRoad goal's polygons (cached per task)."""
    return unary_union([Polygon(p).buffer(0) for p in task.goal_polygons])


def effective_config(config: EnvConfig, scenario_set: ScenarioSet) -> EnvConfig:
    """The config an env of ``scenario_set`` runs: a set that prescribes its episode length (CommonRoad
    sets: the goals' time-window end, as CommonRoad-RL) sets ``time_out``; others keep the config's."""
    t_out = scenario_set.time_out
    if t_out is None or t_out == config.time_out:
        return config
    return dataclasses.replace(config, time_out=t_out)


def make_spaces(curriculum: Curriculum) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """(observation space, action space) of one env: 129 float32 values; 2 or 3 in [-1, 1]."""
    return (
        gym.spaces.Box(-np.inf, np.inf, (LAYOUT.size,), np.float32),
        gym.spaces.Box(-1.0, 1.0, (curriculum.action_dim,), np.float32),
    )


def check_reset_args(seed, options) -> dict:
    """``reset``'s seed (None or an int >= 0) and options (None or a dict), checked; the options."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0):
        raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
    if options is not None and not isinstance(options, dict):
        raise ValueError(f"options must be a dict or None, got {options!r}")
    return options or {}


class StepInfo(NamedTuple):
    """What a step's info holds for E envs, as arrays (:meth:`Engine.info_dicts`: one dict per env)."""

    terms: np.ndarray  #: (E, 3) float64 the :data:`env.task.reward.TERMS`
    bonus: np.ndarray  #: (E,) float64 the :data:`env.task.reward.BONUS`
    dropped: np.ndarray  #: (E, N) bool the future states the observation dropped
    pred: np.ndarray | None  #: (E,) curriculum 2's confidence, the action's third value clipped to [-1, 1]
    code: np.ndarray  #: (E,) outcome codes; where not 0 the info adds outcome, is_success, scenario


class Engine:
    """E environments of one scenario set, stepped together.

    Args:
        scenario_set: the set; ``pool`` the scenarios an episode draws from (a split), ``split``
            its name (for messages).
        n_envs: E.
        curriculum: the dropout curriculum (shared by the E envs).
        config: the env's config.
        source: where target states come from (:mod:`env.targets`).
    """

    def __init__(
        self,
        scenario_set: ScenarioSet,
        pool: tuple[Scenario, ...],
        split: str | None,
        n_envs: int,
        curriculum: Curriculum,
        config: EnvConfig,
        source,
    ):
        self.scenario_set, self.pool, self.split = scenario_set, pool, split
        self.n, self.curriculum, self.config, self.source = n_envs, curriculum, config, source
        self.observation_space, self.action_space = make_spaces(curriculum)
        self.index = {sc.id: i for i, sc in enumerate(scenario_set.scenarios)}
        self.pool_index = np.array([self.index[sc.id] for sc in pool], dtype=np.int64)
        self.scenario = np.zeros(n_envs, dtype=np.int64)  # index into scenario_set.scenarios
        self.step_index = np.zeros(n_envs, dtype=np.int64)  # ego steps since the episode began
        self.dropped = np.ones((n_envs, N), dtype=bool)  # future states the last observation dropped
        self._core: JunctionCore | None = None
        self._roads: dict[int, object] = {}
        self._goal_regions: dict[str, object] = {}  # scenario id -> its prepared goal region (CommonRoad)
        self._pred = curriculum.action_dim == 3
        self.pool_p: np.ndarray | None = None  # drawing probabilities over the pool; None: uniform
        self.mid_start = 0.0  # share of drawn episodes that start part-way along the route (training only)

    # ------------------------------------------------------------ parts
    @property
    def core(self) -> JunctionCore:
        """The batched core (made on first use: the drivable area is read from the net)."""
        if self._core is None:
            self._core = JunctionCore(self.n, self.config, set_area(self.scenario_set))
        return self._core

    def road(self, i: int):
        """The reference path of scenario ``i`` (computed once)."""
        road = self._roads.get(i)
        if road is None:
            sc = self.scenario_set.scenarios[i]
            try:
                road = set_road(self.scenario_set, sc, self.config.path_resolution)
            except GeometryError as exc:
                raise ScenarioError(
                    f"{self.scenario_set.root / 'manifest.json'}: scenario {sc.id!r} field 'goal.lane' = "
                    f"{sc.goal.lane!r}: {exc}"
                ) from None
            self._roads[i] = road
        return road

    def scenario_of(self, e: int) -> Scenario:
        return self.scenario_set.scenarios[int(self.scenario[e])]

    # ------------------------------------------------------------ episodes
    def choose(self, options: dict, rng: np.random.Generator) -> int:
        """The scenario (set index) of a new episode: ``options["scenario"]`` (of the pool; of another
        split only with ``options["any_split"]``), else one drawn from the pool with ``rng``."""
        if "scenario" not in options:
            if self.pool_p is not None:
                return int(self.pool_index[int(rng.choice(len(self.pool), p=self.pool_p))])
            return int(self.pool_index[int(rng.integers(len(self.pool)))])
        sc = self.scenario_set.by_id(options["scenario"])
        if not options.get("any_split", False) and sc not in self.pool:
            raise ScenarioError(
                f"{self.scenario_set.root / 'manifest.json'}: scenario {sc.id!r} is in split {sc.split!r}, this env "
                f"draws from split {self.split!r}; pass options={{'scenario': ..., 'any_split': True}} "
                "to use it anyway"
            )
        return self.index[sc.id]

    def start(self, e: int, i: int, rng: np.random.Generator | None = None) -> None:
        """Env ``e`` begins an episode of scenario ``i`` (set index). With ``rng`` (a drawn scenario)
        and :attr:`mid_start` > 0, that share of episodes starts part-way along the route
        (:meth:`set_mid_start`)."""
        sc = self.scenario_set.scenarios[i]
        road = self.road(i)
        if not self.reactive:
            self.source.start(np.array([i]))
        self.core.reset(e, road, sc.ego.s, sc.ego.speed, sc.goal.heading_tolerance)
        if sc.recorded is not None:
            self._start_recorded(e, sc, road)
        self.scenario[e] = i
        self.step_index[e] = 0
        if rng is not None and self.mid_start > 0 and rng.random() < self.mid_start:
            self._start_midway(e, sc, road, rng)
        if self.reactive:
            self.source.begin(e, i)

    def _start_recorded(self, e: int, sc: Scenario, road) -> None:
        """A CommonRoad scenario: the planning problem's exact start, its goal region; with
        ``goal_check="strict"`` also its time and speed windows."""
        ego = sc.ego
        self.core.reset_pose(e, road, ego.x, ego.y, ego.heading, ego.speed)
        self._set_goal_region(e, sc)

    def _set_goal_region(self, e: int, sc: Scenario) -> None:
        task = sc.recorded
        strict = self.config.goal_check == "strict"
        dt = self.config.step_length
        area = self._goal_regions.get(sc.id)
        if area is None:  # built and prepared once per scenario
            area = self._goal_regions[sc.id] = goal_region(task)
            shapely.prepare(area)
        self.core.set_goal_region(
            e,
            area,
            (task.time_steps[0] * dt, task.time_steps[1] * dt) if strict else None,
            task.speed if strict else None,
        )

    def restore_goal_regions(self) -> None:
        """Give every env the goal region of the scenario it is in: after its arrays were put back (an exact
        resume), since the regions are geometry, derived from the scenario rather than saved."""
        for e, i in enumerate(self.scenario.tolist()):
            sc = self.scenario_set.scenarios[i]
            if sc.recorded is not None:
                self._set_goal_region(e, sc)
            else:
                self.core.goal_area[e] = None

    #: a mid-route start's speed is at most this [m/s], and at most what keeps v^2 * curvature below
    #: :attr:`MID_START_LATERAL` [m/s^2]
    MID_START_SPEED, MID_START_LATERAL = 10.0, 4.0

    def _start_midway(self, e: int, sc: Scenario, road, rng: np.random.Generator) -> None:
        """Put env ``e``'s ego at a uniform arc length between its start and the goal stretch, moving
        along the path (speed, steering from the path's curvature) at the time an average speed of
        3-8 m/s would have brought it there; the targets are at that time too. The heading
        observation keeps the start lane's heading."""
        s0, s1 = float(sc.ego.s), float(road.goal_s[0]) - 1.0
        if s1 <= s0 + 1.0:
            return
        s = rng.uniform(s0, s1)
        step = int((s - s0) / rng.uniform(3.0, 8.0) / self.config.step_length)
        step = min(step, int(self.config.time_out / self.config.step_length) - 100)
        if step <= 0:
            return
        core = self.core
        kappa = float(np.interp(s, np.arange(len(road.curvature)) * road.ds, road.curvature))
        v_max = min(self.MID_START_SPEED, np.sqrt(self.MID_START_LATERAL / max(abs(kappa), 1e-6)))
        yaw0 = core.yaw0[e]
        core.reset(e, road, s, rng.uniform(0.0, v_max), sc.goal.heading_tolerance)
        p = core.params
        core.x[e, 2] = np.clip(np.arctan(p.wheelbase * kappa), -p.steer_max, p.steer_max)
        core.yaw0[e] = yaw0
        core.t[e] = step * self.config.step_length
        self.step_index[e] = step

    @property
    def reactive(self) -> bool:
        """The targets answer the ego (``EnvConfig.traffic="reactive"``, :mod:`env.targets.reactive`)."""
        return getattr(self.source, "reactive", False)

    def windows(self, idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The targets' look-ahead windows of envs ``idx`` (default: all) at their current steps:
        states (E', N+1, M, 4) and presence (E', N+1, M)."""
        idx = np.arange(self.n) if idx is None else idx
        if self.reactive:
            return self.source.env_windows(idx)
        return self.source.windows(self.scenario[idx], self.step_index[idx])

    def ego_poses(self) -> np.ndarray:
        """(E, 4) every ego's centre [x, y] [m], speed [m/s] and heading [rad]."""
        x, b = self.core.x, self.core.params.b
        return np.stack([x[:, 0] + b * np.cos(x[:, 4]), x[:, 1] + b * np.sin(x[:, 4]), x[:, 3], x[:, 4]], axis=1)

    def first_obs(self, idx: np.ndarray) -> np.ndarray:
        """(E', 129) observations of the envs ``idx`` at the start of their episodes."""
        s = self.scenario[idx]
        states, present = self.windows(idx)
        obs = self.core.observe(states, present, self.source.sizes(s), first=True, idx=idx).obs
        drop, _ = self.curriculum.drop(None)
        self.dropped[idx] = drop
        return LAYOUT.drop_future(obs, drop)

    # ------------------------------------------------------------ stepping
    def step(self, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, StepInfo]:
        """Every env one step with checked actions (E, A): observations (E, 129) float32, rewards
        (E,) float64, outcome codes (E,) and the step's info as arrays (no env is restarted here)."""
        core = self.core
        core.apply(act)
        self.step_index += 1
        s = self.scenario
        if self.reactive:  # SUMO one step, each ego at its new pose: the targets answer it
            self.source.advance(self.ego_poses())
        states, present = self.windows()
        drop, psi = self.curriculum.drop(act, speed=core.x[:, 3])
        res = core.observe(states, present, self.source.sizes(s), bonus=psi)
        self.dropped[:] = drop
        obs = LAYOUT.drop_future(res.obs, drop)
        pred = np.clip(act[:, 2], -1, 1).astype(np.float64) if self._pred else None
        return obs, res.total, res.code, StepInfo(res.terms, res.bonus, self.dropped.copy(), pred, res.code)

    def info_dicts(self, info: StepInfo) -> list[dict]:
        """One info dict per env: every reward term by name, ``dropped`` (N,) bools, curriculum 2's
        ``pred``; where an episode ended also ``outcome``, ``is_success`` and ``scenario``."""
        infos = [reward.info(row, b) for row, b in zip(info.terms.tolist(), info.bonus.tolist(), strict=True)]
        for e, d in enumerate(infos):
            d["dropped"] = info.dropped[e].copy()
        if info.pred is not None:
            for d, p in zip(infos, info.pred.tolist(), strict=True):
                d["pred"] = p
        code = info.code
        for e in np.flatnonzero(code).tolist():
            d = infos[e]
            d["outcome"] = OUTCOMES[code[e]]
            d["is_success"] = d["outcome"] == "goal"
            d["scenario"] = self.scenario_of(e).id
        return infos

    # ------------------------------------------------------------ curriculum hooks
    def set_mid_start(self, share: float) -> None:
        """The share of drawn episodes (not ``options["scenario"]`` resets) that start part-way
        along the route, for training only (``TrainConfig.mid_start``; a deviation from the
        paper, whose ego always starts in its start lane, at its scenario's speed)."""
        if not 0.0 <= float(share) < 1.0:
            raise ValueError(f"mid_start must be in [0, 1), got {share}")
        if share > 0 and self.reactive:
            raise ValueError("mid_start needs traffic='replay': reactive targets start at their scenario's frame 0")
        self.mid_start = float(share)

    def set_weights(self, weights: dict[str, float] | None) -> None:
        """Draw new episodes' scenarios in proportion to ``weights`` (scenario id -> weight >= 0;
        ids missing from it weigh 0) instead of uniformly; None: uniformly again. Explicit
        ``options["scenario"]`` resets are unaffected."""
        if weights is None:
            self.pool_p = None
            return
        w = np.array([float(weights.get(sc.id, 0.0)) for sc in self.pool])
        if not np.all(np.isfinite(w)) or (w < 0).any() or w.sum() <= 0:
            raise ValueError("scenario weights must be finite, >= 0 and not all 0 over the pool")
        self.pool_p = w / w.sum()

    def set_phase(self, phase: int, lead: float = 0.0, seed: int = 0) -> None:
        """Curriculum 1's phase (shared by the E envs); see :meth:`PhasedDropout.set_phase`."""
        self.curriculum.set_phase(phase, lead, seed)
