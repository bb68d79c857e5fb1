"""The PPO model of a run's config (SB3), one builder for new runs, resumes and checkpoint loads.

Its own module so that ``train.checkpoint`` (which rebuilds a model to load weights into) and
``train.run`` (which trains one) both import it without importing each other.
"""

from __future__ import annotations

from pathlib import Path

from train.config import TrainConfig


def build_model(cfg: TrainConfig, venv, tb_dir: Path | None = None):
    """A new PPO model; TensorBoard is written by :class:`train.progress.ProgressLog`, not by SB3
    (``tb_dir`` is accepted for older callers and unused)."""
    import torch
    from stable_baselines3 import PPO

    p = cfg.ppo
    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[p.activation]
    arch = [p.hidden_units] * p.hidden_layers
    policy_kwargs = {
        "net_arch": {"pi": arch, "vf": arch},
        "activation_fn": activation,
        "log_std_init": p.log_std_init,
        "ortho_init": p.ortho_init,
    }
    if p.weight_decay > 0:  # SB3's own Adam kwargs (eps 1e-5) plus the L2 penalty; at 0 SB3's defaults, untouched
        policy_kwargs["optimizer_kwargs"] = {"eps": 1e-5, "weight_decay": p.weight_decay}
    learning_rate = p.learning_rate
    if p.lr_schedule == "linear":  # to 0 at the run's last iteration (progress_remaining spans resumes)
        from stable_baselines3.common.utils import LinearSchedule

        learning_rate = LinearSchedule(p.learning_rate, 0.0, 1.0)
    return PPO(
        "MlpPolicy",
        venv,
        n_steps=p.n_steps,
        batch_size=p.minibatch,
        n_epochs=p.n_epochs,
        gamma=p.gamma,
        gae_lambda=p.gae_lambda,
        clip_range=p.clip_range,
        learning_rate=learning_rate,
        ent_coef=p.ent_coef,
        vf_coef=p.vf_coef,
        max_grad_norm=p.max_grad_norm,
        use_sde=p.use_sde,
        sde_sample_freq=p.sde_sample_freq,
        seed=cfg.seed,
        verbose=0,
        device="cpu",
        policy_kwargs=policy_kwargs,
    )
