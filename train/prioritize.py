"""Failure-weighted scenario sampling for training (``oversample_failures``; off by default).

A deviation from the paper, which draws training scenarios uniformly: a share of the episodes is drawn
in proportion to each scenario's recent failure rate, so that a goal direction a run is losing is
trained on more often. Evaluation is never weighted.
"""

from __future__ import annotations

import numpy as np


class FailureSampler:
    """Per-scenario failure rates as an exponential average over the scenario's own episodes; a
    scenario not yet seen counts as failed.

    Args:
        pool: the ids of the training scenarios.
        share: the share of episodes drawn by failure rate, in [0, 1); the rest are drawn uniformly.
        rate: the weight of a scenario's newest episode in its average.
    """

    def __init__(self, pool: list[str], share: float, rate: float = 0.5):
        if not 0.0 <= share < 1.0:
            raise ValueError(f"oversample_failures must be in [0, 1), got {share}")
        self.ids = list(pool)
        self.index = {sid: i for i, sid in enumerate(self.ids)}
        self.share, self.rate = float(share), float(rate)
        self.failure = np.ones(len(self.ids))

    def record(self, scenario: str, success: bool) -> None:
        i = self.index.get(scenario)
        if i is not None:
            self.failure[i] += self.rate * (float(not success) - self.failure[i])

    def state(self) -> dict:
        """What a checkpoint keeps (plain JSON): the pool's ids and their failure averages."""
        return {"ids": list(self.ids), "failure": [float(x) for x in self.failure]}

    def load_state(self, state: object, where: str) -> None:
        """Restore :meth:`state`; anything that is not the same pool with averages in [0, 1] raises
        ``ValueError`` naming ``where``."""
        if not isinstance(state, dict) or state.get("ids") != self.ids:
            raise ValueError(f"{where}: the failure sampler's state is not for this run's {len(self.ids)} scenarios")
        failure = state.get("failure")
        if not isinstance(failure, list) or len(failure) != len(self.ids):
            raise ValueError(f"{where}: the failure sampler's 'failure' must list one rate per scenario")
        values = np.asarray([x if isinstance(x, int | float) and not isinstance(x, bool) else np.nan for x in failure])
        if not np.all((values >= 0.0) & (values <= 1.0)):
            raise ValueError(f"{where}: the failure sampler's rates must be numbers in [0, 1]")
        self.failure = values.astype(float)

    def weights(self) -> dict[str, float]:
        """Drawing weights over the pool (sum 1): uniform plus ``share`` in proportion to failure."""
        n = len(self.ids)
        w = np.full(n, 1.0 / n)
        total = self.failure.sum()
        if total > 0:
            w = (1.0 - self.share) * w + self.share * self.failure / total
        return dict(zip(self.ids, w.tolist(), strict=True))
