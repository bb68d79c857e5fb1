"""Checkpoints of release 0.3 and older, written by that release's own code (not a test module).

``save_checkpoint`` is release 0.3's writer, verbatim but for the ignored ``resume`` and ``normalizer`` arguments: SB3's
``model.zip`` and a pickled ``vecnormalize.pkl``, with ``state.json`` (their SHA-256) written last.
``python tests/legacy_checkpoint.py train ARGS...`` runs ``junction train ARGS`` with it in place of
today's writer, so a test gets a run directory exactly as an older release left it (the long runs
started before this change are such directories). ``payload`` builds files that run code when unpickled.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import pickle
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save_checkpoint(run_dir, model, iteration, phase, sampler=None, resume=None, normalizer=None):
    from sumo_net.atomic import atomic_dir

    with atomic_dir(Path(run_dir) / "checkpoint") as tmp:
        model.save(tmp / "model.zip")
        venv = model.get_env()
        if hasattr(venv, "save"):  # VecNormalize
            venv.save(str(tmp / "vecnormalize.pkl"))
        files = {n: _sha256(tmp / n) for n in ("model.zip", "vecnormalize.pkl") if (tmp / n).exists()}
        state = {
            "iteration": int(iteration),
            "timesteps": int(model.num_timesteps),
            "phase": int(phase),
            "files": files,
        }
        if sampler is not None:
            state["sampler"] = sampler
        (tmp / "state.json").write_text(json.dumps(state, indent=1) + "\n", encoding="utf-8")
    return Path(run_dir) / "checkpoint"


class _Payload:
    """Unpickled, writes ``marker``: what a shared run directory could carry instead."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('the payload ran')",))


def payload(marker: Path) -> bytes:
    """A pickle that writes ``marker`` when loaded."""
    return pickle.dumps(_Payload(marker))


def payload_model_zip(marker: Path) -> bytes:
    """An SB3 ``model.zip`` whose ``data`` holds a serialized (cloudpickled) value that writes ``marker``:
    ``PPO.load`` deserializes it before anything else."""
    data = {"observation_space": {":type:": "<class 'gymnasium.spaces.box.Box'>", ":serialized:": ""}}
    data["observation_space"][":serialized:"] = base64.b64encode(payload(marker)).decode()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("_stable_baselines3_version", "2.9.2")
    return buf.getvalue()


def poison(checkpoint: Path, marker: Path) -> None:
    """Replace a release-0.3 checkpoint's pickles by payloads, their hashes in ``state.json`` updated (a
    directory made to pass every check but the one that matters)."""
    (checkpoint / "model.zip").write_bytes(payload_model_zip(marker))
    (checkpoint / "vecnormalize.pkl").write_bytes(payload(marker))
    state = json.loads((checkpoint / "state.json").read_text())
    state["files"] = {n: _sha256(checkpoint / n) for n in ("model.zip", "vecnormalize.pkl")}
    (checkpoint / "state.json").write_text(json.dumps(state))


def main(argv: list[str]) -> int:
    sys.path.insert(0, str(ROOT))
    import train.callbacks

    train.callbacks.save_checkpoint = save_checkpoint
    from train.cli import main as junction

    return junction(argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
