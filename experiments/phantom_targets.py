"""Does an agent that waits alone on the road wait for a phantom target? Issue 12, one diagnostic.

With masked normalisation (train/normalize.py) an empty target slot reaches the network as exactly
0: the running mean of the observed targets, i.e. a target of average position, speed and heading
in the ego frame. A road with no target on it then reads as five "average" targets. This script
drives a run's policy (deterministic, no future states, as ``junction eval``) on the first
``--count`` scenarios of one goal direction, twice from the same start:

1. as trained;
2. "far": from the step the ego has been alone (no target observed) and slower than 0.5 m/s for
   ``--wait`` steps, every empty slot of the current state is filled with a parked target far
   behind the ego (``--far`` metres, speed 0, heading 0), a reading that means "nothing near".

If the waiting agent drives on in (2), the empty-slot reading is what it waits for; if it still
waits, or leaves the road, it waits because it never learned (or lost) the turn.

    python experiments/phantom_targets.py results/agents/four-way_c1_seed0 \
        --scenarios scenarios/four-way --split test --direction left --count 8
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

NOW = LAYOUT.slices["targets_now"]


def fill_far(obs: np.ndarray, far: float) -> np.ndarray:
    """Empty slots of the current state read as a parked target ``far`` metres behind the ego."""
    out = obs.copy()
    slots = out[NOW].reshape(-1, 4)
    empty = ~np.any(slots != 0.0, axis=1)
    slots[empty] = (-far, 0.0, 0.0, 0.0)
    out[NOW] = slots.reshape(-1)
    return out


def episode(env, policy, sid: str, far: float | None, wait: int) -> dict:
    obs, _ = env.reset(options={"scenario": sid, "any_split": True})
    k, still, filled_from = 0, 0, None
    while True:
        alone = not np.abs(obs[NOW]).any()
        still = still + 1 if alone and obs[LAYOUT.slices["ego"]][0] < 0.5 else 0
        if far is not None and filled_from is None and still >= wait:
            filled_from = k
        seen = fill_far(obs, far) if filled_from is not None else obs
        action = np.asarray(policy.predict(seen, deterministic=True)[0])[0]
        obs, _, terminated, truncated, info = env.step(action)
        k += 1
        if terminated or truncated:
            break
    return {"scenario": sid, "outcome": info.get("outcome", "time_out"), "steps": k, "filled_from": filled_from}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a run directory or an exported agent")
    ap.add_argument("--scenarios", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--direction", required=True, choices=("left", "straight", "right"))
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--wait", type=int, default=30, help="steps alone and slower than 0.5 m/s before filling")
    ap.add_argument("--far", type=float, default=80.0, help="[m] behind the ego, for the filled slots")
    args = ap.parse_args(argv)
    sset = load_scenario_set(args.scenarios)
    ids = [s.id for s in sset.split(args.split) if s.goal.direction == args.direction][: args.count]
    if not ids:
        ap.error(f"no {args.direction} scenarios in split {args.split!r} of {args.scenarios}")
    policy, curriculum, config = load_policy(args.run)
    env = JunctionEnv(args.scenarios, split=None, curriculum=curriculum, evaluation=True, config=config)
    try:
        for label, far in (("as trained", None), (f"empty slots read as a target {args.far:g} m behind", args.far)):
            rows = [episode(env, policy, sid, far, args.wait) for sid in ids]
            print(f"{label}: {dict(collections.Counter(r['outcome'] for r in rows))}")
            for r in rows:
                print("  ", r)
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
