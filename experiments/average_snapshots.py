"""Round 35b (issue 12): one agent whose policy weights are the mean of a run's snapshots (weight averaging,
Nikishin et al. 2018, "Improving stability in deep reinforcement learning with weight averaging"; SWA, Izmailov et
al. 2018). A deviation from the paper and CommonRoad-RL, for diagnosis: the held-out success of a run's late
snapshots moves by 3-4 points from one to the next (docs/results.md item 61); an average of them may sit above the
single one. The normaliser is the last snapshot's (its statistics barely move late in a run).

Usage: python experiments/average_snapshots.py RUN --from-iteration N --out AGENT_DIR
(then `junction eval AGENT_DIR --scenarios ...`: an ordinary exported agent)
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path)
    p.add_argument("--from-iteration", type=int, required=True)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()

    from stable_baselines3.common.save_util import load_from_zip_file

    from train.export import export_agent
    from train.select import snapshots

    snaps = {i: d for i, d in snapshots(args.run).items() if i >= args.from_iteration}
    if not snaps:
        raise SystemExit(f"{args.run}: no snapshots at or after iteration {args.from_iteration}")
    states = [load_from_zip_file(d / "checkpoint" / "model.zip", device="cpu")[1]["policy"] for d in snaps.values()]
    mean = {k: np.mean([s[k].numpy() for s in states], axis=0) for k in states[0]}
    last = snaps[max(snaps)]
    export_agent(last, args.out)
    weights = dict(np.load(args.out / "weights.npz", allow_pickle=False))
    for k, v in mean.items():
        key = f"policy/{k}"
        if weights[key].shape != v.shape:
            raise SystemExit(f"{key}: shape {v.shape} against {weights[key].shape}")
        weights[key] = v.astype(weights[key].dtype)
    np.savez(args.out / "weights.npz", **weights)
    meta = json.loads((args.out / "agent.json").read_text())
    meta["sha256"]["weights.npz"] = hashlib.sha256((args.out / "weights.npz").read_bytes()).hexdigest()
    span = f"{min(snaps)}-{max(snaps)} ({len(snaps)})"
    meta["source"] = f"{args.run.name}: mean of the policy weights of snapshots {span}"
    (args.out / "agent.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"{args.out}: policy weights averaged over {len(snaps)} snapshots ({min(snaps)}-{max(snaps)})")


if __name__ == "__main__":
    main()
