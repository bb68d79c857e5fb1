"""Training callback: per-iteration log, curriculum-1 schedule, checkpoints, threads, progress bar, signals."""

from __future__ import annotations

import signal
import time
from collections import deque
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from train.checkpoint import CHECKPOINT, checkpoint_dir, save_checkpoint, save_snapshot
from train.config import TrainConfig, c1_lead, c1_phase
from train.progress import CSV_FIELDS, DIRECTION_FIELDS, TRAIN_FIELDS, ProgressLog

__all__ = ["CHECKPOINT", "CSV_FIELDS", "TrainingMonitor", "checkpoint_dir", "save_checkpoint"]


class TrainingMonitor(BaseCallback):
    """One log row per PPO iteration; curriculum-1 phases; checkpoints; stops on SIGINT/SIGTERM.

    Args:
        run_dir: the run directory.
        cfg: the run's config.
        start_iteration: iterations the checkpoint holds (0 for a new run).
        progress: show a progress bar over whole iterations (its ETA counts rollout and update).
        start_phase: curriculum-1 phase of the checkpoint; the phase never goes below it.
        update_threads: torch threads for the PPO update.
        rollout_threads: torch threads for the policy's inference during rollouts (1: a batch of
            32 observations is too small to gain from more, and spinning OpenMP threads are
            10-20x slower when another process holds a core).
        directions: goal direction of each training scenario id, for the per-direction train
            success columns (empty without it).
    """

    def __init__(
        self,
        run_dir: Path,
        cfg: TrainConfig,
        start_iteration: int,
        progress: bool = True,
        start_phase: int = -1,
        update_threads: int = 1,
        rollout_threads: int = 1,
        directions: dict[str, str] | None = None,
    ):
        super().__init__()
        self.directions = directions or {}
        self._dir_success: dict[str, list[bool]] = {f: [] for f in DIRECTION_FIELDS}
        self.run_dir, self.cfg = run_dir, cfg
        self.iteration = start_iteration  # completed rollouts (their update runs right after)
        self._written = start_iteration  # last iteration with a log row
        self.phase = start_phase
        self.update_threads, self.rollout_threads = update_threads, rollout_threads
        self.stop_requested: str | None = None
        self.progress = progress
        self._bar = None
        self._ep_rewards: list[float] = []
        self._ep_lengths: list[int] = []
        self._ep_success: list[bool] = []
        self._preds: list[float] = []
        self._t_rollout = self._t_update = time.perf_counter()
        self._rollout_s = 0.0
        self.log = ProgressLog(run_dir, start_iteration)
        self.sampler = None  # train.prioritize.FailureSampler with cfg.oversample_failures (set by train())
        self._boundary: dict | None = None  # the state at the start of the current rollout (see save)
        self.csv_path = self.log.csv_path
        self._rewards10: deque[float] = deque(maxlen=10)
        for r in self.log.rows[-10:]:
            self._rewards10.append(float(r["mean_reward"]) if r["mean_reward"] not in ("", "nan") else np.nan)

    def _write_row(self, update_s: float) -> None:
        n = len(self._ep_rewards)
        mean_r = float(np.mean(self._ep_rewards)) if n else float("nan")
        self._rewards10.append(mean_r)
        valid = [r for r in self._rewards10 if not np.isnan(r)]
        row = {
            "iteration": self.iteration,
            "timesteps": self.iteration * self.cfg.ppo.samples_per_iteration,
            "episodes": n,
            "mean_reward": f"{mean_r:.3f}",
            "mean_reward_10": f"{np.mean(valid):.3f}" if valid else "nan",
            "success_rate": f"{np.mean(self._ep_success):.4f}" if n else "nan",
            **{f: f"{np.mean(v):.4f}" if v else "" for f, v in self._dir_success.items()},
            "mean_length": f"{np.mean(self._ep_lengths):.1f}" if n else "nan",
            "phase": self.phase if self.cfg.curriculum == "c1" else "",
            "mean_pred": f"{np.mean(self._preds):.4f}" if self._preds else "",
            "rollout_s": f"{self._rollout_s:.3f}",
            "update_s": f"{update_s:.3f}",
        }
        logged = self.model.logger.name_to_value  # SB3's values of the update just run (never dumped)
        for key in TRAIN_FIELDS:
            if f"train/{key}" in logged:
                row[key] = f"{float(logged[f'train/{key}']):.6g}"
        self.log.append(row)
        if self._bar is not None:
            self._bar.set_postfix(success=row["success_rate"], reward10=row["mean_reward_10"], refresh=False)
            self._bar.update(1)
        self._ep_rewards, self._ep_lengths, self._ep_success, self._preds = [], [], [], []
        self._dir_success = {f: [] for f in DIRECTION_FIELDS}

    # ------------------------------------------------------------ SB3 hooks
    def _on_training_start(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._request_stop)
        if self.progress:
            from tqdm import tqdm

            # one tick per whole iteration (rollout + update): the rate, and so the ETA, counts both
            self._bar = tqdm(
                total=self.cfg.iterations, initial=self.iteration, unit="it", dynamic_ncols=True, smoothing=0.1
            )

    def _snapshot_due(self) -> bool:
        return bool(self.cfg.snapshot_every) and self.iteration % self.cfg.snapshot_every == 0

    def _capture(self, model) -> dict:
        """The state at the current iteration boundary that the next iteration depends on: the
        normaliser's arrays, the failure sampler's averages and :func:`train.resume_state.capture`."""
        from stable_baselines3.common.vec_env import VecNormalize

        from train import resume_state
        from train.checkpoint import normalizer_arrays

        venv = model.get_env()
        return {
            "iteration": self.iteration,
            "normalizer": normalizer_arrays(venv) if isinstance(venv, VecNormalize) else None,
            "sampler": None if self.sampler is None else self.sampler.state(),
            "resume": resume_state.capture(model, list(self._rewards10)),
        }

    def save(self, model) -> None:
        """``model``'s checkpoint after the current iteration, and a snapshot of it when ``snapshot_every``
        says so. A stop in the middle of a rollout saves the state captured at its start (the update of the
        partial rollout never runs, so the weights are still those of that boundary). ``model`` is explicit:
        with no iteration left, ``learn`` never runs and SB3 never sets ``self.model``."""
        boundary = self._boundary
        if boundary is None or boundary["iteration"] != self.iteration:
            boundary = self._capture(model)
        save_checkpoint(
            self.run_dir,
            model,
            self.iteration,
            self.phase,
            boundary["sampler"],
            resume=boundary["resume"],
            normalizer=boundary["normalizer"],
        )
        if self._snapshot_due():
            save_snapshot(self.run_dir, self.iteration)

    def _request_stop(self, signum, frame) -> None:
        self.stop_requested = signal.Signals(signum).name

    def _on_rollout_start(self) -> None:
        now = time.perf_counter()
        ended = self.iteration > self._written  # the previous iteration's update has run
        if ended:
            self._write_row(now - self._t_update)
            self._written = self.iteration
        self._boundary = self._capture(self.model)
        if ended and (self._snapshot_due() or self.iteration % self.cfg.checkpoint_every == 0):
            self.save(self.model)
        self._set_phase()
        if self.sampler is not None:
            self.training_env.env_method("set_weights", self.sampler.weights())
        self._set_threads(self.rollout_threads)
        self._t_rollout = time.perf_counter()

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            ep = info.get("episode")
            if ep is not None:
                self._ep_rewards.append(ep["r"])
                self._ep_lengths.append(ep["l"])
                self._ep_success.append(bool(info.get("is_success", False)))
                direction = self.directions.get(info.get("scenario"))
                if direction is not None:
                    self._dir_success[f"success_{direction}"].append(bool(info.get("is_success", False)))
                if self.sampler is not None:
                    self.sampler.record(info["scenario"], bool(info.get("is_success", False)))
            if "pred" in info:
                self._preds.append(info["pred"])
        return self.stop_requested is None

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        self._rollout_s = now - self._t_rollout
        self._t_update = now
        self.iteration += 1  # the rollout is complete: SB3 runs its update whatever happens next
        self._set_threads(self.update_threads)

    def _set_threads(self, n: int) -> None:
        import torch

        if torch.get_num_threads() != n:
            torch.set_num_threads(n)

    def _set_phase(self) -> None:
        if self.cfg.curriculum != "c1":
            return
        cfg = self.cfg
        phase = c1_phase(self.iteration, cfg.iterations, cfg.c1_phase_shares, floor=self.phase)
        if cfg.c1_ramp:  # every iteration: the ramp's share, and draws seeded by (seed, iteration)
            lead = c1_lead(self.iteration, cfg.iterations, cfg.c1_phase_shares, cfg.c1_ramp, phase)
            self.training_env.env_method("set_phase", phase, lead=lead, seed=cfg.seed * 1_000_003 + self.iteration)
        elif phase != self.phase:
            self.training_env.env_method("set_phase", phase)
        self.phase = phase

    def finish(self) -> None:
        """After ``learn`` returns: the row of the last iteration, whose update has now run."""
        if self.iteration > self._written:
            self._write_row(time.perf_counter() - self._t_update)
            self._written = self.iteration

    def close(self) -> None:
        """Close the progress bar and the TensorBoard writer."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        self.log.close()
