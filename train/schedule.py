"""Curriculum 1's schedule for a user's own stable-baselines3 loop: :class:`CurriculumCallback`.

``junction train`` advances curriculum 1's phases itself (:class:`train.callbacks.TrainingMonitor`).
In a loop of your own, the env stays in the phase it was made with (phase 0: every future state
observed) unless something calls its ``set_phase``; this callback does, from the budget
``model.learn(total_timesteps=...)`` is given, with the same functions as ``junction train``
(:func:`train.config.c1_phase`, :func:`train.config.c1_lead`)::

    model.learn(total_timesteps, callback=CurriculumCallback())

Curriculum 2 needs no schedule (the agent's ``pred`` chooses the dropout every step) and standard
PPO (``none``) has none, so for both the callback does nothing; it can be passed whatever the
curriculum.
"""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback

from train.config import TrainConfig, c1_lead, c1_phase


class CurriculumCallback(BaseCallback):
    """Sets curriculum 1's phase (and ramp share) at the start of every rollout.

    An iteration is one rollout of ``n_steps x n_envs`` samples; the budget is the number of
    iterations ``learn`` runs (SB3's ``_total_timesteps``, which counts the steps of earlier
    ``learn`` calls when ``reset_num_timesteps=False``), unless ``total_timesteps`` is given.
    Phase ``p`` covers the ``p``-th share of the budget (``shares``, default a fifth each); with
    ``ramp`` > 0 the future state a change drops is dropped already in k / (ramp + 1) of the steps
    of the k-th of the ``ramp`` iterations before it (``TrainConfig.c1_ramp``; 0 is the paper's
    hard switch).

    Args:
        total_timesteps: the budget in env steps the phases span (None: the one ``learn`` runs).
        shares: each phase's share of the budget (five, summing to 1).
        ramp: iterations of ramp before each phase change.
        seed: seed of the ramp's draws (each iteration draws from ``seed * 1_000_003 + iteration``,
            as ``junction train`` does).
    """

    def __init__(
        self,
        total_timesteps: int | None = None,
        shares: tuple[float, ...] = TrainConfig.c1_phase_shares,
        ramp: int = TrainConfig.c1_ramp,
        seed: int = 0,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        TrainConfig(c1_phase_shares=tuple(shares), c1_ramp=ramp, seed=seed)  # the config's checks
        if total_timesteps is not None and total_timesteps < 1:
            raise ValueError(f"total_timesteps must be >= 1, got {total_timesteps}")
        self.total_timesteps, self.shares, self.ramp, self.seed = total_timesteps, tuple(shares), ramp, seed
        self.phase: int | None = None  # the phase set last (None: curriculum 1 not in use, or not yet)
        self.lead = 0.0
        self._active = False

    @property
    def samples_per_iteration(self) -> int:
        return self.model.n_steps * self.model.n_envs

    @property
    def iterations(self) -> int:
        """The budget in whole iterations (rounded up, as SB3's ``learn`` runs whole rollouts)."""
        total = self.total_timesteps or self.model._total_timesteps
        return max(1, -(-total // self.samples_per_iteration))

    def _on_training_start(self) -> None:
        curricula = self.training_env.get_attr("curriculum")
        self._active = curricula[0].name == "c1"
        if self._active:
            self._set()

    def _on_rollout_start(self) -> None:
        if self._active:
            self._set()

    def _set(self) -> None:
        iteration = self.num_timesteps // self.samples_per_iteration
        phase = c1_phase(iteration, self.iterations, self.shares, floor=self.phase or 0)
        lead = c1_lead(iteration, self.iterations, self.shares, self.ramp, phase)
        if (phase, lead) != (self.phase, self.lead):
            self.training_env.env_method("set_phase", phase, lead=lead, seed=self.seed * 1_000_003 + iteration)
            if self.verbose and phase != self.phase:
                print(f"curriculum 1: phase {phase} from iteration {iteration} of {self.iterations}")
        self.phase, self.lead = phase, lead

    def _on_step(self) -> bool:
        return True
