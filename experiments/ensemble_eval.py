"""Issue 12, a diagnostic beyond the paper's method: an ensemble of exported agents that drives with the mean of
their deterministic actions (each agent normalises the observation with its own statistics). Not a default and not
in the table: it measures how much of the held-out gap is one agent's idiosyncratic errors (item 59: failures that
one agent makes and the others do not) rather than scenarios every agent gets wrong.

With ``--shield``, the TTC driver's brake (train/ttc.py: its time to collision below its threshold, tuned on the
train split) overrides the ensemble's longitudinal action; steering stays the agents'. Also beyond the paper: it
measures what a rule-based safety layer adds to agents whose held-out failures TTC mostly solves (item 59).

Usage: python experiments/ensemble_eval.py --scenarios DIR --split SPLIT --out REPORT.json [--shield] AGENT...
(the report is a `junction eval` report: train.report_io, readable by experiments/hard_scenarios.py)
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np


class EnsemblePolicy:
    def __init__(self, members: list):
        self.members = members

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        actions = [np.asarray(m.predict(obs, deterministic=True)[0]) for m in self.members]
        return np.mean(actions, axis=0), None


class ShieldPolicy:
    """``inner``'s actions, with TTC's longitudinal action wherever TTC brakes (raw observations)."""

    def __init__(self, inner, ttc):
        self.inner, self.ttc = inner, ttc
        self.overrides = 0

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        action = np.array(self.inner.predict(obs, deterministic=True)[0], dtype=np.float32, copy=True)
        rows = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        for i, o in enumerate(rows):
            if self.ttc.time_to_collision(o) < self.ttc.cfg.ttc_threshold:
                action[i, 1] = self.ttc.predict(o)[0][0, 1]
                self.overrides += 1
        return action, None


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("agents", nargs="+", type=Path)
    p.add_argument("--scenarios", type=Path, required=True)
    p.add_argument("--split", default="val", choices=("train", "val", "fit"))
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--shield", action="store_true", help="TTC's brake overrides the longitudinal action")
    args = p.parse_args()

    from generate.scenario import load_scenario_set
    from train.evaluate import build_report, evaluate_policy
    from train.policies import load_policy
    from train.report_io import write_report

    loaded = [load_policy(str(a)) for a in args.agents]
    curricula = {c for _, c, _ in loaded}
    configs = {cfg for _, _, cfg in loaded}
    if len(curricula) != 1 or len(configs) != 1:
        sys.exit(f"the agents must share one curriculum and one env config, got {sorted(curricula)}")
    config = configs.pop()
    policy = EnsemblePolicy([pol for pol, _, _ in loaded])
    if args.shield:
        from train.ttc import TTCPolicy

        policy = ShieldPolicy(policy, TTCPolicy(waypoint_offsets=config.waypoint_offsets))
    sset = load_scenario_set(args.scenarios)
    ids = [s.id for s in sset.split(args.split)]
    results = evaluate_policy(policy, curricula.pop(), config, str(args.scenarios), ids)
    name = ("shielded " if args.shield else "") + "ensemble: " + ", ".join(map(str, args.agents))
    command = shlex.join(["python", *sys.argv])
    report = build_report(name, args.scenarios, sset, args.split, len(ids), results, None, command)
    if args.shield:
        report["shield_overrides"] = policy.overrides  # steps on which TTC's brake replaced the agents' action
    write_report(args.out, report)
    by_goal = ", ".join(f"{g} {100 * sub['success_rate']:.2f}" for g, sub in report.get("by_goal", {}).items())
    print(f"{report['policy']} on {args.scenarios} [{args.split}]: {100 * report['success_rate']:.2f} % ({by_goal})")


if __name__ == "__main__":
    main()
