"""State-dropout curricula (paper section IV-B) as one registry of named entries.

Each entry decides, per step, which of the N future target states the observation keeps, and
whether the action carries a third component ``pred`` (curriculum 2). Dropping future state
``i`` zeroes the observation block ``targets_future_i``.

- ``none``: the paper's standard PPO; future states are always dropped.
- ``c1``:   N + 1 phases; in phase p the last p future states are dropped (Algorithm 1).
- ``c2``:   ``pred`` in [-1, 1]; for i = 1..N, if pred >= kappa_i future state i is dropped and
            psi_i is added to the reward (Algorithm 2). kappa and psi strictly decrease in i.
            With ``C2Config.psi_min_speed`` set (a deviation, off by default) psi is added only on
            steps where the ego drives forward at least that fast.

At evaluation (``evaluation=True``) every method sees no future state; curriculum 2's ``pred``
is still reported, as a confidence score.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from env.task.reward import while_moving
from sumo_net.config_io import is_finite_number

N = 4


#: curriculum 2's thresholds until round 28, evenly spaced over pred's range (see C2Config.kappa)
EVEN_KAPPA = (0.75, 0.25, -0.25, -0.75)


@dataclass(frozen=True)
class C2Config:
    """Curriculum 2 thresholds and bonuses. The paper gives neither (only eqs. 1-2: both strictly
    decrease in i), and CommonRoad-RL has no curriculum 2, so both are choices of this project."""

    # pred >= kappa_i drops future state i. Evenly spaced over pred's range (EVEN_KAPPA)
    # until round 28: there the agents' pred drifted to 0.5-0.7, below kappa_1, so they trained with
    # future state 1 in view and were tested without it (docs/results.md items 41, 52, 53); with kappa_1
    # = 0.25 the same drift drops every state, as at test. ``--set c2.kappa=0.75,0.25,-0.25,-0.75``
    # restores the old thresholds.
    kappa: tuple[float, ...] = (0.25, 0.0, -0.25, -0.75)
    psi: tuple[float, ...] = (0.4, 0.3, 0.2, 0.1)  # reward for dropping future state i (per step)
    #: None: psi is paid on every step (the paper's constant bonus). A speed > 0 [m/s]: psi is paid only
    #: on steps where the ego's signed speed is at least this, so that neither standing nor reversing
    #: earns it (a deviation from the paper, for the ablation of docs/results.md item 44).
    psi_min_speed: float | None = None

    def __post_init__(self) -> None:
        for name in ("kappa", "psi"):
            v = getattr(self, name)
            if len(v) != N:
                raise ValueError(f"curriculum 2: {name} needs {N} values, got {len(v)}: {v}")
            if any(not (a > b) for a, b in itertools.pairwise(v)):
                raise ValueError(f"curriculum 2: {name} must be strictly decreasing in i (paper eqs. 1-2), got {v}")
        v = self.psi_min_speed
        if v is not None and not (is_finite_number(v) and v > 0):
            raise ValueError(f"curriculum 2: psi_min_speed must be None or a finite speed > 0 [m/s], got {v!r}")


class Curriculum:
    """Base: which future states to drop; ``action_dim`` 2 unless it reads ``pred``."""

    name = "base"
    action_dim = 2

    def __init__(self, evaluation: bool = False):
        self.evaluation = evaluation

    def drop(self, action: np.ndarray | None, speed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(E, N) bools of future states to drop and (E,) reward bonus, for actions (E, A) or
        None at reset; ``speed`` (E,) is the ego's signed speed after the action (read by curriculum
        2's ``psi_min_speed`` only)."""
        raise NotImplementedError

    def set_phase(self, phase: int, lead: float = 0.0, seed: int = 0) -> None:
        """Only curriculum 1 has phases."""
        raise TypeError(f"curriculum {self.name!r} has no phases")

    def _all(self, e: int) -> tuple[np.ndarray, np.ndarray]:
        return np.ones((e, N), dtype=bool), np.zeros(e)


class NoCurriculum(Curriculum):
    name = "none"

    def drop(self, action, speed=None):
        return self._all(1 if action is None else len(action))


class PhasedDropout(Curriculum):
    """Curriculum 1: the phase is set from outside (``set_phase``) on a training schedule."""

    name = "c1"
    phases = N + 1

    def __init__(self, evaluation: bool = False, phase: int = 0):
        super().__init__(evaluation)
        self.phase, self.lead, self._rng = 0, 0.0, None
        self.set_phase(phase)

    def set_phase(self, phase: int, lead: float = 0.0, seed: int = 0) -> None:
        """Phase ``phase``; with ``lead`` > 0 (the ramp before a phase change, ``c1_ramp``), the next
        future state to go (``N - phase``) is dropped already in that share of the steps, drawn
        per env and step from a generator seeded with ``seed``."""
        if not 0 <= int(phase) <= N:
            raise ValueError(f"curriculum 1 phase must be in [0, {N}], got {phase}")
        if not 0.0 <= float(lead) < 1.0 or (lead > 0 and int(phase) == N):
            raise ValueError(f"curriculum 1 lead must be in [0, 1) and 0 in the last phase, got {lead} in {phase}")
        self.phase, self.lead = int(phase), float(lead)
        self._rng = np.random.default_rng(seed) if self.lead > 0 else None

    def drop(self, action, speed=None):
        e = 1 if action is None else len(action)
        if self.evaluation:
            return self._all(e)
        i = np.arange(1, N + 1)
        mask = np.broadcast_to(i >= N - self.phase + 1, (e, N)).copy()  # Algorithm 1: drop N - phase + 1 .. N
        if self._rng is not None:
            mask[:, N - self.phase - 1] = self._rng.random(e) < self.lead  # future state N - phase, early
        return mask, np.zeros(e)


class PredictedDropout(Curriculum):
    """Curriculum 2: the agent's ``pred`` chooses the dropout and earns psi."""

    name = "c2"
    action_dim = 3

    def __init__(self, evaluation: bool = False, config: C2Config | None = None):
        super().__init__(evaluation)
        self.config = config or C2Config()
        self.kappa = np.asarray(self.config.kappa)
        self.psi = np.asarray(self.config.psi)

    def drop(self, action, speed=None):
        if action is None:  # reset: no pred yet
            return (np.ones((1, N), dtype=bool) if self.evaluation else np.zeros((1, N), dtype=bool)), np.zeros(1)
        pred = np.clip(action[:, 2], -1.0, 1.0)
        mask = pred[:, None] >= self.kappa[None, :]
        if self.evaluation:
            return np.ones_like(mask), np.zeros(len(action))
        bonus = (mask * self.psi).sum(axis=1)
        if self.config.psi_min_speed is not None:
            if speed is None:
                raise ValueError("curriculum 2 with psi_min_speed needs the ego's speed in drop()")
            bonus = while_moving(bonus, speed, self.config.psi_min_speed)
        return mask, bonus


CURRICULA: dict[str, type[Curriculum]] = {"none": NoCurriculum, "c1": PhasedDropout, "c2": PredictedDropout}


def make_curriculum(name: str, evaluation: bool = False, c2: C2Config | None = None, **kwargs) -> Curriculum:
    """The registry entry ``name``; ``c2`` configures curriculum 2 (ignored by the others)."""
    try:
        cls = CURRICULA[name]
    except KeyError:
        raise ValueError(f"unknown curriculum {name!r}; choose one of {sorted(CURRICULA)}") from None
    if name == "c2" and c2 is not None:
        kwargs["config"] = c2
    return cls(evaluation=evaluation, **kwargs)


def resolve_curriculum(curriculum: str | Curriculum, evaluation: bool) -> Curriculum:
    """A registry name or an instance, whose ``evaluation`` flag must agree with the env's."""
    if not isinstance(curriculum, Curriculum):
        return make_curriculum(curriculum, evaluation)
    if curriculum.evaluation != evaluation:
        raise ValueError(
            f"curriculum {curriculum.name!r} was made with evaluation={curriculum.evaluation}, "
            f"the env with evaluation={evaluation}"
        )
    return curriculum
