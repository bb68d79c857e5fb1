"""``junction train``: PPO with curriculum 1, curriculum 2 or none; resumable run directories.

A run directory holds ``config.json`` (resolved), ``command.txt`` (the exact command),
``progress.csv`` (one row per iteration), ``tb/`` (TensorBoard), ``checkpoint/`` (model,
VecNormalize statistics, state) and, once the budget is spent, ``COMPLETE``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import sys
import time
from pathlib import Path

from train.config import PAPER_ITERATIONS, PPOConfig, TrainConfig
from train.overrides import apply_overrides, parse_overrides

def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train PPO (curriculum c1, c2 or none)")
    p.add_argument("--scenarios", type=Path, help="scenario set (default: scenarios/LAYOUT, generated if missing)")
    p.add_argument("--layout", choices=sorted(PAPER_ITERATIONS), default="four-way",
                   help="layout of the default scenario set (ignored with --scenarios)")
    p.add_argument("--curriculum", choices=("none", "c1", "c2"), help="default: c1")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--iterations", type=int, help="PPO iterations (default: the paper's 650 / 600)")
    budget.add_argument("--timesteps", type=int, help="env steps (rounded up to whole iterations)")
    p.add_argument("--seed", type=int, help="default: 0")
    p.add_argument("--out", type=Path, help="parent directory of run directories (default: runs)")
    p.add_argument("--name", help="run directory name (default: LAYOUT_CURRICULUM_seedS_TIME)")
    p.add_argument("--envs", type=int, help="parallel envs (default 32)")
    p.add_argument("--n-steps", type=int, help="steps per env and iteration (default 512)")
    p.add_argument("--batch-size", type=int, help="SB3 minibatch (default 2048)")
    p.add_argument("--checkpoint-every", type=int, help="iterations between checkpoints (default 10)")
    p.add_argument("--vec", choices=("batched", "workers", "subproc", "dummy"),
                   help="batched: all envs in this process (default, fastest); workers: batched envs split over "
                        "--workers processes; subproc: SB3's SubprocVecEnv, one live SUMO per env")
    p.add_argument("--workers", type=int, help="processes for --vec workers (envs split evenly)")
    p.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue a run from its checkpoint")
    p.add_argument("--threads", type=int, help="torch threads (default: all cores)")
    p.add_argument("--split", choices=("train", "fit"),
                   help="scenarios to train on: train (default), or fit = train without its val part (for tuning)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", dest="overrides",
                   help="override a config field, e.g. --set env.time_out=30 --set ppo.batch_size=2048 (repeatable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_train)


#: flags that define a run; with --resume its config.json holds them
_RUN_FLAGS = ("scenarios", "curriculum", "timesteps", "seed", "out", "name", "envs", "n_steps", "batch_size",
              "checkpoint_every", "vec", "workers", "split", "overrides")


def _config_from_args(args, layout: str) -> TrainConfig:
    ppo = PPOConfig()
    ppo = dataclasses.replace(ppo, **{k: v for k, v in {
        "n_envs": args.envs, "n_steps": args.n_steps, "batch_size": args.batch_size}.items() if v is not None})
    if args.timesteps is not None:
        iterations = max(1, -(-args.timesteps // ppo.samples_per_iteration))
    else:
        iterations = args.iterations or PAPER_ITERATIONS[layout]
    kw = {"checkpoint_every": args.checkpoint_every} if args.checkpoint_every else {}
    if args.vec:
        kw["vec"] = args.vec
    if args.workers:
        kw["workers"] = args.workers
    if args.split:
        kw["split"] = args.split
    cfg = TrainConfig(curriculum=args.curriculum or "c1", iterations=iterations, seed=args.seed or 0, ppo=ppo, **kw)
    return apply_overrides(cfg, parse_overrides(args.overrides))


def default_scenarios(layout: str) -> Path:
    """``scenarios/LAYOUT``, generated with the paper's defaults if missing."""
    from generate.sampling import default_settings
    from generate.writer import generate_set

    root = Path("scenarios") / layout
    if not (root / "manifest.json").exists():
        print(f"generating the default {layout} scenario set in {root} ...", file=sys.stderr)
        generate_set(default_settings(layout), root, force=True)
    return root


def run_train(args: argparse.Namespace) -> int:
    from generate.scenario import ScenarioError, load_scenario_set

    try:
        if args.resume:
            run_dir = args.resume
            ignored = [f"--{k.replace('_', '-')}" for k in _RUN_FLAGS if getattr(args, k) is not None]
            if ignored:
                raise ValueError(f"with --resume the run's config.json decides; drop {' '.join(ignored)} "
                                 "(only --iterations, --threads and --no-progress apply)")
            cfg = TrainConfig.load(run_dir / "config.json")
            if args.iterations is not None:  # extend (or shorten) the budget of a resumed run
                cfg = dataclasses.replace(cfg, iterations=args.iterations)
                cfg.save(run_dir / "config.json")
            scenarios = Path(json.loads((run_dir / "run.json").read_text())["scenarios"])
        else:
            scenarios = args.scenarios or default_scenarios(args.layout)
            layout = load_scenario_set(scenarios).layout.kind
            cfg = _config_from_args(args, layout)
            name = args.name or f"{layout}_{cfg.curriculum}_seed{cfg.seed}_{time.strftime('%Y%m%d-%H%M%S')}"
            run_dir = (args.out or Path("runs")) / name
            if (run_dir / "progress.csv").exists() or (run_dir / "checkpoint").exists():
                print(f"junction train: error: {run_dir} holds a run; pick another --name or use --resume",
                      file=sys.stderr)
                return 2
            run_dir.mkdir(parents=True, exist_ok=True)  # a directory left by a run stopped before its
            cfg.save(run_dir / "config.json")  # first iteration is simply reused
            run_info = {"scenarios": str(Path(scenarios).resolve()), "layout": layout}
            (run_dir / "run.json").write_text(json.dumps(run_info) + "\n")
        with (run_dir / "command.txt").open("a") as f:
            f.write(shlex.join(["junction", *sys.argv[1:]]) + "\n")
        return train(run_dir, cfg, scenarios, resume=bool(args.resume), progress=not args.no_progress,
                     threads=args.threads)
    except (ScenarioError, ValueError, FileNotFoundError) as exc:
        print(f"junction train: error: {exc}", file=sys.stderr)
        return 2


def build_model(cfg: TrainConfig, venv, tb_dir: Path):
    import torch
    from stable_baselines3 import PPO

    p = cfg.ppo
    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[p.activation]
    arch = [p.hidden_units] * p.hidden_layers
    return PPO(
        "MlpPolicy", venv, n_steps=p.n_steps, batch_size=min(p.batch_size, p.samples_per_iteration),
        n_epochs=p.n_epochs, gamma=p.gamma,
        gae_lambda=p.gae_lambda, clip_range=p.clip_range, learning_rate=p.learning_rate, ent_coef=p.ent_coef,
        vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm, seed=cfg.seed, verbose=0, device="cpu",
        tensorboard_log=str(tb_dir),
        policy_kwargs={"net_arch": {"pi": arch, "vf": arch}, "activation_fn": activation,
                       "log_std_init": p.log_std_init, "ortho_init": p.ortho_init},
    )


def train(run_dir: Path, cfg: TrainConfig, scenarios: Path, resume: bool = False, progress: bool = True,
          threads: int | None = None) -> int:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from train.callbacks import CHECKPOINT, TrainingMonitor, checkpoint_dir, save_checkpoint
    from train.config import c1_phase
    from train.envs import make_vec_env
    from train.normalize import MaskedVecNormalize

    p = cfg.ppo
    venv = make_vec_env(scenarios, p.n_envs, cfg.curriculum, cfg.env, cfg.c2, split=cfg.split, vec=cfg.vec,
                        workers=cfg.workers)
    import torch

    torch.set_num_threads(threads or os.cpu_count() or 1)
    start_iteration = 0
    try:
        if resume:
            ck = checkpoint_dir(run_dir)
            if not (ck / "state.json").exists():
                raise FileNotFoundError(f"no checkpoint to resume in {ck}")
            state = json.loads((ck / "state.json").read_text())
            venv = VecNormalize.load(str(ck / "vecnormalize.pkl"), venv)
            model = PPO.load(ck / "model.zip", env=venv, device="cpu")
            model.num_timesteps = state["timesteps"]
            start_iteration = state["iteration"]
        else:
            norm_cls = MaskedVecNormalize if p.mask_unobserved else VecNormalize
            venv = norm_cls(venv, norm_obs=p.norm_obs, norm_reward=p.norm_reward, clip_obs=p.clip_obs, gamma=p.gamma)
            model = build_model(cfg, venv, run_dir / "tb")
        if cfg.curriculum == "c1":  # SB3 resets the envs before the first callback: set the phase now
            venv.env_method("set_phase", c1_phase(min(start_iteration, cfg.iterations - 1), cfg.iterations,
                                                  cfg.c1_phase_shares))
        monitor = TrainingMonitor(run_dir, cfg, start_iteration, progress=progress)
        remaining = (cfg.iterations - start_iteration) * p.samples_per_iteration
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=monitor, reset_num_timesteps=not resume,
                        tb_log_name="ppo", progress_bar=False)
            monitor.finish()
        model.num_timesteps = monitor.iteration * p.samples_per_iteration  # whole iterations only
        save_checkpoint(run_dir, model, monitor.iteration, monitor.phase)
        if monitor.stop_requested and monitor.iteration < cfg.iterations:
            print(f"\n{monitor.stop_requested}: saved the checkpoint after iteration {monitor.iteration} in "
                  f"{run_dir / CHECKPOINT}; continue with: junction train --resume {run_dir}", file=sys.stderr)
            return 130 if monitor.stop_requested == "SIGINT" else 143
        (run_dir / "COMPLETE").write_text(f"{monitor.iteration} iterations\n")
        print(f"finished {monitor.iteration} iterations; run directory {run_dir}")
        return 0
    finally:
        venv.close()
