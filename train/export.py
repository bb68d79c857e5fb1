"""Exported agents: a run's policy and observation normaliser with no pickles and no optimiser state.

An agent directory holds exactly:

* ``agent.json``: format tag, curriculum, layout, iteration, normaliser settings, network shape, the
  sha256 of ``weights.npz``, ``config.json`` and ``run.json``, and its own (``self_sha256``; agents exported
  before release 0.4 have neither of the last two);
* ``config.json``: the run's resolved :class:`train.config.TrainConfig` (plain JSON);
* ``weights.npz``: the policy's tensors (``policy/...``), the normaliser's running mean and variance
  (``obs_rms/...``) and the bounds of the action space (``space/...``), as plain numeric arrays;
* ``run.json``: the layout it was trained on (``junction eval`` checks it against ``--scenarios``).

Loading reads JSON and ``np.load(..., allow_pickle=False)``: no code runs, unlike SB3's ``model.zip`` and
``vecnormalize.pkl``, which unpickle. Any other file, a hash mismatch, an object array, a missing or
extra tensor, or a tensor of the wrong shape is refused with an error naming the file.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import tempfile
import types
from pathlib import Path

import numpy as np

from sumo_net.errors import JunctionError
from train import network
from train.config import TrainConfig

FORMAT = "sumo-junction-rl/agent"
VERSION = 1
AGENT_FILES = ("agent.json", "config.json", "run.json", "weights.npz")


class AgentError(JunctionError, ValueError):
    """An exported agent directory that is incomplete, tampered with or foreign."""


def is_agent_dir(path: Path) -> bool:
    return (Path(path) / "agent.json").exists()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def export_agent(run_dir: Path, dest: Path, layout: str | None = None, allow_pickle: bool = False) -> Path:
    """Write ``run_dir``'s checkpoint as an agent directory ``dest`` (atomic); a checkpoint of release 0.3
    or older only with ``allow_pickle`` (:class:`train.run_policy.RunPolicy`)."""
    from train.run_policy import RunPolicy

    run_dir, dest = Path(run_dir), Path(dest)
    pol = RunPolicy(run_dir, allow_pickle)
    policy = pol.policy
    arrays = {f"policy/{k}": v.detach().cpu().numpy() for k, v in policy.state_dict().items()}
    arrays["space/action_low"] = np.asarray(policy.action_space.low)
    arrays["space/action_high"] = np.asarray(policy.action_space.high)
    if pol.obs_rms is not None:
        arrays["obs_rms/mean"] = np.asarray(pol.obs_rms.mean, dtype=np.float64)
        arrays["obs_rms/var"] = np.asarray(pol.obs_rms.var, dtype=np.float64)
    if layout is None and (run_dir / "run.json").exists():
        layout = json.loads((run_dir / "run.json").read_text()).get("layout")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.partial-", dir=dest.parent))
    try:
        np.savez(tmp / "weights.npz", **arrays)
        shutil.copyfile(run_dir / "config.json", tmp / "config.json")
        (tmp / "run.json").write_text(json.dumps({"layout": layout}) + "\n")
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "curriculum": pol.curriculum,
            "layout": layout,
            "iteration": pol.state["iteration"],
            "timesteps": pol.state["timesteps"],
            "source": run_dir.name,
            "observation_shape": list(policy.observation_space.shape),
            "normalizer": {"enabled": pol.obs_rms is not None, "clip_obs": pol.clip_obs, "epsilon": pol.epsilon},
            "sha256": {name: _sha256(tmp / name) for name in ("weights.npz", "config.json", "run.json")},
        }
        meta["self_sha256"] = _meta_sha256(meta)
        (tmp / "agent.json").write_text(json.dumps(meta, indent=1) + "\n")
        if dest.exists():
            shutil.rmtree(dest)
        tmp.replace(dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return dest


def _read_meta(root: Path) -> dict:
    extra = sorted(p.name for p in root.iterdir() if p.name not in AGENT_FILES)
    if extra:
        raise AgentError(
            f"{root / extra[0]}: unexpected file in an agent directory (allowed: {', '.join(AGENT_FILES)})"
        )
    for name in AGENT_FILES:
        if not (root / name).is_file():
            raise AgentError(f"{root / name} is missing")
    try:
        meta = json.loads((root / "agent.json").read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise AgentError(f"{root / 'agent.json'}: not JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise AgentError(f"{root / 'agent.json'}: not a {FORMAT} v{VERSION} file")
    if "self_sha256" in meta and meta["self_sha256"] != _meta_sha256(meta):
        raise AgentError(f"{root / 'agent.json'}: corrupt (its content does not match its own SHA-256)")
    _check_meta(root / "agent.json", meta)
    for name, digest in meta["sha256"].items():
        if _sha256(root / name) != digest:
            raise AgentError(f"{root / name}: sha256 does not match agent.json (the file was changed)")
    return meta


#: agent.json's keys; ``self_sha256`` (its own hash) and ``sha256["run.json"]`` since release 0.4
META_KEYS = {"format", "version", "curriculum", "layout", "iteration", "timesteps", "source"}
META_KEYS |= {"observation_shape", "normalizer", "sha256", "self_sha256"}


def _meta_sha256(meta: dict) -> str:
    body = {k: v for k, v in meta.items() if k != "self_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _check_meta(path: Path, meta: dict) -> None:
    """Every field of agent.json of the right kind (so that no later read of it can fail)."""
    unknown = sorted(set(meta) - META_KEYS)
    if unknown:
        raise AgentError(f"{path}: unknown field {unknown[0]!r}")
    hashes, shape, norm = meta.get("sha256"), meta.get("observation_shape"), meta.get("normalizer")
    problems = {
        "sha256": not (
            isinstance(hashes, dict)
            and set(hashes) in ({"weights.npz", "config.json"}, {"weights.npz", "config.json", "run.json"})
            and all(isinstance(v, str) for v in hashes.values())
        ),
        "iteration": not _count(meta.get("iteration")),
        "timesteps": not _count(meta.get("timesteps")),
        "observation_shape": not (
            isinstance(shape, list) and len(shape) == 1 and all(_count(d) and 0 < d < 1_000_000 for d in shape)
        ),
        "normalizer": not (
            isinstance(norm, dict)
            and isinstance(norm.get("enabled"), bool)
            and all(
                isinstance(norm.get(k), int | float)
                and not isinstance(norm.get(k), bool)
                and math.isfinite(norm[k])
                and norm[k] > 0
                for k in ("clip_obs", "epsilon")
            )
        ),
        "curriculum": not isinstance(meta.get("curriculum"), str),
        "layout": not isinstance(meta.get("layout"), str | None),
    }
    bad = [k for k, wrong in problems.items() if wrong]
    if bad:
        raise AgentError(f"{path}: field {bad[0]!r} is missing or of the wrong kind")


def _load_arrays(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:  # object arrays need pickle: refused; numpy's parser raises anything on crafted bytes
        raise AgentError(f"{path}: not a plain numeric npz ({type(exc).__name__}: {exc})") from None


class ExportedPolicy:
    """An exported agent as a policy for :func:`train.evaluate.evaluate_chunk` (same interface as RunPolicy)."""

    def __init__(self, root: Path):
        root = Path(root)
        meta = _read_meta(root)
        self.config = TrainConfig.load(root / "config.json")
        self.state = {"iteration": meta["iteration"], "timesteps": meta["timesteps"]}
        arrays = _load_arrays(root / "weights.npz")
        try:
            self.policy = network.make_policy(
                self.config.ppo, meta["observation_shape"], arrays["space/action_low"], arrays["space/action_high"]
            )
        except (KeyError, ValueError, TypeError) as exc:
            raise AgentError(f"{root / 'weights.npz'}: bad or missing space bounds ({exc})") from None
        expected = self.policy.state_dict()
        given = {k[len("policy/") :]: v for k, v in arrays.items() if k.startswith("policy/")}
        if set(given) != set(expected):
            diff = sorted(set(given) ^ set(expected))
            raise AgentError(f"{root / 'weights.npz'}: tensors do not match the network of config.json ({diff[:3]})")
        for k, v in given.items():
            if v.shape != tuple(expected[k].shape) or v.dtype != np.float32:
                raise AgentError(
                    f"{root / 'weights.npz'}: tensor {k} has shape {v.shape} {v.dtype}, "
                    f"expected {tuple(expected[k].shape)} float32"
                )
        import torch

        self.policy.load_state_dict({k: torch.from_numpy(v) for k, v in given.items()})
        self.policy.set_training_mode(False)
        norm = meta["normalizer"]
        self.clip_obs, self.epsilon = float(norm["clip_obs"]), float(norm["epsilon"])
        self.obs_rms = None
        if norm["enabled"]:
            if "obs_rms/mean" not in arrays or "obs_rms/var" not in arrays:
                raise AgentError(f"{root / 'weights.npz'}: normaliser statistics missing")
            mean, var = arrays["obs_rms/mean"], arrays["obs_rms/var"]
            if mean.shape != tuple(meta["observation_shape"]) or var.shape != mean.shape or mean.dtype.kind != "f":
                raise AgentError(f"{root / 'weights.npz'}: normaliser statistics of shape {mean.shape}, {var.shape}")
            self.obs_rms = types.SimpleNamespace(mean=mean, var=var)

    @property
    def curriculum(self) -> str:
        return self.config.curriculum

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Exactly the run's own normalisation (:meth:`train.run_policy.RunPolicy.normalize`)."""
        from train.run_policy import RunPolicy

        return RunPolicy.normalize(self, obs)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        return self.policy.predict(self.normalize(np.atleast_2d(obs)), deterministic=deterministic)


def export_or_keep(run_dir: Path, dest: Path, layout: str | None, iterations: int, allow_pickle: bool = False) -> bool:
    """Export ``run_dir`` to ``dest``; a finished run whose checkpoint was removed after an earlier
    export keeps the agent at ``dest``, which must be of its last iteration. True if exported."""
    from train.callbacks import checkpoint_dir

    if checkpoint_dir(run_dir).exists():
        export_agent(run_dir, dest, layout=layout, allow_pickle=allow_pickle)
        return True
    meta = Path(dest) / "agent.json"
    try:
        it = json.loads(meta.read_text(encoding="utf-8")).get("iteration")
    except (OSError, ValueError, AttributeError):
        it = None
    if it != iterations:
        raise AgentError(
            f"{run_dir} has no checkpoint to export, and {meta} is "
            + ("missing or unreadable" if it is None else f"of iteration {it}, not {iterations}")
            + "; restore the run's checkpoint or export to the directory that holds its agent"
        )
    return False
