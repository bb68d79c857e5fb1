"""Training configuration: the paper's Table II as typed, frozen defaults."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from env.task.config import EnvConfig
from env.task.curriculum import C2Config
from generate.layouts import LAYOUTS
from sumo_net.atomic import atomic_write
from sumo_net.config_io import from_dict, is_finite_number
from sumo_net.errors import JunctionError
from sumo_net.jsonio import read_json


class ConfigError(JunctionError, ValueError):
    """A ``config.json`` that cannot be read, or holds unknown keys or bad values (names the file)."""


#: Paper Table II: iterations per layout (generate/layouts.py).
PAPER_ITERATIONS = {kind: f.paper_iterations for kind, f in LAYOUTS.items()}
#: Layouts whose sets are imported, not generated (the paper's T-junction: CommonRoad's ZAM_Tjunction-1), with
#: how to make the default set
IMPORTED_LAYOUTS = {kind: f.import_hint for kind, f in LAYOUTS.items() if f.import_hint}
CURRICULA = ("none", "c1", "c2")
VEC_KINDS = ("batched", "workers", "subproc", "dummy")

#: Settings added after runs and tables were first stored, with the value that reproduces the
#: behaviour from before each existed. A stored ``config.json`` that lacks one was written before it
#: existed, so :meth:`TrainConfig.load` reads it as this old value, not as today's default (a later
#: change of a default must not change what an old run, agent or table resumes with); and
#: ``train.reproduce.config_hash`` leaves a setting out while it holds this value, so that an older
#: table's record and runs still match.
ADDED_SETTINGS = {
    ("ppo", "use_sde"): False,
    ("ppo", "sde_sample_freq"): -1,
    ("ppo", "weight_decay"): 0.0,
    ("ppo", "lr_schedule"): "constant",
    ("c1_ramp",): 0,
    ("oversample_failures",): 0.0,
    ("mid_start",): 0.0,
    ("obs_noise",): 0.0,
    ("snapshot_every",): 0,
    ("env", "ego_v_min"): -13.9,
    ("env", "goal_check"): "position",
    ("c2", "psi_min_speed"): None,
    ("env", "reward", "moving"): 0.0,
    ("env", "reward", "moving_speed"): 1.0,
    ("env", "traffic"): "replay",
}


def added_settings_in(data: dict):
    """``(group, key, old)`` for every setting of :data:`ADDED_SETTINGS` whose group (the dict that
    holds it) ``data`` has; a group missing as a whole is skipped."""
    for (*path, key), old in ADDED_SETTINGS.items():
        group = data
        for name in path:
            group = group.get(name) if isinstance(group, dict) else None
        if isinstance(group, dict):
            yield group, key, old


def fill_added_settings(data: dict) -> dict:
    """``data`` (a stored config dict, changed in place and returned) with every setting of
    :data:`ADDED_SETTINGS` that it lacks set to its old value. A group that is missing as a whole is
    left alone (the dataclass's default fills it, or its absence is reported)."""
    for group, key, old in added_settings_in(data):
        group.setdefault(key, old)
    return data


@dataclass(frozen=True)
class PPOConfig:
    """stable-baselines3 PPO settings; defaults from the paper's Table II."""

    n_envs: int = 32  # parallel environments
    n_steps: int = 512  # time horizon per env and iteration
    # SB3 minibatch; None (the default): the whole batch of n_envs x n_steps, CommonRoad-RL's ppo2.yml
    # ``nminibatches: 1`` (the paper's "batch size 16384" at 32 x 512), 10 gradient steps an iteration at
    # any n_envs or n_steps. A number at or above the batch is stored as None (the same training).
    # Release 0.2's 2048 (80 steps) learned faster early but lost goal directions at the paper's budget
    # where the whole batch kept them (round 19 of experiments/ablate_task.txt, docs/results.md)
    batch_size: int | None = None
    n_epochs: int = 10  # CommonRoad-RL's ppo2.yml ``noptepochs: 10`` (the paper is silent)
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    learning_rate: float = 5e-4
    # "constant" (the paper's Table II gives one learning rate); "linear": from ``learning_rate`` at the
    # first iteration to 0 at the last (SB3's progress_remaining, which counts the whole run across
    # resumes). A deviation for ablation only (round 33, docs/results.md).
    lr_schedule: str = "constant"
    # L2 penalty on the network's weights through Adam's ``weight_decay`` (Cobbe et al. 2019 found it
    # narrows the train/test gap of procedurally generated levels); 0 is the paper's (and Adam's default).
    weight_decay: float = 0.0
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    hidden_layers: int = 8
    hidden_units: int = 64
    activation: str = "tanh"
    # initial log std of the Gaussian policy. SB3's 0 (std 1 on the [-1, 1] box) saturates a third of
    # the actions at a_max, and the friction circle then ends 100% of random episodes within ~3 steps;
    # -1 (std 0.37) lets random episodes last ~60 steps (measured, see README)
    log_std_init: float = -1.0
    # SB3's orthogonal initialisation (gain sqrt 2 in the hidden layers), as CommonRoad-RL's stable-baselines
    # trains. With the whole batch, PyTorch's default initialisation (False; chosen with minibatches of 2048 in
    # round 11, results/init-experiment) passes little input signal at the start and 4 of 8 four-way runs and
    # both moving T-junction runs of the table stood still for 320-650 iterations; with this one the same
    # seeds reached 10 % train success within 13-45 iterations (round 22, docs/results.md item 37)
    ortho_init: bool = True
    norm_obs: bool = True  # VecNormalize, as CommonRoad-RL trains
    # unobserved inputs (empty target slots, dropped future states) reach the network as exactly 0 and do not
    # enter the statistics (train/normalize.py); False: SB3's VecNormalize, where they read (0 - mean) / std
    mask_unobserved: bool = True
    norm_reward: bool = True
    clip_obs: float = 10.0
    # generalised state-dependent exploration (SB3's gSDE, Raffin et al. 2022): the action noise is a
    # linear function of the policy's last hidden layer, with weights redrawn every ``sde_sample_freq``
    # steps (-1: once per rollout), so the noise is consistent over consecutive steps. Off in the paper
    # and in CommonRoad-RL's ppo2.yml.
    use_sde: bool = False
    sde_sample_freq: int = -1

    def __post_init__(self) -> None:
        if not isinstance(self.use_sde, bool):
            raise ValueError(f"ppo.use_sde must be true or false, got {self.use_sde!r}")
        if (
            isinstance(self.sde_sample_freq, bool)
            or not isinstance(self.sde_sample_freq, int)
            or (self.sde_sample_freq < 1 and self.sde_sample_freq != -1)
        ):
            raise ValueError(f"ppo.sde_sample_freq must be -1 or a whole number >= 1, got {self.sde_sample_freq!r}")
        for name in ("n_envs", "n_steps", "n_epochs", "hidden_layers", "hidden_units"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"ppo.{name} must be a whole number >= 1, got {value!r}")
        n = self.samples_per_iteration
        if self.batch_size is not None:
            if isinstance(self.batch_size, bool) or not isinstance(self.batch_size, int) or self.batch_size < 2:
                raise ValueError(
                    f"ppo.batch_size must be a whole number >= 2 or null (the whole batch), got {self.batch_size!r}"
                )
            if self.batch_size >= n:  # the whole batch, in its one stored form (so that equal trainings compare equal)
                object.__setattr__(self, "batch_size", None)
        if self.batch_size is not None and n % self.batch_size:
            raise ValueError(
                f"ppo.batch_size {self.batch_size} must divide the {n} samples of an iteration "
                f"(n_envs {self.n_envs} x n_steps {self.n_steps})"
            )
        if self.lr_schedule not in ("constant", "linear"):
            raise ValueError(f"ppo.lr_schedule must be 'constant' or 'linear', got {self.lr_schedule!r}")
        if not (is_finite_number(self.weight_decay) and self.weight_decay >= 0):
            raise ValueError(f"ppo.weight_decay must be a finite number >= 0, got {self.weight_decay!r}")
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"ppo.activation must be 'tanh' or 'relu', got {self.activation!r}")

    @property
    def samples_per_iteration(self) -> int:
        return self.n_envs * self.n_steps

    @property
    def minibatch(self) -> int:
        """SB3's ``batch_size``: :attr:`batch_size`, or the whole batch when it is None."""
        return self.samples_per_iteration if self.batch_size is None else self.batch_size


@dataclass(frozen=True)
class TrainConfig:
    curriculum: str = "c1"
    iterations: int = 650
    vec: str = "batched"  # batched (all envs in this process), workers, subproc (one live SUMO per process), dummy
    workers: int = 1  # processes for vec="workers"
    seed: int = 0
    split: str = "train"  # scenarios trained on: train, or fit (train without the val split) when tuning
    checkpoint_every: int = 10  # [iterations]
    # [iterations] keep a copy of the checkpoint every so many iterations in RUN/snapshots/itNNNN (a run-like
    # directory `junction eval` and `junction select` read); 0: none. It only copies files: the training is
    # the same with or without it
    snapshot_every: int = 0
    c1_phase_shares: tuple[float, ...] = (0.2, 0.2, 0.2, 0.2, 0.2)  # share of the budget per phase 0..N
    # curriculum 1's ramp [iterations]: over the last c1_ramp iterations before each phase change, the future
    # state the change drops is dropped already in k / (c1_ramp + 1) of the steps (k = 1..c1_ramp), so the
    # change itself moves little. 0: the paper's hard switch (Algorithm 1). The default 40 is a deviation
    # (README, Training): on the 6 curriculum-1 runs of the table, 19 of 24 phase changes fell under 5 points
    # in the 10 iterations after them against 1 of 24 with the hard switch, and test success was higher
    # (docs/results.md items 49-50). Only curriculum 1 reads it
    c1_ramp: int = 40
    # share of training episodes whose scenario is drawn in proportion to its recent failure rate
    # (train/prioritize.py); 0: uniformly, as the paper. A deviation, for the lost-direction mode
    oversample_failures: float = 0.0
    # share of training episodes that start part-way along the route, moving, with the targets at that time
    # (env.adapters.adapter.Engine.set_mid_start); 0: every ego starts where its scenario puts it, as the paper.
    # A deviation, for the lost-direction mode: it puts the ego into turns it would otherwise stop before
    mid_start: float = 0.0
    # sd of Gaussian noise added, in training only, to the observed inputs after normalisation (unobserved ones
    # stay exactly 0; train/normalize.py), as data augmentation against memorising the training scenarios.
    # 0: none, as the paper. A deviation, for the T-junction's generalisation gap (docs/results.md item 58)
    obs_noise: float = 0.0
    ppo: PPOConfig = field(default_factory=PPOConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    c2: C2Config = field(default_factory=C2Config)

    def __post_init__(self) -> None:
        shares = self.c1_phase_shares
        if len(shares) != 5 or abs(sum(shares) - 1.0) > 1e-6 or min(shares) < 0:
            raise ValueError(f"c1_phase_shares needs 5 shares summing to 1, got {self.c1_phase_shares}")
        for name, low in (
            ("iterations", 1),
            ("checkpoint_every", 1),
            ("snapshot_every", 0),
            ("workers", 1),
            ("seed", 0),
            ("c1_ramp", 0),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be a whole number >= {low}, got {value!r}")
        for name in ("oversample_failures", "mid_start"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {value!r}")
        if not is_finite_number(self.obs_noise) or not 0.0 <= self.obs_noise <= 10.0:
            raise ValueError(f"obs_noise must be a number in [0, 10] (sd in normalised units), got {self.obs_noise!r}")
        if self.obs_noise > 0 and not (self.ppo.norm_obs and self.ppo.mask_unobserved):
            raise ValueError("obs_noise needs ppo.norm_obs and ppo.mask_unobserved (it is added in normalised space)")
        if self.curriculum not in CURRICULA:
            raise ValueError(f"curriculum must be one of {', '.join(CURRICULA)}, got {self.curriculum!r}")
        if self.split not in ("train", "fit"):
            raise ValueError(f"split must be train or fit (train without its val part), got {self.split!r}")
        if self.vec not in VEC_KINDS:
            raise ValueError(f"vec must be one of {', '.join(VEC_KINDS)}, got {self.vec!r}")
        if self.vec == "workers" and self.ppo.n_envs % self.workers:
            raise ValueError(f"{self.ppo.n_envs} envs do not split evenly over {self.workers} workers")

    def to_dict(self) -> dict:
        return asdict(self)

    def save(self, path: Path) -> None:
        """Write ``config.json`` atomically."""
        atomic_write(path, json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: Path) -> TrainConfig:
        """Read a ``config.json``; any problem raises :class:`ConfigError` naming the file. A setting
        the file lacks because it was written before the setting existed reads as its old value
        (:data:`ADDED_SETTINGS`), any other as its default."""
        path = Path(path)
        data = read_json(path, ConfigError, missing=f"{path} is missing (is {path.parent} a run directory?)")
        try:
            return cls._from_dict(fill_added_settings(data), path)
        except ConfigError:
            raise
        except (TypeError, ValueError, AttributeError) as exc:
            raise ConfigError(f"{path}: {exc}") from None

    @classmethod
    def _from_dict(cls, data: dict, path: Path) -> TrainConfig:
        return from_dict(cls, data, where=str(path), error=ConfigError)


def _c1_bounds(iterations: int, shares: tuple[float, ...]) -> list[float]:
    """The (0-based, fractional) iterations at which phases 1..N start."""
    bounds, acc = [], 0.0
    for share in shares[:-1]:
        acc += share
        bounds.append(acc * iterations)
    return bounds


def c1_lead(iteration: int, iterations: int, shares: tuple[float, ...], ramp: int, phase: int) -> float:
    """The share of steps in which curriculum 1 drops the next phase's future state early, at a
    (0-based) iteration of ``phase``: k / (ramp + 1) in the k-th of the ``ramp`` iterations before
    the change (whole iterations at or after ``change - ramp``), else 0."""
    bounds = _c1_bounds(iterations, shares)
    if ramp <= 0 or phase >= len(bounds):
        return 0.0
    k = iteration - math.ceil(bounds[phase] - 1e-9 - ramp) + 1
    return k / (ramp + 1) if 1 <= k <= ramp else 0.0


def c1_phase(iteration: int, iterations: int, shares: tuple[float, ...], floor: int = 0) -> int:
    """Curriculum-1 phase at a (0-based) iteration: phases 0..N take consecutive shares of the budget.

    ``floor`` is the phase already reached (a resumed run's checkpoint): the phase never goes below
    it, so extending a run's budget stretches the phases still to come and never re-runs one.
    """
    return max(floor, sum(iteration >= b - 1e-9 for b in _c1_bounds(iterations, shares)))
