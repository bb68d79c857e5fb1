"""How does a trained agent collide? The anatomy of its collisions, by goal direction.

Drives a run's policy (deterministic, no future states, as ``junction eval`` does) on the
scenarios of one split and, for every episode that ends in a collision, reads the last
observation: the ego's speed and the step, and the nearest observed target
(the one it hit, within a car's length), classified by where it was and where it headed in the
ego frame (x forward, y left):

* ``rear-ended``: behind the ego, heading the same way (the ego was slow or stopped in its path);
* ``ran into``: ahead, heading the same way;
* ``oncoming``: heading against the ego (a left turn cutting across oncoming traffic);
* ``from the right`` / ``from the left``: crossing, moving to the ego's left / right.

    python experiments/collision_anatomy.py results/agents/four-way_none_seed0 \\
        --scenarios scenarios/four-way --split val --direction left

It uses a validation split by default (part of the train split): a diagnosis, never a choice.
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from env.adapters.junction_env import JunctionEnv
from env.task.observation import LAYOUT
from generate.scenario import load_scenario_set
from train.policies import load_policy

S = LAYOUT.slices


def kind_of(x: float, y: float, heading: float) -> str:
    """The class of a target at (x, y) with ``heading`` in the ego frame (see the module doc)."""
    h = math.atan2(math.sin(heading), math.cos(heading))  # (-pi, pi]
    if abs(h) <= math.pi / 4:
        return "rear-ended" if x < 0 else "ran into"
    if abs(h) >= 3 * math.pi / 4:
        return "oncoming"
    return "from the right" if h > 0 else "from the left"


def episode(env, policy, sid: str) -> dict:
    obs, _ = env.reset(options={"scenario": sid, "any_split": True})
    steps = 0
    while True:
        action = np.asarray(policy.predict(obs, deterministic=True)[0])[0]
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    row = {"scenario": sid, "outcome": info.get("outcome", "time_out"), "steps": steps}
    if row["outcome"] != "collision":
        return row
    slots = obs[S["targets_now"]].reshape(-1, 4)
    live = np.any(slots != 0.0, axis=1)
    row.update(v=float(obs[S["ego"]][0]))
    if live.any():
        dist = np.hypot(slots[:, 0], slots[:, 1])
        dist[~live] = np.inf
        x, y, v, h = (float(a) for a in slots[int(np.argmin(dist))])
        row.update(kind=kind_of(x, y, h), target_xy=(round(x, 1), round(y, 1)), target_v=round(v, 1))
    else:
        row.update(kind="no target observed")
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a run directory or an exported agent")
    ap.add_argument("--scenarios", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--direction", choices=("left", "straight", "right"), help="default: every direction")
    ap.add_argument("--limit", type=int, help="at most this many scenarios")
    args = ap.parse_args(argv)
    sset = load_scenario_set(args.scenarios)
    ids = [s.id for s in sset.split(args.split) if args.direction in (None, s.goal.direction)][: args.limit]
    if not ids:
        ap.error(f"no {args.direction or ''} scenarios in split {args.split!r} of {args.scenarios}")
    direction = {s.id: s.goal.direction for s in sset.scenarios}
    policy, curriculum, config = load_policy(args.run)
    env = JunctionEnv(args.scenarios, split=None, curriculum=curriculum, evaluation=True, config=config)
    try:
        rows = [episode(env, policy, sid) for sid in ids]
    finally:
        env.close()
    print(f"{args.run}, {args.split} split, {len(rows)} episodes")
    for goal in ("left", "straight", "right"):
        mine = [r for r in rows if direction[r["scenario"]] == goal]
        if not mine:
            continue
        hits = [r for r in mine if r["outcome"] == "collision"]
        outcomes = dict(collections.Counter(r["outcome"] for r in mine))
        print(f"  {goal}: {len(mine)} episodes, {outcomes}")
        if not hits:
            continue
        kinds = collections.Counter(r["kind"] for r in hits)
        stopped = sum(r["v"] < 0.5 for r in hits)
        print(
            f"    collisions by kind: {dict(kinds.most_common())}; ego below 0.5 m/s in {stopped} of {len(hits)}; "
            f"median ego speed {np.median([r['v'] for r in hits]):.1f} m/s at step "
            f"{np.median([r['steps'] for r in hits]):.0f} (0.1 s each)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
