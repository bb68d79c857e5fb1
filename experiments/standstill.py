"""What does a standing-still policy do? The ego's speed over its episodes, sampled as in training.

Drives a run's policy (actions sampled from its Gaussian, as PPO's rollouts do; ``--deterministic``
for the mean, as ``junction eval`` does) without future states on the first scenarios of a split and
prints, per episode, the outcome, the length and the ego's speed: its first values, and over the
second half of the episode the mean, the share of steps below 0 m/s (reversing) and the extremes.

    python experiments/standstill.py results/default-init/agents/four-way_c2_seed1 \\
        --scenarios scenarios/four-way --split train --limit 8

It reads the training split by default: a diagnosis of what the run learned, never a choice. Sampled
actions come from torch's generator, seeded with ``--seed``.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from env.adapters.junction_env import JunctionEnv
from env.task.observation import LAYOUT
from generate.scenario import load_scenario_set
from train.policies import load_policy

EGO = LAYOUT.slices["ego"]  # the ego block: its speed [m/s] first


def episode(env, policy, sid: str, deterministic: bool) -> dict:
    obs, _ = env.reset(options={"scenario": sid, "any_split": True})
    speeds = []
    while True:
        action = np.asarray(policy.predict(obs, deterministic=deterministic)[0])[0]
        obs, _, terminated, truncated, info = env.step(action)
        speeds.append(float(obs[EGO][0]))
        if terminated or truncated:
            break
    v = np.asarray(speeds)
    late = v[len(v) // 2 :]
    return {
        "scenario": sid,
        "outcome": info.get("outcome", "time_out"),
        "steps": len(v),
        "first": np.round(v[:5], 1).tolist(),
        "late_mean": float(late.mean()),
        "late_reversing": float(np.mean(late < 0.0)),
        "late_min": float(late.min()),
        "late_max": float(late.max()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a run directory or an exported agent")
    ap.add_argument("--scenarios", required=True)
    ap.add_argument("--split", default="train")
    ap.add_argument("--limit", type=int, default=8, help="the first this many scenarios of the split")
    ap.add_argument("--deterministic", action="store_true", help="the policy's mean action, not a sample")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sampled actions")
    args = ap.parse_args(argv)
    ids = [s.id for s in load_scenario_set(args.scenarios).split(args.split)][: args.limit]
    if not ids:
        ap.error(f"no scenarios in split {args.split!r} of {args.scenarios}")
    import torch

    torch.manual_seed(args.seed)
    policy, curriculum, config = load_policy(args.run)
    env = JunctionEnv(args.scenarios, split=None, curriculum=curriculum, evaluation=True, config=config)
    try:
        rows = [episode(env, policy, sid, args.deterministic) for sid in ids]
    finally:
        env.close()
    how = "mean actions" if args.deterministic else "sampled actions"
    print(f"{args.run}, {args.split} split, {len(rows)} episodes, {how}")
    for r in rows:
        print(
            f"  {r['scenario']}: {r['outcome']} after {r['steps']} steps; speed first {r['first']} m/s; second half: "
            f"mean {r['late_mean']:.3f} m/s, {100 * r['late_reversing']:.0f} % of steps below 0, "
            f"range [{r['late_min']:.2f}, {r['late_max']:.2f}]"
        )
    print(f"  outcomes: {dict(collections.Counter(r['outcome'] for r in rows))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
