"""A run's checkpoint: model, VecNormalize statistics and state, written and read as one unit.

``RUN/checkpoint/`` holds ``model.zip``, ``vecnormalize.pkl`` and ``state.json``; ``state.json``
is written last and records the SHA-256 of the other two. The directory is swapped in whole by
:func:`sumo_net.atomic.atomic_dir`, so a kill -9 at any point leaves the previous or the new
complete checkpoint. Every file that cannot be read, or does not match its recorded hash, raises
:class:`CheckpointError` naming the file.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from sumo_net.atomic import atomic_dir, complete_dir
from sumo_net.errors import JunctionError

CHECKPOINT = "checkpoint"  # directory holding model.zip, vecnormalize.pkl, state.json
SNAPSHOTS = "snapshots"  # RUN/snapshots/itNNNN: copies of the checkpoint (TrainConfig.snapshot_every)
MODEL, NORMALIZER, STATE = "model.zip", "vecnormalize.pkl", "state.json"


class CheckpointError(JunctionError, ValueError):
    """A checkpoint file that is missing, truncated, corrupt or inconsistent (names the file)."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def checkpoint_dir(run_dir: Path) -> Path:
    """The run's complete checkpoint directory (the previous one if a kill interrupted a swap)."""
    return complete_dir(Path(run_dir) / CHECKPOINT) or Path(run_dir) / CHECKPOINT


def save_checkpoint(run_dir: Path, model, iteration: int, phase: int, sampler: dict | None = None) -> Path:
    """Write model, normaliser and state to ``run_dir/checkpoint`` as one atomic unit; ``sampler``
    (:meth:`train.prioritize.FailureSampler.state`) goes into ``state.json`` with the rest."""
    with atomic_dir(Path(run_dir) / CHECKPOINT) as tmp:
        model.save(tmp / MODEL)
        venv = model.get_env()
        if hasattr(venv, "save"):  # VecNormalize
            venv.save(str(tmp / NORMALIZER))
        files = {name: _sha256(tmp / name) for name in (MODEL, NORMALIZER) if (tmp / name).exists()}
        state = {
            "iteration": int(iteration),
            "timesteps": int(model.num_timesteps),
            "phase": int(phase),
            "files": files,
        }
        if sampler is not None:
            state["sampler"] = sampler
        (tmp / STATE).write_text(json.dumps(state, indent=1) + "\n", encoding="utf-8")
    return Path(run_dir) / CHECKPOINT


def snapshot_dir(run_dir: Path, iteration: int) -> Path:
    return Path(run_dir) / SNAPSHOTS / f"it{int(iteration):04d}"


def copy_run(run_dir: Path, dest: Path) -> Path:
    """Copy a run's ``config.json``, ``run.json`` and complete checkpoint to ``dest``: a run-like
    directory that :class:`train.policies.RunPolicy` (so ``junction eval``) reads."""
    import shutil

    run_dir, dest = Path(run_dir), Path(dest)
    ck = checkpoint_dir(run_dir)
    if not ck.exists():
        raise FileNotFoundError(f"no checkpoint in {run_dir}")
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "run.json"):
        if (run_dir / name).exists():
            shutil.copyfile(run_dir / name, dest / name)
    shutil.copytree(ck, dest / CHECKPOINT)
    return dest


def save_snapshot(run_dir: Path, iteration: int) -> Path:
    """:func:`copy_run` to ``RUN/snapshots/itNNNN`` as one atomic unit. Only files are copied, so
    training continues exactly as it would without it."""
    with atomic_dir(snapshot_dir(run_dir, iteration)) as tmp:
        copy_run(run_dir, tmp)
    return snapshot_dir(run_dir, iteration)


def read_state(run_dir: Path) -> dict:
    """The checkpoint's ``state.json``, checked: iteration, timesteps, phase and the files' hashes.

    Raises:
        CheckpointError: no checkpoint, or a file of it missing, unreadable or not matching.
    """
    ck = checkpoint_dir(run_dir)
    path = ck / STATE
    if not path.exists():
        raise CheckpointError(f"no checkpoint to resume in {ck} ({STATE} missing)")
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: truncated or corrupt checkpoint state ({exc})") from None
    if not isinstance(state, dict):
        raise CheckpointError(f"{path}: expected a JSON object, got {type(state).__name__}")
    for key in ("iteration", "timesteps", "phase"):
        value = state.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < -1 or (key != "phase" and value < 0):
            raise CheckpointError(f"{path}: {key!r} must be a whole number, got {value!r}")
    files = state.get("files", {})  # absent in checkpoints written before release 0.3
    if not isinstance(files, dict):
        raise CheckpointError(f"{path}: 'files' must be an object of SHA-256 hashes")
    for name in (MODEL, *files):
        if name not in (MODEL, NORMALIZER):
            raise CheckpointError(f"{path}: unknown checkpoint file {name!r}")
        if not (ck / name).is_file():
            raise CheckpointError(f"{ck / name} is missing from the checkpoint")
        if name in files and _sha256(ck / name) != files[name]:
            raise CheckpointError(f"{ck / name}: corrupt (its SHA-256 differs from the one in {STATE})")
    return state


def read_normalizer(run_dir: Path):
    """The checkpoint's pickled ``VecNormalize`` (not attached to an env); a bad file raises CheckpointError."""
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


def load_normalizer(run_dir: Path, venv):
    """:func:`read_normalizer` wrapped around ``venv`` (what ``VecNormalize.load`` does)."""
    normalizer = read_normalizer(run_dir)
    normalizer.set_venv(venv)
    return normalizer


def load_model(run_dir: Path, venv):
    """``PPO.load`` of the checkpoint's model on ``venv``; a bad file raises CheckpointError."""
    from stable_baselines3 import PPO

    path = checkpoint_dir(run_dir) / MODEL
    try:
        return PPO.load(path, env=venv, device="cpu")
    except Exception as exc:  # zip, pickle and torch errors of every kind: name the file
        raise CheckpointError(f"{path}: truncated or corrupt model ({type(exc).__name__}: {exc})") from None
