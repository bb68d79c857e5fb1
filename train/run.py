"""``junction train``: PPO with curriculum 1, curriculum 2 or none; resumable run directories.

A run directory holds ``config.json`` (resolved), ``command.txt`` (the exact command),
``progress.csv`` (one row per iteration), ``tb/`` (TensorBoard: the rows of progress.csv),
``checkpoint/`` (model, VecNormalize statistics, state: one atomic unit) and, once the budget is
spent, ``COMPLETE``.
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

from sumo_net.errors import JunctionError, UsageError
from sumo_net.jsonio import read_json
from train.checkpoint import ALLOW_PICKLE_HELP
from train.config import CURRICULA, IMPORTED_LAYOUTS, PAPER_ITERATIONS, VEC_KINDS, ConfigError, TrainConfig
from train.model import build_model
from train.overrides import apply_overrides, parse_overrides

RESUME_HELP = (
    "continue a run from its checkpoint, with the same step count, curriculum phase and normaliser; "
    "--iterations N sets a new total budget (N below the iterations already run is refused; the "
    "config is rewritten only once the checkpoint has loaded, and a COMPLETE marker is removed when "
    "N is larger). A new total that would move curriculum 1's phase boundaries for the iterations still "
    "to run is refused unless --rebudget is given; the phase never goes back, and a run extended after "
    "its last phase stays in it"
)


def _whole(low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    parse.__name__ = f"whole number >= {low}"
    return parse


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train PPO (curriculum c1, c2 or none)")
    pos, nonneg = _whole(1), _whole(0)
    p.add_argument("--scenarios", type=Path, help="scenario set (default: scenarios/LAYOUT, generated if missing)")
    p.add_argument(
        "--layout",
        choices=sorted(PAPER_ITERATIONS),
        default="four-way",
        help="layout of the default scenario set (ignored with --scenarios)",
    )
    p.add_argument("--curriculum", choices=CURRICULA, help="default: c1")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument(
        "--iterations",
        type=pos,
        help="PPO iterations (default: the paper's 650 / 600); with --resume the new total budget",
    )
    budget.add_argument("--timesteps", type=pos, help="env steps (rounded up to whole iterations)")
    p.add_argument("--seed", type=nonneg, help="default: 0")
    p.add_argument("--out", type=Path, help="parent directory of run directories (default: runs)")
    p.add_argument("--name", help="run directory name (default: LAYOUT_CURRICULUM_seedS_TIME)")
    p.add_argument("--envs", type=pos, help="parallel envs (default 32)")
    p.add_argument("--n-steps", type=pos, help="steps per env and iteration (default 512)")
    p.add_argument(
        "--batch-size",
        type=_whole(2),
        help=(
            "SB3 minibatch, dividing envs x n-steps (default: the whole batch, one minibatch of envs x n-steps as "
            "in CommonRoad-RL's ppo2.yml; a number >= envs x n-steps also means the whole batch)"
        ),
    )
    p.add_argument("--checkpoint-every", type=pos, help="iterations between checkpoints (default 10)")
    p.add_argument(
        "--vec",
        choices=VEC_KINDS,
        help="batched: all envs in this process (default, fastest); workers: batched envs split over "
        "--workers processes; subproc: SB3's SubprocVecEnv, one live SUMO per env",
    )
    p.add_argument("--workers", type=pos, help="processes for --vec workers (envs split evenly)")
    p.add_argument("--resume", type=Path, metavar="RUN_DIR", help=RESUME_HELP)
    p.add_argument("--allow-pickle", action="store_true", help="with --resume: " + ALLOW_PICKLE_HELP)
    p.add_argument(
        "--rebudget",
        action="store_true",
        help="with --resume --iterations N: allow a new budget that moves curriculum 1's phase boundaries "
        "(refused without it, naming what would change)",
    )
    p.add_argument(
        "--threads",
        type=pos,
        help="torch threads for the PPO update (default 1: with another process busy, 2 threads on 2 "
        "cores made updates ~20x slower; rollout inference always runs on 1)",
    )
    p.add_argument(
        "--split",
        choices=("train", "fit"),
        help="scenarios to train on: train (default), or fit = train without its val part (for tuning)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        dest="overrides",
        help="override a config field, e.g. --set env.time_out=30 --set ppo.batch_size=2048 (repeatable)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_train)


#: flags that define a run; with --resume its config.json holds them
_RUN_FLAGS = (
    "scenarios",
    "curriculum",
    "timesteps",
    "seed",
    "out",
    "name",
    "envs",
    "n_steps",
    "batch_size",
    "checkpoint_every",
    "vec",
    "workers",
    "split",
    "overrides",
)


def _config_from_args(args, layout: str) -> TrainConfig:
    """The run's config from the flags and ``--set``, applied at once (``--batch-size 16384 --set
    ppo.n_envs=64`` is two minibatches of 16384, in either order); a combination the config refuses is
    a :class:`UsageError`."""
    flags = {
        "ppo.n_envs": args.envs,
        "ppo.n_steps": args.n_steps,
        "ppo.batch_size": args.batch_size,
        "checkpoint_every": args.checkpoint_every,
        "vec": args.vec,
        "workers": args.workers,
        "split": args.split,
    }
    overrides = parse_overrides(args.overrides)
    base = TrainConfig(curriculum=args.curriculum or "c1", seed=0 if args.seed is None else args.seed)
    cfg = apply_overrides(base, overrides, {k: v for k, v in flags.items() if v is not None})
    if args.timesteps is not None:
        iterations = max(1, -(-args.timesteps // cfg.ppo.samples_per_iteration))
    elif args.iterations or "iterations" not in overrides:
        iterations = args.iterations or PAPER_ITERATIONS[layout]
    else:
        return cfg
    try:
        return dataclasses.replace(cfg, iterations=iterations)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _check_out(out: Path) -> None:
    """Refuse an output directory that cannot be one (a file in the way, no write access)."""
    p = out
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        raise UsageError(f"--out {out}: {p} is a file, not a directory")
    if not os.access(p, os.W_OK | os.X_OK):
        raise UsageError(f"--out {out}: {p} is not writable")


def _check_name(name: str) -> None:
    if not name or name in (".", "..") or "/" in name or (os.sep != "/" and os.sep in name):
        raise UsageError(f"--name {name!r}: a run name is one directory name (no '/', not '.' or '..')")


def default_scenarios(layout: str) -> Path:
    """``scenarios/LAYOUT``, generated with the paper's defaults if missing; one made with other
    settings (an older release's) is refused."""
    from generate.sampling import default_settings, stale_default_set
    from generate.writer import OutputExistsError, generate_set

    root = Path("scenarios") / layout
    if not (root / "manifest.json").exists() and layout in IMPORTED_LAYOUTS:
        raise UsageError(f"no {layout} scenario set in {root}: {IMPORTED_LAYOUTS[layout].format(root=root)}")
    if not (root / "manifest.json").exists():
        print(f"generating the default {layout} scenario set in {root} ...", file=sys.stderr)
        try:
            generate_set(default_settings(layout), root, force=True)
        except OutputExistsError as exc:  # scenarios/LAYOUT holds something that is not a scenario set
            raise UsageError(f"cannot write the default scenario set: {exc}; pass --scenarios DIR") from None
    elif layout not in IMPORTED_LAYOUTS and (why := stale_default_set(root, layout)):
        raise UsageError(why.replace("as --scenarios", "as --scenarios DIR"))
    return root


def _run_scenarios(run_dir: Path) -> Path:
    path = run_dir / "run.json"
    data = read_json(path, ConfigError, missing=f"{path} is missing (is {run_dir} a run directory?)")
    if not isinstance(data.get("scenarios"), str):
        raise ConfigError(f"{path}: without 'scenarios' (the set's directory)")
    return Path(data["scenarios"])


def _new_run(args) -> tuple[Path, TrainConfig, Path]:
    from generate.scenario import load_scenario_set
    from sumo_net.atomic import atomic_write

    out = args.out or Path("runs")
    _check_out(out)  # before any work: generating the default set takes minutes
    if args.name is not None:
        _check_name(args.name)
    _config_from_args(args, args.layout)  # bad values are refused before the scenario set is generated
    scenarios = args.scenarios or default_scenarios(args.layout)
    layout = load_scenario_set(scenarios).layout.kind
    cfg = _config_from_args(args, layout)
    name = args.name or f"{layout}_{cfg.curriculum}_seed{cfg.seed}_{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir = out / name
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"{run_dir} is a file, not a run directory")
    if (run_dir / "progress.csv").exists() or (run_dir / "checkpoint").exists():
        raise UsageError(f"{run_dir} holds a run; pick another --name or use --resume")
    run_dir.mkdir(parents=True, exist_ok=True)  # a directory left by a run stopped before its
    cfg.save(run_dir / "config.json")  # first iteration is simply reused
    run_info = {"scenarios": str(Path(scenarios).resolve()), "layout": layout}
    atomic_write(run_dir / "run.json", json.dumps(run_info) + "\n")
    return run_dir, cfg, scenarios


def run_train(args: argparse.Namespace) -> int:
    """Set the run up, then train. Errors of the setup (bad flags, a damaged run directory or scenario set,
    an output in the way) are :class:`JunctionError`: one line, exit 2. What fails inside :func:`train`
    keeps its traceback unless it is a JunctionError too (a corrupt checkpoint, a refused budget)."""
    if args.rebudget and not args.resume:
        raise UsageError("--rebudget applies to --resume RUN_DIR --iterations N only")
    try:
        if args.resume:
            run_dir = args.resume
            ignored = [f"--{k.replace('_', '-')}" for k in _RUN_FLAGS if getattr(args, k) is not None]
            if ignored:
                raise UsageError(
                    f"with --resume the run's config.json decides; drop {' '.join(ignored)} "
                    "(only --iterations, --threads, --allow-pickle and --no-progress apply)"
                )
            cfg = TrainConfig.load(run_dir / "config.json")
            if args.iterations is not None:  # a new budget: train() saves it once the checkpoint has loaded
                if not args.rebudget:
                    from train.schedule import refuse_c1_rebudget

                    refuse_c1_rebudget(run_dir, cfg, args.iterations)
                cfg = dataclasses.replace(cfg, iterations=args.iterations)
            scenarios = _run_scenarios(run_dir)
        else:
            run_dir, cfg, scenarios = _new_run(args)
        with (run_dir / "command.txt").open("a") as f:
            f.write(shlex.join(["junction", *sys.argv[1:]]) + "\n")
    except OSError as exc:  # the run directory cannot be made or written (before any training)
        raise JunctionError(f"cannot set up the run: {exc}") from None
    return train(
        run_dir,
        cfg,
        scenarios,
        resume=bool(args.resume),
        progress=not args.no_progress,
        threads=args.threads,
        allow_pickle=args.allow_pickle,
    )


def _resume_state(run_dir: Path, cfg: TrainConfig, allow_pickle: bool = False) -> dict:
    """The checkpoint's checked state; refuses a budget below the iterations already run."""
    from train.checkpoint import STATE, CheckpointError, checkpoint_dir, read_state

    state = read_state(run_dir, allow_pickle)
    done = state["iteration"]
    if state["timesteps"] != done * cfg.ppo.samples_per_iteration:
        raise CheckpointError(
            f"{checkpoint_dir(run_dir) / STATE}: {state['timesteps']} timesteps do not make "
            f"{done} iterations of {cfg.ppo.samples_per_iteration} samples"
        )
    if cfg.iterations < done:
        raise UsageError(
            f"{run_dir} has completed {done} iterations; --iterations {cfg.iterations} is below "
            f"that (pass {done} or more)"
        )
    return state


def _failure_sampler(run_dir: Path, cfg: TrainConfig, pool: list[str], state: dict):
    """The run's :class:`train.prioritize.FailureSampler`; on resume its averages continue from the
    checkpoint (one written before it kept them has none: they start afresh)."""
    from train.checkpoint import STATE, CheckpointError, checkpoint_dir
    from train.prioritize import FailureSampler

    sampler = FailureSampler(pool, cfg.oversample_failures)
    if "sampler" in state:
        try:
            sampler.load_state(state["sampler"], str(checkpoint_dir(run_dir) / STATE))
        except ValueError as exc:
            raise CheckpointError(str(exc)) from None
    return sampler


def _restore_episodes(run_dir: Path, state: dict, model, monitor) -> None:
    """Exact resume: the checkpoint's random streams and episodes in progress (:mod:`train.resume_state`)
    put back, so that ``learn`` continues them instead of resetting every env. A checkpoint without them
    (iteration 0, an older release, an env kind not captured) resumes with every env reset."""
    from collections import deque

    from train import resume_state
    from train.checkpoint import STATE, CheckpointError, checkpoint_dir, read_resume

    found = read_resume(run_dir, state)
    if found is None:
        return
    try:
        rewards10 = resume_state.restore(model, *found, where=str(checkpoint_dir(run_dir) / STATE))
    except ValueError as exc:
        raise CheckpointError(str(exc)) from None
    monitor._rewards10 = deque(rewards10, maxlen=10)


def train(
    run_dir: Path,
    cfg: TrainConfig,
    scenarios: Path,
    resume: bool = False,
    progress: bool = True,
    threads: int | None = None,
    allow_pickle: bool = False,
) -> int:
    """Train (or resume) the run in ``run_dir``; returns the exit code (0 done, 130/143 stopped).

    Args:
        threads: torch threads for the PPO update (default 1); rollout inference runs on 1.
        allow_pickle: with ``resume``, also load a checkpoint of release 0.3 or older (it unpickles).

    Raises:
        CheckpointError: with ``resume``, a missing, truncated or corrupt checkpoint file.
        UsageError: with ``resume``, ``cfg.iterations`` below the iterations already run.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    from sumo_net.atomic import atomic_write
    from train.callbacks import CHECKPOINT, TrainingMonitor, save_checkpoint
    from train.checkpoint import load_model, load_normalizer
    from train.config import c1_phase
    from train.envs import make_vec_env
    from train.normalize import MaskedVecNormalize

    run_dir, p = Path(run_dir), cfg.ppo
    threads = 1 if threads is None else int(threads)
    if threads < 1:
        raise UsageError(f"threads must be >= 1, got {threads}")
    state = _resume_state(run_dir, cfg, allow_pickle) if resume else {"iteration": 0, "timesteps": 0, "phase": -1}
    start_iteration = state["iteration"]
    if "torch" not in sys.modules:  # OpenMP reads it once, at load: idle threads sleep instead of spinning
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    venv = make_vec_env(
        scenarios, p.n_envs, cfg.curriculum, cfg.env, cfg.c2, split=cfg.split, vec=cfg.vec, workers=cfg.workers
    )
    import torch

    torch.set_num_threads(threads)
    monitor = None
    try:
        if resume:
            venv = load_normalizer(run_dir, venv, allow_pickle)
            model = load_model(run_dir, venv, cfg, allow_pickle)
            model.num_timesteps = state["timesteps"]
            # the checkpoint has loaded: now the new budget may be written and a stale COMPLETE removed
            if TrainConfig.load(run_dir / "config.json") != cfg:
                cfg.save(run_dir / "config.json")
            if cfg.iterations > start_iteration:
                (run_dir / "COMPLETE").unlink(missing_ok=True)
        else:
            norm_cls = MaskedVecNormalize if p.mask_unobserved else VecNormalize
            venv = norm_cls(venv, norm_obs=p.norm_obs, norm_reward=p.norm_reward, clip_obs=p.clip_obs, gamma=p.gamma)
            model = build_model(cfg, venv)
        phase = state["phase"]
        if cfg.curriculum == "c1":  # SB3 resets the envs before the first callback: set the phase now
            phase = c1_phase(start_iteration, cfg.iterations, cfg.c1_phase_shares, floor=phase)
            venv.env_method("set_phase", phase)
        if not resume:  # iteration 0: a run killed before its first checkpoint can be resumed too
            save_checkpoint(run_dir, model, 0, phase)
        from generate.scenario import load_scenario_set

        pool = load_scenario_set(scenarios).split(cfg.split)
        monitor = TrainingMonitor(
            run_dir,
            cfg,
            start_iteration,
            progress=progress,
            start_phase=phase,
            update_threads=threads,
            rollout_threads=1,
            directions={sc.id: sc.goal.direction for sc in pool},
        )
        if cfg.mid_start > 0:
            venv.env_method("set_mid_start", cfg.mid_start)
        if cfg.obs_noise > 0:
            venv.set_obs_noise(cfg.obs_noise, seed=cfg.seed * 1_000_003 + start_iteration)
        if cfg.oversample_failures > 0:
            monitor.sampler = _failure_sampler(run_dir, cfg, [sc.id for sc in pool], state)
        remaining = (cfg.iterations - start_iteration) * p.samples_per_iteration
        if resume and remaining > 0:
            _restore_episodes(run_dir, state, model, monitor)
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=monitor,
                reset_num_timesteps=not resume,
                log_interval=None,
                progress_bar=False,
            )
            monitor.finish()
        model.num_timesteps = monitor.iteration * p.samples_per_iteration  # whole iterations only
        monitor.save(model)
        if monitor.stop_requested and monitor.iteration < cfg.iterations:
            print(
                f"\n{monitor.stop_requested}: saved the checkpoint after iteration {monitor.iteration} in "
                f"{run_dir / CHECKPOINT}; continue with: junction train --resume {run_dir}",
                file=sys.stderr,
            )
            return 130 if monitor.stop_requested == "SIGINT" else 143
        atomic_write(run_dir / "COMPLETE", f"{monitor.iteration} iterations\n")
        print(f"finished {monitor.iteration} iterations; run directory {run_dir}")
        return 0
    finally:
        if monitor is not None:
            monitor.close()
        venv.close()
