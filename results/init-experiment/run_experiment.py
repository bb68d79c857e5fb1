"""The initialisation experiment behind PPOConfig.ortho_init (results/init-experiment/*.csv).

Curriculum 1 held in phase 0 (every future state visible) for 100 iterations, seed 0, paper config,
with SB3's orthogonal init ("ortho") or PyTorch's default init ("default"):

    python results/init-experiment/run_experiment.py {ortho,default}
"""

import dataclasses
import sys
from pathlib import Path

from train.config import PPOConfig, TrainConfig
from train.run import train

ortho = sys.argv[1] == "ortho"
cfg = TrainConfig(
    curriculum="c1",
    iterations=100,
    seed=0,
    c1_phase_shares=(1.0, 0.0, 0.0, 0.0, 0.0),
    ppo=dataclasses.replace(PPOConfig(), ortho_init=ortho),
)
run = Path(f"runs/init-experiment/{sys.argv[1]}")
run.mkdir(parents=True, exist_ok=True)
cfg.save(run / "config.json")
sys.exit(train(run, cfg, Path("scenarios/four-way"), progress=False, threads=1))
