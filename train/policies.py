"""Policies usable by evaluation: a trained run, the TTC driver, random actions."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from env.task.config import EnvConfig
from train.callbacks import checkpoint_dir
from train.config import TrainConfig


class RunPolicy:
    """A trained run's checkpoint: PPO model plus its frozen VecNormalize observation statistics."""

    def __init__(self, run_dir: Path):
        from train.checkpoint import load_model, read_normalizer, read_state

        ck = checkpoint_dir(Path(run_dir))
        if not (ck / "model.zip").exists():
            raise FileNotFoundError(f"no trained model in {ck} (model.zip missing)")
        self.config = TrainConfig.load(Path(run_dir) / "config.json")
        self.state = read_state(Path(run_dir))  # checks the files against their hashes
        self.model = load_model(Path(run_dir), None)
        self.obs_rms, self.clip_obs, self.epsilon = None, 10.0, 1e-8
        norm = ck / "vecnormalize.pkl"
        if self.config.ppo.norm_obs and not norm.exists():
            raise FileNotFoundError(f"{norm} is missing: the model was trained on normalised observations")
        if norm.exists():
            vn = read_normalizer(Path(run_dir))
            if vn.norm_obs:
                self.obs_rms, self.clip_obs, self.epsilon = vn.obs_rms, vn.clip_obs, vn.epsilon

    @property
    def curriculum(self) -> str:
        return self.config.curriculum

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        if self.config.ppo.mask_unobserved:
            from train.normalize import normalize_observation

            return normalize_observation(obs, self.obs_rms.mean, self.obs_rms.var, self.clip_obs, self.epsilon)
        z = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        return self.model.predict(self.normalize(np.atleast_2d(obs)), deterministic=deterministic)


def load_policy(
    spec: str | Path, seed: int = 0, env_config: EnvConfig | None = None, layout: str | None = None
) -> tuple[object, str, EnvConfig]:
    """``"ttc"``, ``"random"``, a run directory or an exported agent directory (``junction reproduce
    --export``): the policy, its curriculum and its env config. The baselines have no config of their
    own: they drive on ``env_config`` (default: ``EnvConfig()``), e.g. the task of the runs they sit
    beside in a table; TTC with the settings tuned for ``layout`` (:func:`train.ttc.ttc_config`)."""
    from train.export import ExportedPolicy, is_agent_dir
    from train.ttc import RandomPolicy, TTCPolicy, ttc_config

    if spec in ("ttc", "random"):
        env_config = env_config or EnvConfig()
        if spec == "ttc":
            return TTCPolicy(ttc_config(layout), waypoint_offsets=env_config.waypoint_offsets), "none", env_config
        return RandomPolicy(seed=seed), "none", env_config
    pol = ExportedPolicy(Path(spec)) if is_agent_dir(Path(spec)) else RunPolicy(Path(spec))
    return pol, pol.curriculum, pol.config.env


def snapshot_run(run_dir: Path, dest: Path) -> Path:
    """Copy a run's config and checkpoint to ``dest`` (a run that is still training swaps its
    checkpoint; evaluation workers must all read the same one)."""
    from train.checkpoint import copy_run
    from train.export import is_agent_dir

    if is_agent_dir(run_dir):  # an exported agent never changes: read it in place
        return Path(run_dir)
    return copy_run(run_dir, dest)
