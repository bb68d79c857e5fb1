"""A run's checkpoint: weights, optimiser, normaliser and state, written and read as one unit, with no pickles.

``RUN/checkpoint/`` holds (format 2, :data:`FORMAT`):

* ``policy.safetensors``: the policy's tensors (``state_dict``);
* ``optimizer.safetensors``: the optimiser's per-parameter tensors (Adam's moments and step);
* ``normalizer.safetensors``: the observation normaliser's running statistics and the running
  discounted returns (``VecNormalize`` or :class:`train.normalize.MaskedVecNormalize`), if the run has one;
* ``resume.safetensors``: what the next iteration depends on besides those (RNG states, the envs' episodes:
  :mod:`train.resume_state`), if the run saved it;
* ``state.json``: iteration, timesteps, phase, the settings of the optimiser and normaliser, the spaces,
  the failure sampler, the SHA-256 of every other file, and its own SHA-256 (over the rest of it).

``state.json`` is written last; the directory is swapped in whole by :func:`sumo_net.atomic.atomic_dir`, so a
kill -9 at any point leaves the previous or the new complete checkpoint. Loading reads JSON and safetensors
only: no code runs. Every file is checked against its hash before it is used, so a flipped bit is found, not
loaded; any problem raises :class:`CheckpointError` naming the file.

Checkpoints of release 0.3 and older (``model.zip`` and ``vecnormalize.pkl``, SB3's pickles: unpickling runs
whatever code the file carries) load only with ``allow_pickle=True`` (``--allow-pickle`` on the commands).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np

from sumo_net.atomic import atomic_dir, complete_dir
from sumo_net.errors import JunctionError

FORMAT = "sumo-junction-rl/checkpoint"
VERSION = 2
CHECKPOINT = "checkpoint"  # directory holding the files below
SNAPSHOTS = "snapshots"  # RUN/snapshots/itNNNN: copies of the checkpoint (TrainConfig.snapshot_every)
STATE = "state.json"
POLICY, OPTIMIZER, NORM, RESUME = (
    "policy.safetensors",
    "optimizer.safetensors",
    "normalizer.safetensors",
    "resume.safetensors",
)
FILES = (POLICY, OPTIMIZER, NORM, RESUME)
MODEL, NORMALIZER = "model.zip", "vecnormalize.pkl"  # release 0.3 and older: pickles
LEGACY_FILES = (MODEL, NORMALIZER)
_STATE_KEYS = {"format", "version", "iteration", "timesteps", "phase", "files", "model", "optimizer", "normalizer"}
_STATE_KEYS |= {"sampler", "resume", "sha256"}

#: ``--allow-pickle``'s help, one text for every command that loads a run directory.
ALLOW_PICKLE_HELP = (
    "also load a run directory of release 0.3 or older (checkpoint/model.zip, vecnormalize.pkl): this UNPICKLES "
    "those files, and unpickling runs any code a file carries; use it only on run directories you made or trust"
)


class CheckpointError(JunctionError, ValueError):
    """A checkpoint file that is missing, truncated, corrupt or inconsistent (names the file)."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _json_sha256(data: dict) -> str:
    body = {k: v for k, v in data.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=False).encode()).hexdigest()


def checkpoint_dir(run_dir: Path) -> Path:
    """The run's complete checkpoint directory (the previous one if a kill interrupted a swap)."""
    return complete_dir(Path(run_dir) / CHECKPOINT) or Path(run_dir) / CHECKPOINT


def is_legacy(state: dict) -> bool:
    """A ``state.json`` of release 0.3 or older (its model and normaliser are pickles)."""
    return "format" not in state


def legacy_refusal(ck: Path) -> CheckpointError:
    return CheckpointError(
        f"{ck / MODEL}: a checkpoint of release 0.3 or older, whose {MODEL} and {NORMALIZER} are pickles "
        "(loading them runs any code they carry); pass --allow-pickle to load it if you trust it"
    )


# ---------------------------------------------------------------- writing


def _save_tensors(path: Path, arrays: dict[str, np.ndarray]) -> None:
    from safetensors.numpy import save_file

    save_file({k: np.ascontiguousarray(v) for k, v in arrays.items()}, str(path))


def _plain(value):
    """A JSON value of an optimiser setting (tuples as lists; what JSON cannot hold is refused)."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float) and math.isfinite(value):
        return value
    raise TypeError(f"optimiser setting {value!r} cannot be stored as JSON")


def _optimizer_arrays(optimizer) -> tuple[dict[str, np.ndarray], dict]:
    sd = optimizer.state_dict()
    arrays, scalars = {}, {}
    for pid, st in sd["state"].items():
        for key, value in st.items():
            if hasattr(value, "detach"):
                arrays[f"{pid}/{key}"] = value.detach().cpu().numpy()
            else:
                scalars[f"{pid}/{key}"] = _plain(value)
    groups = [{k: _plain(v) for k, v in g.items()} for g in sd["param_groups"]]
    return arrays, {"param_groups": groups, "scalars": scalars}


def normalizer_arrays(venv) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and settings of a ``VecNormalize`` (masked or not), as plain numbers."""
    from train.normalize import MaskedVecNormalize

    arrays = {"returns": np.array(venv.returns, dtype=np.float64)}  # copies: SB3 changes them in place
    for name in ("obs_rms", "ret_rms"):
        rms = getattr(venv, name, None)
        if rms is not None:
            for field in ("mean", "var", "count"):
                arrays[f"{name}/{field}"] = np.array(getattr(rms, field), dtype=np.float64)
    settings = {
        "class": "masked" if isinstance(venv, MaskedVecNormalize) else "plain",
        "norm_obs": bool(venv.norm_obs),
        "norm_reward": bool(venv.norm_reward),
        "clip_obs": float(venv.clip_obs),
        "clip_reward": float(venv.clip_reward),
        "gamma": float(venv.gamma),
        "epsilon": float(venv.epsilon),
    }
    return arrays, settings


def save_checkpoint(
    run_dir: Path,
    model,
    iteration: int,
    phase: int,
    sampler: dict | None = None,
    resume: tuple | None = None,
    normalizer: tuple | None = None,
) -> Path:
    """Write ``model`` (policy, optimiser, normaliser) and state to ``run_dir/checkpoint`` as one atomic unit.

    Args:
        sampler: :meth:`train.prioritize.FailureSampler.state`, kept in ``state.json``.
        resume: ``(arrays, info)`` of :func:`train.resume_state.capture` (arrays to ``resume.safetensors``,
            the JSON part to ``state.json``), or None.
        normalizer: ``(arrays, settings)`` of :func:`normalizer_arrays` taken earlier (at the iteration
            boundary), instead of the model's normaliser as it is now.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    policy = model.policy
    with atomic_dir(Path(run_dir) / CHECKPOINT) as tmp:
        _save_tensors(tmp / POLICY, {k: v.detach().cpu().numpy() for k, v in policy.state_dict().items()})
        opt_arrays, opt_info = _optimizer_arrays(policy.optimizer)
        _save_tensors(tmp / OPTIMIZER, opt_arrays)
        state = {
            "format": FORMAT,
            "version": VERSION,
            "iteration": int(iteration),
            "timesteps": int(model.num_timesteps),
            "phase": int(phase),
            "model": {
                "n_updates": int(model._n_updates),
                "observation_shape": list(policy.observation_space.shape),
                "action_low": [float(x) for x in policy.action_space.low],
                "action_high": [float(x) for x in policy.action_space.high],
            },
            "optimizer": opt_info,
        }
        venv = model.get_env()
        if normalizer is None and isinstance(venv, VecNormalize):
            normalizer = normalizer_arrays(venv)
        if normalizer is not None:
            _save_tensors(tmp / NORM, normalizer[0])
            state["normalizer"] = normalizer[1]
        if resume is not None:
            _save_tensors(tmp / RESUME, resume[0])
            state["resume"] = resume[1]
        if sampler is not None:
            state["sampler"] = sampler
        state["files"] = {name: _sha256(tmp / name) for name in FILES if (tmp / name).exists()}
        state["sha256"] = _json_sha256(state)
        (tmp / STATE).write_text(json.dumps(state, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return Path(run_dir) / CHECKPOINT


def snapshot_dir(run_dir: Path, iteration: int) -> Path:
    return Path(run_dir) / SNAPSHOTS / f"it{int(iteration):04d}"


#: attempts of :func:`copy_run` at a checkpoint that a live run keeps swapping
COPY_ATTEMPTS = 20


def copy_run(run_dir: Path, dest: Path) -> Path:
    """Copy a run's ``config.json``, ``run.json`` and complete checkpoint to ``dest``: a run-like
    directory that :class:`train.run_policy.RunPolicy` (so ``junction eval``) reads.

    A run that is still training swaps its checkpoint (rename, rename, remove) at any time: a copy taken
    meanwhile may miss files or mix two checkpoints. The copy is therefore checked against the hashes of
    its own ``state.json`` and taken again until it is one whole checkpoint (:data:`COPY_ATTEMPTS` tries).
    """
    import shutil

    run_dir, dest = Path(run_dir), Path(dest)
    if not checkpoint_dir(run_dir).exists():
        raise FileNotFoundError(f"no checkpoint in {run_dir}")
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "run.json"):
        if (run_dir / name).exists():
            shutil.copyfile(run_dir / name, dest / name)
    problem = None
    for _ in range(COPY_ATTEMPTS):
        shutil.rmtree(dest / CHECKPOINT, ignore_errors=True)
        try:
            shutil.copytree(checkpoint_dir(run_dir), dest / CHECKPOINT)
            check_files(dest / CHECKPOINT)
            return dest
        except (FileNotFoundError, shutil.Error, CheckpointError) as exc:  # swapped while copied: copy again
            problem = exc  # shutil.Error: copytree's list of the files that vanished mid-copy
    if isinstance(problem, CheckpointError):
        raise CheckpointError(f"{checkpoint_dir(run_dir)}: no whole copy in {COPY_ATTEMPTS} tries ({problem})")
    raise FileNotFoundError(f"no checkpoint in {run_dir} ({type(problem).__name__}: {problem})")


def save_snapshot(run_dir: Path, iteration: int) -> Path:
    """:func:`copy_run` to ``RUN/snapshots/itNNNN`` as one atomic unit. Only files are copied, so
    training continues exactly as it would without it."""
    with atomic_dir(snapshot_dir(run_dir, iteration)) as tmp:
        copy_run(run_dir, tmp)
    return snapshot_dir(run_dir, iteration)


# ---------------------------------------------------------------- reading


def _read_state_file(path: Path) -> dict:
    if not path.exists():
        raise CheckpointError(f"no checkpoint to resume in {path.parent} ({STATE} missing)")
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise CheckpointError(f"{path}: truncated or corrupt checkpoint state ({exc})") from None
    if not isinstance(state, dict):
        raise CheckpointError(f"{path}: expected a JSON object, got {type(state).__name__}")
    return state


def _check_counts(path: Path, state: dict) -> None:
    for key in ("iteration", "timesteps", "phase"):
        value = state.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < -1 or (key != "phase" and value < 0):
            raise CheckpointError(f"{path}: {key!r} must be a whole number, got {value!r}")


def _check_hashes(ck: Path, path: Path, files: dict, allowed: tuple[str, ...], required: tuple[str, ...]) -> None:
    if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
        raise CheckpointError(f"{path}: 'files' must be an object of SHA-256 hashes")
    for name in (*required, *files):
        if name not in allowed:
            raise CheckpointError(f"{path}: unknown checkpoint file {name!r}")
        if not (ck / name).is_file():
            raise CheckpointError(f"{ck / name} is missing from the checkpoint")
        if name in files and _sha256(ck / name) != files[name]:
            raise CheckpointError(f"{ck / name}: corrupt (its SHA-256 differs from the one in {STATE})")


def _check_v2(ck: Path, path: Path, state: dict) -> None:
    if state.get("format") != FORMAT or state.get("version") != VERSION:
        raise CheckpointError(f"{path}: not a {FORMAT} v{VERSION} state (format {state.get('format')!r})")
    try:
        own = _json_sha256(state)
    except ValueError:  # json.loads reads NaN and Infinity, which the writer never writes
        raise CheckpointError(f"{path}: corrupt (it holds a NaN or infinite number)") from None
    if state.get("sha256") != own:
        raise CheckpointError(f"{path}: corrupt (its content does not match its own SHA-256)")
    unknown = sorted(set(state) - _STATE_KEYS)
    if unknown:
        raise CheckpointError(f"{path}: unknown key {unknown[0]!r}")
    _check_counts(path, state)
    files = state.get("files")
    required = (
        (POLICY, OPTIMIZER) + ((NORM,) if "normalizer" in state else ()) + ((RESUME,) if "resume" in state else ())
    )
    if not isinstance(files, dict) or set(files) != set(required):
        raise CheckpointError(f"{path}: 'files' must list exactly {', '.join(required)}")
    _check_hashes(ck, path, files, FILES, required)
    _check_model(path, state.get("model"))
    opt = state.get("optimizer")
    if not (
        isinstance(opt, dict)
        and isinstance(opt.get("param_groups"), list)
        and all(isinstance(g, dict) for g in opt["param_groups"])
        and isinstance(opt.get("scalars"), dict)
    ):
        raise CheckpointError(f"{path}: 'optimizer' must hold 'param_groups' (objects) and 'scalars'")
    norm = state.get("normalizer", {})
    flags = ("norm_obs", "norm_reward")
    numbers = ("clip_obs", "clip_reward", "gamma", "epsilon")
    if not (
        isinstance(norm, dict)
        and (not norm or norm.get("class") in ("masked", "plain"))
        and all(isinstance(norm.get(k), bool) for k in flags if norm)
        and all(_finite(norm.get(k)) and norm[k] > 0 for k in numbers if norm)
        and (not norm or norm["gamma"] <= 1)
    ):
        raise CheckpointError(f"{path}: 'normalizer' must give its class, flags and settings (finite, > 0)")


def _finite(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _check_model(path: Path, model) -> None:
    ok = isinstance(model, dict)
    if ok:
        n, shape = model.get("n_updates"), model.get("observation_shape")
        low, high = model.get("action_low"), model.get("action_high")
        ok = (
            isinstance(n, int)
            and not isinstance(n, bool)
            and n >= 0
            and isinstance(shape, list)
            and len(shape) == 1
            and all(isinstance(d, int) and not isinstance(d, bool) and 0 < d < 1_000_000 for d in shape)
            and isinstance(low, list)
            and isinstance(high, list)
            and 0 < len(low) == len(high) < 1000
            and all(_finite(v) for v in low + high)
        )
    if not ok:
        raise CheckpointError(
            f"{path}: 'model' must give the update count and the spaces (whole numbers, finite bounds)"
        )


def _check_legacy(ck: Path, path: Path, state: dict) -> None:
    unknown = sorted(set(state) - {"iteration", "timesteps", "phase", "files", "sampler"})
    if unknown:
        raise CheckpointError(f"{path}: unknown key {unknown[0]!r}")
    _check_counts(path, state)
    _check_hashes(ck, path, state.get("files", {}), LEGACY_FILES, (MODEL,))  # no 'files' before release 0.3


def check_files(ck: Path) -> dict:
    """The state of the checkpoint directory ``ck``, every file checked against its hash (either format;
    nothing is unpickled)."""
    path = Path(ck) / STATE
    state = _read_state_file(path)
    (_check_legacy if is_legacy(state) else _check_v2)(Path(ck), path, state)
    return state


def read_state(run_dir: Path, allow_pickle: bool = False) -> dict:
    """The checkpoint's ``state.json``, checked: iteration, timesteps, phase and every file's hash.

    Raises:
        CheckpointError: no checkpoint, a file of it missing, unreadable or not matching; or a checkpoint of
            release 0.3 or older (pickles) without ``allow_pickle``.
    """
    ck = checkpoint_dir(run_dir)
    state = check_files(ck)
    if is_legacy(state) and not allow_pickle:
        raise legacy_refusal(ck)
    return state


def _load_tensors(path: Path) -> dict[str, np.ndarray]:
    from safetensors.numpy import load_file

    try:
        return load_file(str(path))
    except Exception as exc:  # safetensors' own errors (SafetensorError and friends): name the file
        raise CheckpointError(f"{path}: not a readable safetensors file ({type(exc).__name__}: {exc})") from None


def _state_tensors(ck: Path, name: str, like: dict) -> dict:
    """The tensors of ``ck/name`` as torch tensors, exactly the names, shapes and dtypes of ``like``."""
    import torch

    path = ck / name
    arrays = _load_tensors(path)
    if set(arrays) != set(like):
        diff = sorted(set(arrays) ^ set(like))
        raise CheckpointError(f"{path}: tensors do not match the network of config.json ({diff[:3]})")
    out = {}
    for key, ref in like.items():
        a = arrays[key]
        if tuple(a.shape) != tuple(ref.shape) or str(a.dtype) != str(ref.dtype).replace("torch.", ""):
            raise CheckpointError(
                f"{path}: tensor {key} is {a.shape} {a.dtype}, expected {tuple(ref.shape)} {ref.dtype}"
            )
        out[key] = torch.from_numpy(a.copy())
    return out


def load_policy_weights(run_dir: Path, policy, state: dict | None = None) -> None:
    """Load the checkpoint's policy tensors into ``policy`` (an SB3 ``ActorCriticPolicy`` of the same net)."""
    ck = checkpoint_dir(run_dir)
    state = state or read_state(run_dir)
    expected = policy.state_dict()
    policy.load_state_dict(_state_tensors(ck, POLICY, expected))
    low = np.asarray(state["model"].get("action_low"), dtype=np.float64)
    if low.shape != policy.action_space.low.shape:
        raise CheckpointError(f"{ck / STATE}: the action space has {low.size} values, the env {policy.action_space}")


def _load_optimizer(ck: Path, optimizer, info) -> None:
    import torch

    path = ck / OPTIMIZER
    arrays = _load_tensors(path)
    try:
        groups = [dict(g) for g in info["param_groups"]]
        for g in groups:
            if isinstance(g.get("betas"), list):
                g["betas"] = tuple(g["betas"])
        state: dict[int, dict] = {}
        for key, value in {**arrays, **info["scalars"]}.items():
            pid, name = key.split("/", 1)
            state.setdefault(int(pid), {})[name] = (
                torch.from_numpy(value.copy()) if isinstance(value, np.ndarray) else value
            )
        optimizer.load_state_dict({"state": state, "param_groups": groups})
    except (KeyError, TypeError, ValueError, AttributeError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: does not fit the run's optimiser ({type(exc).__name__}: {exc})") from None


def read_normalizer_arrays(run_dir: Path, state: dict | None = None) -> tuple[dict[str, np.ndarray], dict] | None:
    """The checkpoint's normaliser (arrays, settings), or None if the run has none (format 2 only)."""
    state = state or read_state(run_dir)
    if "normalizer" not in state:
        return None
    ck = checkpoint_dir(run_dir)
    settings = state["normalizer"]
    arrays = _load_tensors(ck / NORM)
    want = {"returns"}
    if isinstance(settings, dict) and settings.get("norm_obs"):
        want |= {"obs_rms/mean", "obs_rms/var", "obs_rms/count"}
    if not isinstance(settings, dict) or settings.get("class") not in ("masked", "plain") or not want <= set(arrays):
        raise CheckpointError(f"{ck / NORM}: normaliser statistics missing or of an unknown kind")
    return arrays, settings


def _legacy_normalizer(run_dir: Path):
    import pickle

    path = checkpoint_dir(run_dir) / NORMALIZER
    if not path.is_file():
        raise CheckpointError(f"{path} is missing from the checkpoint")
    try:
        with path.open("rb") as f:
            normalizer = pickle.load(f)
        normalizer.norm_obs  # noqa: B018 (anything else unpickled is not a normaliser)
    except Exception as exc:  # a pickle can fail in any way: name the file, whatever the error
        raise CheckpointError(f"{path}: truncated or corrupt normaliser ({type(exc).__name__}: {exc})") from None
    return normalizer


def load_normalizer(run_dir: Path, venv, allow_pickle: bool = False):
    """The checkpoint's normaliser wrapped around ``venv``, its statistics and running returns restored."""
    from stable_baselines3.common.vec_env import VecNormalize

    from train.normalize import MaskedRunningMeanStd, MaskedVecNormalize

    state = read_state(run_dir, allow_pickle)
    if is_legacy(state):
        normalizer = _legacy_normalizer(run_dir)
        normalizer.set_venv(venv)
        return normalizer
    found = read_normalizer_arrays(run_dir, state)
    if found is None:
        raise CheckpointError(f"{checkpoint_dir(run_dir) / STATE}: the run has no normaliser")
    arrays, s = found
    cls = MaskedVecNormalize if s["class"] == "masked" else VecNormalize
    kwargs = {k: s[k] for k in ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")}
    normalizer = cls(venv, **kwargs)
    path = checkpoint_dir(run_dir) / NORM
    for name in ("obs_rms", "ret_rms"):
        rms = getattr(normalizer, name, None)
        if rms is None or f"{name}/mean" not in arrays:
            continue
        mean, var, count = (arrays[f"{name}/{f}"] for f in ("mean", "var", "count"))
        want = rms.mean.shape if name == "obs_rms" else None  # SB3's return statistics are () or (1,)
        if want is not None and (mean.shape != want or var.shape != want):
            raise CheckpointError(f"{path}: {name} has shape {mean.shape}, the env {want}")
        if want is None and not (mean.size == var.size == count.size == 1):
            raise CheckpointError(f"{path}: {name} must hold one mean, variance and count")
        if isinstance(rms, MaskedRunningMeanStd) and count.shape != rms.mean.shape:
            raise CheckpointError(f"{path}: {name}/count has shape {count.shape}, expected {rms.mean.shape}")
        rms.mean, rms.var = mean.copy(), var.copy()
        rms.count = count.copy() if count.ndim else float(count)
    if arrays["returns"].shape != normalizer.returns.shape:
        raise CheckpointError(
            f"{path}: returns of {arrays['returns'].shape} envs, the run has {normalizer.returns.shape}"
        )
    normalizer.saved_returns = arrays["returns"].copy()  # restored by train.resume_state when the episodes are
    return normalizer


def read_resume(run_dir: Path, state: dict) -> tuple[dict[str, np.ndarray], dict] | None:
    """The checkpoint's :mod:`train.resume_state` (arrays, info), or None if it has none."""
    if is_legacy(state) or "resume" not in state:
        return None
    info = state["resume"]
    if not isinstance(info, dict):
        raise CheckpointError(f"{checkpoint_dir(run_dir) / STATE}: 'resume' must be an object")
    return _load_tensors(checkpoint_dir(run_dir) / RESUME), info


def load_model(run_dir: Path, venv, cfg=None, allow_pickle: bool = False):
    """The checkpoint's PPO model on ``venv``: a new model of ``cfg`` (the run's config) with the policy, the
    optimiser and the update count loaded; SB3's ``PPO.load`` of a release-0.3 ``model.zip`` with
    ``allow_pickle``. A bad file raises CheckpointError naming it."""
    state = read_state(run_dir, allow_pickle)
    ck = checkpoint_dir(run_dir)
    if is_legacy(state):
        from stable_baselines3 import PPO

        try:
            return PPO.load(ck / MODEL, env=venv, device="cpu")
        except Exception as exc:  # zip, pickle and torch errors of every kind: name the file
            raise CheckpointError(f"{ck / MODEL}: truncated or corrupt model ({type(exc).__name__}: {exc})") from None
    from train.model import build_model

    if cfg is None:
        from train.config import TrainConfig

        cfg = TrainConfig.load(Path(run_dir) / "config.json")
    model = build_model(cfg, venv)
    load_policy_weights(run_dir, model.policy, state)
    _load_optimizer(ck, model.policy.optimizer, state["optimizer"])
    model._n_updates = int(state["model"]["n_updates"])
    model.num_timesteps = state["timesteps"]
    return model
