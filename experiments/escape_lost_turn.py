"""Issue 12, round 15: can a run that lost a turn at the full budget get it back by exploring again?

Copies a finished run (every file taken from a git commit, since finished runs' checkpoints are
removed once exported; RUN is the run's path in that commit), as ``OUT/control``, ``OUT/stdreset``, ``OUT/mid50`` and
``OUT/sigma100``; in
``stdreset`` the policy's log-std is set back to ``log(--std)`` (SB3's initial 0.36 by default;
the checkpoint's sha256 in ``state.json`` is updated), in ``mid50`` the config's ``mid_start`` is
0.5 (half the training episodes start at a uniform point of the route, moving along it), in
``sigma100`` a collision, leaving the road and a dynamics violation cost -100 instead of -1000. Then
resume each with ``junction train --resume RUN --iterations N+EXTRA`` and evaluate it on ``val``;
the commands are printed.

Usage::

    python experiments/escape_lost_turn.py reproduce/runs/four-way_c1_seed0 --commit 28e6a1e \
        --out /work/data/escape
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import shutil
import subprocess
from pathlib import Path

FILES = ("model.zip", "state.json", "vecnormalize.pkl")


def copy_run(run: Path, commit: str, dest: Path) -> None:
    if dest.exists():
        shutil.rmtree(dest)
    (dest / "checkpoint").mkdir(parents=True)
    for name in ("config.json", "progress.csv", "run.json", *(f"checkpoint/{f}" for f in FILES)):
        show = ["git", "show", f"{commit}:{run.as_posix()}/{name}"]
        blob = subprocess.run(show, capture_output=True, check=True).stdout
        (dest / name).write_bytes(blob)


def reset_std(run: Path, std: float) -> tuple[list[float], list[float]]:
    import torch
    from stable_baselines3 import PPO

    ckpt = run / "checkpoint"
    model = PPO.load(ckpt / "model.zip", device="cpu")
    before = model.policy.log_std.detach().exp().tolist()
    with torch.no_grad():
        model.policy.log_std.fill_(math.log(std))
    model.save(ckpt / "model.zip")
    state = json.loads((ckpt / "state.json").read_text())
    state["files"]["model.zip"] = hashlib.sha256((ckpt / "model.zip").read_bytes()).hexdigest()
    (ckpt / "state.json").write_text(json.dumps(state, indent=1) + "\n")
    return before, model.policy.log_std.detach().exp().tolist()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, help="a finished run directory, path relative to the repository root")
    p.add_argument("--commit", required=True, help="a commit that holds the run's final checkpoint")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--std", type=float, default=0.36, help="action std to restart from (SB3's initial: 0.36)")
    p.add_argument("--extra", type=int, default=40, help="iterations to train on")
    p.add_argument("--scenarios", default="scenarios/four-way")
    args = p.parse_args()
    iterations = json.loads((args.run / "config.json").read_text())["iterations"] + args.extra
    variants = ("control", "stdreset", "mid50", "sigma100")
    for variant in variants:
        copy_run(args.run, args.commit, args.out / variant)
    before, after = reset_std(args.out / "stdreset", args.std)
    print(f"stdreset: action std {before} -> {after}")
    config = json.loads((args.out / "mid50" / "config.json").read_text())
    config["mid_start"] = 0.5
    (args.out / "mid50" / "config.json").write_text(json.dumps(config, indent=1) + "\n")
    config = json.loads((args.out / "sigma100" / "config.json").read_text())
    config["env"]["reward"].update(collision=-100.0, off_road=-100.0, dynamics=-100.0)
    (args.out / "sigma100" / "config.json").write_text(json.dumps(config, indent=1) + "\n")
    for variant in variants:
        run = args.out / variant
        print(f"junction train --resume {run} --iterations {iterations} --threads 1 --no-progress")
        print(f"junction eval {run} --scenarios {args.scenarios} --split val --out {run}-val.json")


if __name__ == "__main__":
    main()
