"""Training configuration: the paper's Table II as typed, frozen defaults."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from env.config import EnvConfig
from env.curriculum import C2Config

#: Paper Table II: iterations per layout.
PAPER_ITERATIONS = {"four-way": 650, "t-junction": 600}


@dataclass(frozen=True)
class PPOConfig:
    """stable-baselines3 PPO settings; defaults from the paper's Table II."""

    n_envs: int = 32  # parallel environments
    n_steps: int = 512  # time horizon per env and iteration
    # SB3 minibatch: the whole batch, one minibatch, as CommonRoad-RL's ppo2.yml (``nminibatches: 1``); the
    # paper's "batch size 16384" is n_envs x n_steps. So an iteration makes n_epochs full-batch gradient steps
    batch_size: int = 16384
    n_epochs: int = 10  # CommonRoad-RL's ppo2.yml ``noptepochs: 10`` (the paper is silent)
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    learning_rate: float = 5e-4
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
    # SB3's orthogonal initialisation (gain sqrt 2 in the hidden layers) saturates the 8 tanh layers once
    # all 129 inputs are live: curriculum 1's phase 0 learned nothing in 59 iterations with it (0.0 %
    # train success) and reached 52.8 % with PyTorch's default initialisation (results/init-experiment)
    ortho_init: bool = False
    norm_obs: bool = True  # VecNormalize, as CommonRoad-RL trains
    # unobserved inputs (empty target slots, dropped future states) reach the network as exactly 0 and do not
    # enter the statistics (train/normalize.py); False: SB3's VecNormalize, where they read (0 - mean) / std
    mask_unobserved: bool = True
    norm_reward: bool = True
    clip_obs: float = 10.0

    @property
    def samples_per_iteration(self) -> int:
        return self.n_envs * self.n_steps


@dataclass(frozen=True)
class TrainConfig:
    curriculum: str = "c1"
    iterations: int = 650
    vec: str = "batched"  # batched (all envs in this process), workers, subproc (one live SUMO per process), dummy
    workers: int = 1  # processes for vec="workers"
    seed: int = 0
    split: str = "train"  # scenarios trained on: train, or fit (train without the val split) when tuning
    checkpoint_every: int = 10  # [iterations]
    c1_phase_shares: tuple[float, ...] = (0.2, 0.2, 0.2, 0.2, 0.2)  # share of the budget per phase 0..N
    ppo: PPOConfig = field(default_factory=PPOConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    c2: C2Config = field(default_factory=C2Config)

    def __post_init__(self) -> None:
        shares = self.c1_phase_shares
        if len(shares) != 5 or abs(sum(shares) - 1.0) > 1e-6 or min(shares) < 0:
            raise ValueError(f"c1_phase_shares needs 5 shares summing to 1, got {self.c1_phase_shares}")
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {self.iterations}")

    def to_dict(self) -> dict:
        return asdict(self)

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path: Path) -> TrainConfig:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{path}: unknown config key(s): {unknown}")
        ppo = data.pop("ppo", {})
        bad = sorted(set(ppo) - {f.name for f in fields(PPOConfig)})
        if bad:
            raise ValueError(f"{path}: unknown config key(s): {['ppo.' + k for k in bad]}")
        env = EnvConfig.from_dict(data.pop("env", {}), prefix="env.")
        c2 = data.pop("c2", {})
        bad = sorted(set(c2) - {f.name for f in fields(C2Config)})
        if bad:
            raise ValueError(f"{path}: unknown config key(s): {['c2.' + k for k in bad]}")
        c2 = C2Config(**{k: tuple(v) for k, v in c2.items()})
        if "c1_phase_shares" in data:
            data["c1_phase_shares"] = tuple(data["c1_phase_shares"])
        return cls(**data, ppo=PPOConfig(**ppo), env=env, c2=c2)


def c1_phase(iteration: int, iterations: int, shares: tuple[float, ...]) -> int:
    """Curriculum-1 phase at a (0-based) iteration: phases 0..N take consecutive shares of the budget."""
    bounds, acc = [], 0.0
    for share in shares[:-1]:
        acc += share
        bounds.append(acc * iterations)
    return sum(iteration >= b - 1e-9 for b in bounds)
