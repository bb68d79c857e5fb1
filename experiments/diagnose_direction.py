"""Why does a trained agent lose a goal direction? Issue 12's lost-direction mode, measured.

For the first ``--count`` scenarios of one goal direction in a split, drive the run's policy
(deterministic, no future states, as ``junction eval`` does) twice:

1. as it is: the outcome, the step from which no target is observed any more, and where and how
   the ego ends (speed, action, the 2 m and 25 m waypoints in the ego frame);
2. "pushed": after ``--push-after`` steps, whenever the ego is slower than 1 m/s, the acceleration
   action is raised to at least ``--push`` (in [-1, 1]; 0.15 = 1.7 m/s^2). An agent that stops
   only because of traffic then completes the route; one that never learned the turn does not;
3. with ``--far M``, also "far": once the ego has been alone (no target observed) and slower than
   0.5 m/s for ``--wait`` steps, every empty slot of the current state is filled with a parked target
   M metres behind the ego. With masked normalisation an empty slot reads as exactly 0, the mean of
   the observed targets, so an empty road reads as five "average" targets; an agent that waits for
   them drives on here (docs/results.md item 24).

    python experiments/diagnose_direction.py /work/data/ablate/t150_c1_s1 \
        --scenarios /work/data/four-way --split val --direction right --count 8
    python experiments/diagnose_direction.py results/release-0.2/agents/four-way_c1_seed0 \
        --scenarios scenarios/four-way --split test --direction left --count 8 --far 80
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

S = LAYOUT.slices
NOW = S["targets_now"]


def fill_far(obs: np.ndarray, far: float) -> np.ndarray:
    """Empty slots of the current state read as a parked target ``far`` metres behind the ego."""
    out = obs.copy()
    slots = out[NOW].reshape(-1, 4)
    slots[~np.any(slots != 0.0, axis=1)] = (-far, 0.0, 0.0, 0.0)
    out[NOW] = slots.reshape(-1)
    return out


def episode(
    env, policy, sid: str, push: float | None, push_after: int, far: float | None = None, wait: int = 30
) -> dict:
    obs, _ = env.reset(options={"scenario": sid, "any_split": True})
    k, alone_from, pushes, still, filled_from = 0, None, 0, 0, None
    while True:
        alone = not np.abs(obs[NOW]).any()
        still = still + 1 if alone and obs[S["ego"]][0] < 0.5 else 0
        if far is not None and filled_from is None and still >= wait:
            filled_from = k
        seen = fill_far(obs, far) if filled_from is not None else obs
        action = np.asarray(policy.predict(seen, deterministic=True)[0])[0].copy()
        if alone_from is None and alone:
            alone_from = k
        if push is not None and k >= push_after and obs[S["ego"]][0] < 1.0 and action[1] < push:
            action[1] = push
            pushes += 1
        obs, _, terminated, truncated, info = env.step(action)
        k += 1
        if terminated or truncated:
            break
    wp = obs[S["path"]].reshape(5, 3)
    return {
        "scenario": sid,
        "outcome": info.get("outcome", "time_out"),
        "steps": k,
        "alone_from": alone_from,
        "v": float(obs[S["ego"]][0]),
        "action": action.round(3).tolist(),
        "wp_first": wp[0, :2].round(2).tolist(),
        "wp_last": wp[-1, :2].round(1).tolist(),
        "pushed_steps": pushes,
        **({} if far is None else {"filled_from": filled_from}),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a run directory or an exported agent")
    ap.add_argument("--scenarios", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--direction", required=True, choices=("left", "straight", "right"))
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--push", type=float, default=0.15)
    ap.add_argument("--push-after", type=int, default=120)
    ap.add_argument("--far", type=float, help="[m] also drive with empty slots read as a target this far behind")
    ap.add_argument("--wait", type=int, default=30, help="with --far: steps alone below 0.5 m/s before filling")
    args = ap.parse_args(argv)
    sset = load_scenario_set(args.scenarios)
    ids = [s.id for s in sset.split(args.split) if s.goal.direction == args.direction][: args.count]
    if not ids:
        ap.error(f"no {args.direction} scenarios in split {args.split!r} of {args.scenarios}")
    policy, curriculum, config = load_policy(args.run)
    env = JunctionEnv(args.scenarios, split=None, curriculum=curriculum, evaluation=True, config=config)
    try:
        passes = [("as trained", None, None), (f"pushed (accel >= {args.push} below 1 m/s)", args.push, None)]
        if args.far is not None:
            passes.append((f"empty slots read as a target {args.far:g} m behind", None, args.far))
        for label, push, far in passes:
            rows = [episode(env, policy, sid, push, args.push_after, far, args.wait) for sid in ids]
            print(f"{label}: {dict(collections.Counter(r['outcome'] for r in rows))}")
            for r in rows:
                print("  ", r)
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
