"""A trained run's checkpoint as a policy for evaluation and export."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from train.callbacks import checkpoint_dir
from train.config import TrainConfig


class RunPolicy:
    """A trained run's checkpoint: its policy plus its frozen observation statistics.

    A checkpoint of release 0.3 or older (SB3's pickled ``model.zip`` and ``vecnormalize.pkl``) is read only
    with ``allow_pickle`` (unpickling runs any code the files carry); otherwise it is refused by name.
    """

    def __init__(self, run_dir: Path, allow_pickle: bool = False):
        from train.checkpoint import is_legacy, read_state

        run_dir = Path(run_dir)
        ck = checkpoint_dir(run_dir)
        if not (ck / "state.json").exists():
            raise FileNotFoundError(f"no trained model in {ck} (state.json missing)")
        self.config = TrainConfig.load(run_dir / "config.json")
        self.state = read_state(run_dir, allow_pickle)  # checks every file against its hash
        self.obs_rms, self.clip_obs, self.epsilon = None, 10.0, 1e-8
        if is_legacy(self.state):
            self._load_legacy(run_dir, ck)
        else:
            self._load(run_dir)

    def _load(self, run_dir: Path) -> None:
        import types

        from train.checkpoint import CheckpointError, load_policy_weights, read_normalizer_arrays
        from train.network import make_policy

        model = self.state["model"]
        try:
            policy = make_policy(self.config.ppo, model["observation_shape"], model["action_low"], model["action_high"])
        except (TypeError, ValueError) as exc:
            raise CheckpointError(f"{checkpoint_dir(run_dir) / 'state.json'}: bad spaces ({exc})") from None
        load_policy_weights(run_dir, policy, self.state)
        policy.set_training_mode(False)
        self.model = policy  # predict(obs, deterministic=...) as PPO's
        found = read_normalizer_arrays(run_dir, self.state)
        if self.config.ppo.norm_obs and (found is None or not found[1]["norm_obs"]):
            raise CheckpointError(  # the state and config.json disagree: a changed file, named
                f"{checkpoint_dir(run_dir)}: no normaliser, but the model was trained on normalised observations"
            )
        if found is not None and found[1]["norm_obs"]:
            arrays, settings = found
            self.obs_rms = types.SimpleNamespace(mean=arrays["obs_rms/mean"], var=arrays["obs_rms/var"])
            self.clip_obs, self.epsilon = settings["clip_obs"], settings["epsilon"]

    def _load_legacy(self, run_dir: Path, ck: Path) -> None:
        from train.checkpoint import _legacy_normalizer, load_model

        self.model = load_model(run_dir, None, allow_pickle=True)
        norm = ck / "vecnormalize.pkl"
        if self.config.ppo.norm_obs and not norm.exists():
            raise FileNotFoundError(f"{norm} is missing: the model was trained on normalised observations")
        if norm.exists():
            vn = _legacy_normalizer(run_dir)
            if vn.norm_obs:
                self.obs_rms, self.clip_obs, self.epsilon = vn.obs_rms, vn.clip_obs, vn.epsilon

    @property
    def policy(self):
        """The SB3 ``ActorCriticPolicy``."""
        return getattr(self.model, "policy", self.model)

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
