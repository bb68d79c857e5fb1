"""Training callback: per-iteration CSV, curriculum-1 schedule, checkpoints, progress bar, signals."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import time
from collections import deque
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from train.config import TrainConfig, c1_phase

CSV_FIELDS = (
    "iteration", "timesteps", "episodes", "mean_reward", "mean_reward_10", "success_rate", "mean_length",
    "phase", "mean_pred", "rollout_s", "update_s",
)
CHECKPOINT = "checkpoint"  # directory holding model.zip, vecnormalize.pkl, state.json


def save_checkpoint(run_dir: Path, model, iteration: int, phase: int) -> None:
    """Write model, normaliser and state to ``run_dir/checkpoint`` atomically (temp dir + rename)."""
    tmp, old = run_dir / f".{CHECKPOINT}.tmp", run_dir / f".{CHECKPOINT}.old"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    model.save(tmp / "model.zip")
    env = model.get_env()
    if hasattr(env, "save"):
        env.save(str(tmp / "vecnormalize.pkl"))
    state = {"iteration": iteration, "timesteps": int(model.num_timesteps), "phase": phase}
    (tmp / "state.json").write_text(json.dumps(state) + "\n", encoding="utf-8")
    final = run_dir / CHECKPOINT
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)  # a crash before this line leaves the previous checkpoint in .checkpoint.old
    shutil.rmtree(old, ignore_errors=True)


def checkpoint_dir(run_dir: Path) -> Path:
    """The run's checkpoint, or the previous one if a crash interrupted the swap."""
    final, old = run_dir / CHECKPOINT, run_dir / f".{CHECKPOINT}.old"
    if not (final / "state.json").exists() and (old / "state.json").exists():
        return old
    return final


class TrainingMonitor(BaseCallback):
    """One CSV row per PPO iteration; sets curriculum-1 phases; checkpoints; stops on SIGINT/SIGTERM."""

    def __init__(self, run_dir: Path, cfg: TrainConfig, start_iteration: int, progress: bool = True):
        super().__init__()
        self.run_dir, self.cfg = run_dir, cfg
        self.iteration = start_iteration  # completed rollouts (their update runs right after)
        self._written = start_iteration  # last iteration with a CSV row
        self.phase = -1
        self.stop_requested: str | None = None
        self.progress = progress
        self._bar = None
        self._rewards10: deque[float] = deque(maxlen=10)
        self._ep_rewards: list[float] = []
        self._ep_lengths: list[int] = []
        self._ep_success: list[bool] = []
        self._preds: list[float] = []
        self._t_rollout = self._t_update = time.perf_counter()
        self._rollout_s = 0.0
        self.csv_path = run_dir / "progress.csv"
        self._restore_csv()

    # ------------------------------------------------------------ csv
    def _restore_csv(self) -> None:
        """Keep the rows of completed iterations only (a resumed run continues without gaps)."""
        rows = []
        if self.csv_path.exists():
            with self.csv_path.open(newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["iteration"]) <= self.iteration]
        for r in rows[-10:]:
            self._rewards10.append(float(r["mean_reward"]) if r["mean_reward"] not in ("", "nan") else np.nan)
        with self.csv_path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
            w.writeheader()
            w.writerows(rows)

    def _write_row(self, update_s: float) -> None:
        n = len(self._ep_rewards)
        mean_r = float(np.mean(self._ep_rewards)) if n else float("nan")
        self._rewards10.append(mean_r)
        valid = [r for r in self._rewards10 if not np.isnan(r)]
        row = {
            "iteration": self.iteration, "timesteps": self.num_timesteps, "episodes": n,
            "mean_reward": f"{mean_r:.3f}", "mean_reward_10": f"{np.mean(valid):.3f}" if valid else "nan",
            "success_rate": f"{np.mean(self._ep_success):.4f}" if n else "nan",
            "mean_length": f"{np.mean(self._ep_lengths):.1f}" if n else "nan",
            "phase": self.phase if self.cfg.curriculum == "c1" else "",
            "mean_pred": f"{np.mean(self._preds):.4f}" if self._preds else "",
            "rollout_s": f"{self._rollout_s:.3f}", "update_s": f"{update_s:.3f}",
        }
        with self.csv_path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=CSV_FIELDS).writerow(row)
        self.logger.record("custom/success_rate", float(row["success_rate"]) if n else float("nan"))
        self.logger.record("custom/mean_reward_10", float(row["mean_reward_10"]))
        self.logger.record("custom/phase", self.phase)
        if self._bar is not None:
            self._bar.set_postfix(it=self.iteration, success=row["success_rate"], reward10=row["mean_reward_10"])
        self._ep_rewards, self._ep_lengths, self._ep_success, self._preds = [], [], [], []

    # ------------------------------------------------------------ SB3 hooks
    def _on_training_start(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._request_stop)
        if self.progress:
            from tqdm import tqdm

            total = self.cfg.iterations * self.cfg.ppo.samples_per_iteration
            self._bar = tqdm(total=total, initial=self.num_timesteps, unit="step", unit_scale=True, dynamic_ncols=True)

    def _request_stop(self, signum, frame) -> None:
        self.stop_requested = signal.Signals(signum).name

    def _on_rollout_start(self) -> None:
        now = time.perf_counter()
        if self.iteration > self._written:  # the previous iteration's update has run
            self._write_row(now - self._t_update)
            self._written = self.iteration
            if self.iteration % self.cfg.checkpoint_every == 0:
                save_checkpoint(self.run_dir, self.model, self.iteration, self.phase)
        self._set_phase()
        self._t_rollout = now

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            ep = info.get("episode")
            if ep is not None:
                self._ep_rewards.append(ep["r"])
                self._ep_lengths.append(ep["l"])
                self._ep_success.append(bool(info.get("is_success", False)))
            if "pred" in info:
                self._preds.append(info["pred"])
        if self._bar is not None:
            self._bar.update(self.training_env.num_envs)
        return self.stop_requested is None

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        self._rollout_s = now - self._t_rollout
        self._t_update = now
        self.iteration += 1  # the rollout is complete: SB3 runs its update whatever happens next

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.close()

    def _set_phase(self) -> None:
        if self.cfg.curriculum != "c1":
            return
        phase = c1_phase(self.iteration, self.cfg.iterations, self.cfg.c1_phase_shares)
        if phase != self.phase:
            self.training_env.env_method("set_phase", phase)
            self.phase = phase

    def finish(self) -> None:
        """After ``learn`` returns: the row of the last iteration, whose update has now run."""
        if self.iteration > self._written:
            self._write_row(time.perf_counter() - self._t_update)
            self._written = self.iteration
