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


def _c1_schedule(cfg: TrainConfig, iterations: int, floor: int, start: int, stop: int) -> list[tuple[int, float]]:
    """(phase, ramp share) of iterations ``start .. stop - 1`` of a ``iterations`` budget, as
    :class:`train.callbacks.TrainingMonitor` sets them; past the budget, the last phase (an extended run
    stays in it)."""
    out = []
    for i in range(start, stop):
        if i >= iterations:
            out.append((len(cfg.c1_phase_shares) - 1, 0.0))
            continue
        phase = c1_phase(i, iterations, cfg.c1_phase_shares, floor=floor)
        out.append((phase, c1_lead(i, iterations, cfg.c1_phase_shares, cfg.c1_ramp, phase) if cfg.c1_ramp else 0.0))
    return out


def _phase_starts(cfg: TrainConfig, iterations: int) -> list[int]:
    """The first iteration of phases 1..N under a budget (``iterations`` for a phase never reached)."""
    shares = cfg.c1_phase_shares
    return [
        next((i for i in range(iterations) if c1_phase(i, iterations, shares) >= p), iterations)
        for p in range(1, len(shares))
    ]


def c1_rebudget_change(cfg: TrainConfig, iterations: int, done: int, phase: int) -> str | None:
    """What a new budget of ``iterations`` changes for curriculum 1's remaining iterations of a run with
    config ``cfg`` that has completed ``done`` iterations in ``phase``: None if nothing (another
    curriculum, the same budget, or a run that stays in its last phase either way), else a sentence
    naming the old and new phase starts and the first iteration that would see another phase or ramp."""
    if cfg.curriculum != "c1" or iterations == cfg.iterations or iterations < done:
        return None
    floor = max(phase, 0)
    old = _c1_schedule(cfg, cfg.iterations, floor, done, iterations)
    new = _c1_schedule(cfg, iterations, floor, done, iterations)
    first = next((done + k for k, (a, b) in enumerate(zip(old, new, strict=True)) if a != b), None)
    if first is None:
        return None
    k = first - done
    (p_old, l_old), (p_new, l_new) = old[k], new[k]
    seen = f"phase {p_new}" + (f" (ramp share {l_new:.2f})" if l_new else "")
    was = f"phase {p_old}" + (f" (ramp share {l_old:.2f})" if l_old else "")
    fmt = ", ".join
    return (
        f"--iterations {iterations} moves curriculum 1's phase boundaries: phases 1-4 begin at iterations "
        f"{fmt(map(str, _phase_starts(cfg, cfg.iterations)))} of the run's {cfg.iterations}, at "
        f"{fmt(map(str, _phase_starts(cfg, iterations)))} of {iterations}; the run has completed {done} "
        f"iterations in phase {floor}, and iteration {first + 1} would train in {seen} instead of {was}"
    )


def refuse_c1_rebudget(run_dir, cfg: TrainConfig, iterations: int) -> None:
    """``junction train --resume RUN --iterations N`` without ``--rebudget``: refuse (a
    :class:`sumo_net.errors.UsageError`, one line) a budget that moves curriculum 1's phase boundaries.
    A checkpoint that cannot be read is left for the training to report, as before."""
    from sumo_net.errors import JunctionError, UsageError
    from train.checkpoint import read_state

    if cfg.curriculum != "c1" or iterations == cfg.iterations:
        return
    try:
        state = read_state(run_dir)
    except JunctionError:
        return
    change = c1_rebudget_change(cfg, iterations, state["iteration"], state["phase"])
    if change:
        raise UsageError(f"{run_dir}: {change}; add --rebudget to train on that schedule")
