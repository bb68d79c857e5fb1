"""Vectorised environments for training and evaluation."""

from __future__ import annotations

import functools
import multiprocessing as mp
from pathlib import Path

from env.task.config import EnvConfig


def _make(scenarios: str, split: str, curriculum: str, evaluation: bool, config: EnvConfig, c2):
    import signal

    from env.adapters.junction_env import JunctionEnv
    from env.task.curriculum import make_curriculum

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the trainer's to handle, not each worker's

    cur = make_curriculum(curriculum, evaluation, c2=c2)
    return JunctionEnv(scenarios, split=split, curriculum=cur, evaluation=evaluation, config=config)


def env_factory(scenarios: Path, split: str, curriculum: str, config: EnvConfig, c2=None, evaluation: bool = False):
    """A picklable zero-argument env constructor (seeding happens through ``VecEnv.seed``)."""
    return functools.partial(_make, str(scenarios), split, curriculum, evaluation, config, c2)


def make_vec_env(
    scenarios: Path,
    n_envs: int,
    curriculum: str,
    config: EnvConfig,
    c2=None,
    split: str = "train",
    vec: str = "batched",
    workers: int = 1,
):
    """``n_envs`` monitored envs: all batched in this process (``vec="batched"``, the fastest), one
    live libsumo simulation per subprocess (``vec="subproc"``), or ``n_envs`` single envs on the
    trajectory bank in this process (``vec="dummy"``, SB3's DummyVecEnv)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if vec == "batched":
        from env.adapters.vector import BatchedJunctionVecEnv
        from env.task.curriculum import make_curriculum

        venv = BatchedJunctionVecEnv(
            scenarios, n_envs, split=split, curriculum=make_curriculum(curriculum, c2=c2), config=config
        )
        return VecMonitor(venv, info_keywords=("outcome",))
    if vec == "workers":
        from env.adapters.vector_workers import WorkerVecEnv
        from env.task.curriculum import make_curriculum

        if n_envs % workers:
            raise ValueError(f"{n_envs} envs do not split evenly over {workers} workers")
        venv = WorkerVecEnv(
            workers,
            n_envs // workers,
            scenarios=scenarios,
            split=split,
            curriculum=make_curriculum(curriculum, c2=c2),
            config=config,
        )
        return VecMonitor(venv, info_keywords=("outcome",))

    fns = [_monitored(env_factory(scenarios, split, curriculum, config, c2), Monitor) for _ in range(n_envs)]
    if vec == "dummy":  # envs on the trajectory bank: any number of them in this process
        return DummyVecEnv(fns)
    if vec != "subproc":
        raise ValueError(f"unknown vec {vec!r}; choose 'batched', 'workers', 'subproc' or 'dummy'")
    # fork starts workers in well under a second each (the parent has not started torch work or SUMO yet)
    method = "fork" if "fork" in mp.get_all_start_methods() else None
    return SubprocVecEnv(fns, start_method=method)


def _monitored(fn, monitor_cls):
    return functools.partial(_wrap, fn, monitor_cls)


def _wrap(fn, monitor_cls):
    return monitor_cls(fn(), info_keywords=("outcome",))
