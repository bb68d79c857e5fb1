"""Policies usable by evaluation: a trained run (:class:`train.run_policy.RunPolicy`), an exported
agent (:class:`train.export.ExportedPolicy`), the TTC driver, random actions."""

from __future__ import annotations

from pathlib import Path

from env.task.config import EnvConfig
from train.run_policy import RunPolicy


def load_policy(
    spec: str | Path,
    seed: int = 0,
    env_config: EnvConfig | None = None,
    layout: str | None = None,
    allow_pickle: bool = False,
) -> tuple[object, str, EnvConfig]:
    """``"ttc"``, ``"random"``, a run directory or an exported agent directory (``junction reproduce
    --export``): the policy, its curriculum and its env config. The baselines have no config of their
    own: they drive on ``env_config`` (default: ``EnvConfig()``), e.g. the task of the runs they sit
    beside in a table; TTC with the settings tuned for ``layout`` (:func:`train.ttc.ttc_config`).
    ``allow_pickle``: see :class:`RunPolicy`."""
    from train.export import ExportedPolicy, is_agent_dir
    from train.ttc import RandomPolicy, TTCPolicy, ttc_config

    if spec in ("ttc", "random"):
        env_config = env_config or EnvConfig()
        if spec == "ttc":
            return TTCPolicy(ttc_config(layout), waypoint_offsets=env_config.waypoint_offsets), "none", env_config
        return RandomPolicy(seed=seed), "none", env_config
    pol = ExportedPolicy(Path(spec)) if is_agent_dir(Path(spec)) else RunPolicy(Path(spec), allow_pickle)
    return pol, pol.curriculum, pol.config.env


def snapshot_run(run_dir: Path, dest: Path) -> Path:
    """Copy a run's config and checkpoint to ``dest`` (a run that is still training swaps its
    checkpoint; evaluation workers must all read the same one)."""
    from train.checkpoint import copy_run
    from train.export import is_agent_dir

    if is_agent_dir(run_dir):  # an exported agent never changes: read it in place
        return Path(run_dir)
    return copy_run(run_dir, dest)
