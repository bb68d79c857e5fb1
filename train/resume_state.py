"""Exact resume: everything the next PPO iteration depends on, as arrays and JSON (no pickles).

A resumed run equals the uninterrupted one only if the iteration after the checkpoint starts from the same
state: the random streams (torch's, NumPy's global one, Python's, each env's generator, curriculum 1's
ramp draws, the observation noise), every env's episode in progress (scenario, step, ego state, path,
dropped futures, the monitor's running return and length), the normaliser's running discounted returns,
SB3's last observation and episode starts, and the training log's 10-iteration reward window. Without
them SB3 would reset every env at the start of ``learn``, and a kill changed the run.

:func:`capture` takes that state at an iteration boundary (:class:`train.callbacks.TrainingMonitor` does
it at the start of every rollout, so that a stop in the middle of one saves the boundary before it);
:func:`restore` puts it back just before ``learn``. The env's episode state is read from the batched env's
own arrays (:class:`env.adapters.vector.BatchedJunctionVecEnv`: its engine, core and paths), every NumPy
array attribute of them, so a field added there later is carried too. Other VecEnv kinds (``workers``,
``subproc``, ``dummy``) are not captured: their runs resume as before, with every env reset.
"""

from __future__ import annotations

import random

import numpy as np

#: the batched env's objects whose array attributes make an env's episode state
_PARTS = ("engine", "core", "paths")


#: env arrays that a fresh env holds as None until training sets them (the failure sampler's draw weights)
OPTIONAL_ARRAYS = ("pool_p",)


def _batched(venv):
    """The :class:`BatchedJunctionVecEnv` inside ``venv``'s wrappers, or None."""
    from env.adapters.vector import BatchedJunctionVecEnv

    while venv is not None and not isinstance(venv, BatchedJunctionVecEnv):
        venv = getattr(venv, "venv", None)
    return venv


def _wrapper(venv, cls):
    while venv is not None and not isinstance(venv, cls):
        venv = getattr(venv, "venv", None)
    return venv


def _parts(env) -> dict:
    return {"engine": env.engine, "core": env.engine.core, "paths": env.engine.core.paths}


def _rng_state(rng) -> dict | None:
    return None if rng is None else rng.bit_generator.state


def _set_rng(state: dict | None):
    if state is None:
        return None
    rng = np.random.Generator(getattr(np.random, state["bit_generator"])())
    rng.bit_generator.state = state
    return rng


def supported(venv) -> bool:
    return _batched(venv) is not None


def capture(model, rewards10) -> tuple[dict[str, np.ndarray], dict] | None:
    """``(arrays, info)`` of the state after a whole iteration; None if the VecEnv kind is not captured or
    the envs have not started (before ``learn``)."""
    import torch
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    venv = model.get_env()
    env = _batched(venv)
    if env is None or model._last_obs is None:
        return None
    arrays: dict[str, np.ndarray] = {"rng/torch": torch.get_rng_state().numpy().copy()}
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    arrays["rng/numpy"] = np.asarray(keys, dtype=np.uint32).copy()
    version, words, gauss_next = random.getstate()
    arrays["rng/python"] = np.asarray(words, dtype=np.uint64)
    arrays["model/last_obs"] = np.asarray(model._last_obs).copy()
    arrays["model/last_episode_starts"] = np.asarray(model._last_episode_starts).copy()
    info: dict = {
        "numpy": {"kind": kind, "pos": int(pos), "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "python": {"version": int(version), "gauss_next": gauss_next},
        "env_rngs": [_rng_state(r) for r in env.rngs],
        "rewards10": [None if np.isnan(r) else float(r) for r in rewards10],
        "mid_start": float(env.engine.mid_start),
    }
    for name, obj in _parts(env).items():
        for key, value in vars(obj).items():
            if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
                arrays[f"env/{name}/{key}"] = value.copy()
    cur = env.engine.curriculum
    info["curriculum"] = {
        k: (_rng_state(v) if isinstance(v, np.random.Generator) else v)
        for k, v in vars(cur).items()
        if k in ("phase", "lead", "_rng")
    }
    monitor = _wrapper(venv, VecMonitor)
    if monitor is not None:
        arrays["monitor/episode_returns"] = np.asarray(monitor.episode_returns).copy()
        arrays["monitor/episode_lengths"] = np.asarray(monitor.episode_lengths).copy()
        info["monitor"] = {"episode_count": int(monitor.episode_count)}
    norm = _wrapper(venv, VecNormalize)
    if norm is not None:
        arrays["norm/returns"] = np.asarray(norm.returns, dtype=np.float64).copy()
        if hasattr(norm, "_noise_rng"):
            info["obs_noise"] = {"sd": float(norm.obs_noise), "rng": _rng_state(norm._noise_rng)}
    return arrays, info


def restore(model, arrays: dict[str, np.ndarray], info: dict, where: str) -> list[float]:
    """Put a :func:`capture` back into ``model`` and its envs (made afresh, not yet reset); returns the
    10-iteration reward window. Anything that does not fit raises ``ValueError`` naming ``where``."""
    import torch
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    venv = model.get_env()
    env = _batched(venv)
    if env is None:
        raise ValueError(f"{where}: the checkpoint holds a batched env's episodes, this run's envs are not batched")
    try:
        torch.set_rng_state(torch.from_numpy(arrays["rng/torch"].copy()))
        n = info["numpy"]
        np.random.set_state((n["kind"], arrays["rng/numpy"], n["pos"], n["has_gauss"], n["cached_gaussian"]))
        p = info["python"]
        random.setstate((p["version"], tuple(int(w) for w in arrays["rng/python"]), p["gauss_next"]))
        if len(info["env_rngs"]) != env.num_envs or arrays["model/last_obs"].shape[0] != env.num_envs:
            raise ValueError(f"the checkpoint has {len(info['env_rngs'])} envs, the run {env.num_envs}")
        env.rngs = [_set_rng(s) for s in info["env_rngs"]]
        env._reset_seeds()  # the seeds SB3 set at construction apply to a reset, and there is none now
        env.engine.mid_start = float(info["mid_start"])
        for name, obj in _parts(env).items():
            prefix = f"env/{name}/"
            for key, value in arrays.items():
                if key.startswith(prefix):
                    attr = key[len(prefix) :]
                    old = getattr(obj, attr, None)
                    if old is None and attr in OPTIONAL_ARRAYS:  # set only once a run has drawn weights
                        old = value
                    if not isinstance(old, np.ndarray) or old.dtype != value.dtype:
                        raise ValueError(f"array {key} does not fit this env ({value.dtype} {value.shape})")
                    setattr(obj, attr, value.copy())
        if "env/engine/pool_p" not in arrays:
            env.engine.pool_p = None
        env.engine.restore_goal_regions()  # geometry, not arrays: derived from each env's scenario
        cur = env.engine.curriculum
        for key, value in info["curriculum"].items():
            setattr(cur, key, _set_rng(value) if key == "_rng" else value)
        monitor = _wrapper(venv, VecMonitor)
        if monitor is not None and "monitor" in info:
            monitor.episode_returns = arrays["monitor/episode_returns"].copy()
            monitor.episode_lengths = arrays["monitor/episode_lengths"].copy()
            monitor.episode_count = int(info["monitor"]["episode_count"])
        norm = _wrapper(venv, VecNormalize)
        if norm is not None:
            norm.returns = arrays["norm/returns"].copy()
            if "obs_noise" in info and hasattr(norm, "set_obs_noise"):
                norm.obs_noise = float(info["obs_noise"]["sd"])
                norm._noise_rng = _set_rng(info["obs_noise"]["rng"])
        model._last_obs = arrays["model/last_obs"].copy()
        model._last_episode_starts = arrays["model/last_episode_starts"].copy()
        return [np.nan if r is None else float(r) for r in info["rewards10"]]
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, RuntimeError, OverflowError) as exc:
        raise ValueError(f"{where}: the saved episode and random states do not fit this run ({exc})") from None
