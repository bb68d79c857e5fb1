"""Where target states come from: one interface, two sources.

The engine (:mod:`env.adapters.adapter`) reads targets only through :class:`TargetSource`; scenarios
are named by their index in the set's ``scenarios`` list and time by the ego's step count in
the episode:

- :class:`BankSource`: the trajectory bank (:mod:`env.targets.trajectories`), which SUMO fills once per
  scenario, lazily on the scenario's first episode, through the code path of a live episode, and
  which is cached on disk beside the set. Any number of envs, in any number of objects, in one
  process.
- :class:`LiveSource`: a running SUMO simulation (:class:`env.targets.traffic.SumoTraffic`), one episode
  at a time and stepping forwards only; for replay in sumo-gui, and for a later mode in which
  targets react to the ego. libsumo allows one such source per process.

Both give the same windows bit for bit (``tests/test_targets.py``).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from env.targets.reactive import ReactiveSource, reactive_error
from env.targets.traffic import RecordedTraffic, SumoTraffic
from env.targets.trajectories import TrajectoryBank, shared_bank
from env.task.config import EnvConfig
from generate.scenario import ScenarioSet


class TargetSource(Protocol):
    """The targets of E environments, each in an episode of one scenario."""

    def start(self, scenario_index: np.ndarray) -> None:
        """Episodes of scenarios ``scenario_index`` (E',) begin (at step 0)."""

    def windows(self, scenario_index: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (E, N+1, M, 4) [x, y, v, heading], now first, and presence (E, N+1, M) of the
        targets of scenarios ``scenario_index`` (E,) at ego steps ``step`` (E,)."""

    def sizes(self, scenario_index: np.ndarray) -> np.ndarray:
        """(E, M, 2) target [length, width] [m] of scenarios ``scenario_index`` (0 for empty slots)."""

    def close(self) -> None:
        """Release what the source holds (safe twice)."""


class BankSource:
    """Targets read out of the set's trajectory bank (shared by every env of the set in this process).

    Args:
        scenario_set: the set.
        config: the env's config.
        cache: keep the bank on disk in ``<set>/.cache`` (see :mod:`env.targets.trajectories`).
        api: the SUMO API that fills the bank.
    """

    live = False

    def __init__(self, scenario_set: ScenarioSet, config: EnvConfig, cache: bool = True, api: str = "libsumo"):
        self.scenario_set, self.config, self.cache, self.api = scenario_set, config, cache, api
        self._bank: TrajectoryBank | None = None

    @property
    def bank(self) -> TrajectoryBank:
        """The bank, looked up (or loaded from its cache) on first use, not at construction."""
        if self._bank is None:
            self._bank = shared_bank(self.scenario_set, self.config, cache=self.cache, api=self.api)
        return self._bank

    def prepare(self, scenario_index, progress=None) -> None:
        """Fill the bank for these scenarios now, in one SUMO run, and write its cache."""
        self.bank.fill(scenario_index, progress=progress)

    def start(self, scenario_index: np.ndarray) -> None:
        bank = self.bank
        if not bank.filled[scenario_index].all():
            bank.fill(scenario_index, save=False)  # one new scenario at a time: saved at close or when complete

    def windows(self, scenario_index: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._bank.windows(scenario_index, step)

    def sizes(self, scenario_index: np.ndarray) -> np.ndarray:
        return self._bank.sizes[scenario_index]

    def close(self) -> None:
        if self._bank is not None:
            self._bank.save()


class LiveSource:
    """Targets of one episode at a time in a running SUMO simulation (E = 1).

    ``windows`` must be asked for the current step or the next one (SUMO then advances one step).
    SUMO starts at the first ``start``, never at construction.

    Args:
        scenario_set: the set.
        config: the env's config.
        api: ``libsumo`` or ``traci``; sumo_binary: traci's binary (``sumo`` or ``sumo-gui``).
    """

    live = True

    def __init__(
        self,
        scenario_set: ScenarioSet,
        config: EnvConfig,
        api: str = "libsumo",
        sumo_binary: str = "sumo",
        extra_args: tuple[str, ...] = (),
    ):
        self.scenario_set = scenario_set
        kind = RecordedTraffic if scenario_set.recorded else SumoTraffic  # CommonRoad: moved along the tracks
        self.traffic = kind(
            scenario_set.net_file,
            config.max_targets,
            config.lookahead,
            config.step_length,
            api=api,
            sumo_binary=sumo_binary,
            extra_args=extra_args,
        )
        self._scenario = -1
        self._step = 0
        self._sizes = np.zeros((1, config.max_targets, 2))

    def start(self, scenario_index: np.ndarray) -> None:
        if len(scenario_index) != 1:
            raise ValueError(f"a live SUMO source runs one episode at a time, got {len(scenario_index)} scenarios")
        i = int(scenario_index[0])
        self.traffic.load(self.scenario_set.scenarios[i])
        self._scenario, self._step = i, 0
        lengths, widths = self.traffic.sizes
        self._sizes[0, :, 0], self._sizes[0, :, 1] = lengths, widths

    def windows(self, scenario_index: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = int(step[0])
        if (
            len(scenario_index) != 1
            or int(scenario_index[0]) != self._scenario
            or k not in (self._step, self._step + 1)
        ):
            raise ValueError(
                f"live SUMO is at step {self._step} of scenario {self._scenario}; it cannot give "
                f"scenarios {np.asarray(scenario_index).tolist()} at steps {np.asarray(step).tolist()}"
            )
        if k == self._step + 1:
            self.traffic.advance()
            self._step = k
        states, present = self.traffic.window()
        return states[None], present[None]

    def sizes(self, scenario_index: np.ndarray) -> np.ndarray:
        return self._sizes

    @property
    def running(self) -> bool:
        return self.traffic.running

    def close(self) -> None:
        self.traffic.close()
        self._scenario = -1


def make_source(
    kind: str, scenario_set: ScenarioSet, config: EnvConfig, api: str = "libsumo", n_envs: int = 1, cache: bool = True
) -> BankSource | LiveSource | ReactiveSource:
    """``"bank"`` (the default of every env) or ``"live"``; with ``config.traffic="reactive"`` a
    :class:`env.targets.reactive.ReactiveSource` of ``n_envs`` envs (``kind`` must then be ``"bank"``, the
    default: reactive targets are always a live simulation)."""
    if config.traffic == "reactive":
        why = reactive_error(scenario_set)
        if why:
            raise ValueError(why)
        if kind != "bank":
            raise ValueError(f"targets={kind!r} replays SUMO; with traffic='reactive' leave targets at its default")
        return ReactiveSource(scenario_set, config, n_envs, api=api)
    if n_envs != 1 and kind == "live":
        raise ValueError(f"a live SUMO source runs one env, got n_envs={n_envs}")
    if kind == "bank":
        return BankSource(scenario_set, config, cache=cache, api=api)
    if kind == "live":
        return LiveSource(scenario_set, config, api=api)
    raise ValueError(f"targets must be 'bank' or 'live', got {kind!r}")
