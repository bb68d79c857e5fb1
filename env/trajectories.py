"""Target trajectories computed by SUMO, once per scenario.

Targets never react to the ego (it is not a SUMO vehicle), and with ``sigma = 0`` SUMO is
deterministic, so the states a scenario's targets go through are a fixed function of the
scenario. :class:`TrajectoryBank` runs each scenario once in libsumo, through the very code path
:class:`env.traffic.SumoTraffic` uses for a live episode, and keeps every frame an episode can
observe (up to the time-out plus the look-ahead). A vector env then reads look-ahead windows out
of the bank with one fancy index for all its environments; tests check that this is bit for bit
what live SUMO gives.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np

from env.config import EnvConfig
from env.traffic import SumoTraffic
from generate.scenario import Scenario


def frames_needed(config: EnvConfig) -> int:
    """Frames an episode can observe: every step until the time-out, each with its look-ahead."""
    return math.ceil(config.time_out / config.step_length - 1e-9) + config.lookahead + 2


class TrajectoryBank:
    """States (S, H, M, 4), presence (S, H, M) and sizes (S, M, 2) of S scenarios' targets."""

    def __init__(self, net_file, scenarios: Iterable[Scenario], config: EnvConfig,
                 progress: Callable[[Iterable], Iterable] | None = None):
        scenarios = list(scenarios)
        self.config = config
        self.ids = [s.id for s in scenarios]
        self.index = {sid: i for i, sid in enumerate(self.ids)}
        m, h = config.max_targets, frames_needed(config)
        self.states = np.zeros((len(scenarios), h, m, 4))
        self.present = np.zeros((len(scenarios), h, m), dtype=bool)
        self.sizes = np.zeros((len(scenarios), m, 2))
        traffic = SumoTraffic(net_file, m, config.lookahead, config.step_length)
        try:
            for i, sc in enumerate(progress(scenarios) if progress else scenarios):
                traffic.load(sc)
                states, present = traffic.window()
                n0 = config.lookahead + 1
                self.states[i, :n0], self.present[i, :n0] = states, present
                for k in range(n0, h):
                    traffic.advance()
                    states, present = traffic.window()
                    self.states[i, k], self.present[i, k] = states[-1], present[-1]
                    if not present[-1].any() and traffic.sumo.simulation.getMinExpectedNumber() == 0:
                        break  # every target has left and none is pending: the later frames stay absent (zeros)
                lengths, widths = traffic.sizes
                self.sizes[i, :, 0], self.sizes[i, :, 1] = lengths, widths
        finally:
            traffic.close()

    def windows(self, scenario: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Look-ahead windows (E, N+1, M, 4) and presence of scenarios ``scenario`` at ego steps
        ``step`` (beyond the stored frames: absent)."""
        h = self.states.shape[1]
        k = step[:, None] + np.arange(self.config.lookahead + 1)
        inside = k < h
        kc = np.minimum(k, h - 1)
        s = scenario[:, None]
        return self.states[s, kc], self.present[s, kc] & inside[..., None]
