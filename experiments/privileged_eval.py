"""How much of a curriculum run's test score is lost to the dropped future states? Issue 12.

``junction eval`` drops every future state, as the paper tests all methods. Curriculum 2 chooses
its dropout with ``pred`` while it trains, and a run whose ``pred`` ends below kappa_1 trains
with future state 1 present but is tested without it. This script evaluates a run twice on the
same scenarios, deterministic: with no future state (as ``junction eval``), and with the
curriculum as in training (curriculum 2: ``pred`` honoured; curriculum 1: phase ``--phase``,
0 = every future state). The difference is what the run still leans on the future states for.

    python experiments/privileged_eval.py results/release-0.2/reproduce/runs/t-junction_c2_seed0 \
        --scenarios scenarios/t-junction --split test
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from env.adapters.junction_env import JunctionEnv
from generate.scenario import load_scenario_set
from train.policies import load_policy


def evaluate(env: JunctionEnv, policy, scenarios) -> dict[str, collections.Counter]:
    """Outcomes per goal direction over ``scenarios``, one deterministic episode each."""
    out: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for sc in scenarios:
        obs, _ = env.reset(options={"scenario": sc.id, "any_split": True})
        while True:
            obs, _, terminated, truncated, info = env.step(np.asarray(policy.predict(obs, deterministic=True)[0])[0])
            if terminated or truncated:
                break
        out[sc.goal.direction][info.get("outcome", "time_out")] += 1
    return out


def summary(by_goal: dict[str, collections.Counter]) -> str:
    total = sum(c["goal"] for c in by_goal.values()) / max(1, sum(sum(c.values()) for c in by_goal.values()))
    parts = [f"{d} {100 * c['goal'] / sum(c.values()):.1f} % ({dict(c)})" for d, c in sorted(by_goal.items())]
    return f"{100 * total:.2f} %; " + "; ".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a run directory or an exported agent")
    ap.add_argument("--scenarios", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--limit", type=int, help="only the first N scenarios of the split")
    ap.add_argument("--phase", type=int, default=0, help="curriculum 1: the phase to evaluate in (0-4)")
    args = ap.parse_args(argv)
    scenarios = load_scenario_set(args.scenarios).split(args.split)[: args.limit]
    if not scenarios:
        ap.error(f"no scenarios in split {args.split!r} of {args.scenarios}")
    policy, curriculum, config = load_policy(args.run)
    if curriculum == "none":
        ap.error(f"{args.run} is standard PPO: it never sees a future state")
    for label, evaluation in (("no future state (junction eval)", True), ("future states as in training", False)):
        env = JunctionEnv(args.scenarios, split=None, curriculum=curriculum, evaluation=evaluation, config=config)
        try:
            if not evaluation and curriculum == "c1":
                env.set_phase(args.phase)
            print(f"{label}: {summary(evaluate(env, policy, scenarios))}", flush=True)
        finally:
            env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
