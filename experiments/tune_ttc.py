"""Re-tune the TTC driver's settings for the current task, on the train split only (issue 12).

Coordinate search over a few of ``train.ttc.TTCConfig``'s settings: each pass tries every value of
one setting with the others fixed and keeps the best (ties keep the current value), for every
setting in turn. The objective is the success rate on the first ``--limit`` scenarios of the
``fit`` split of each given scenario set (summed over the sets, so one setting serves both
layouts); the chosen settings are then evaluated once on the whole ``val`` split. The test split
is never read.

    python experiments/tune_ttc.py --scenarios /work/data/four-way /work/data/t-junction \
        --limit 150 --out results/ttc-tuning.json

Prints each trial and writes every trial, the chosen settings and their ``val`` success.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from env.adapters.junction_env import JunctionEnv
from env.task.config import EnvConfig
from generate.scenario import load_scenario_set
from train.ttc import TTCConfig, TTCPolicy

GRID = {
    "ttc_threshold": (2.0, 2.5, 3.0, 3.5, 4.0),
    "cruise_speed": (8.0, 10.0, 12.0),
    "turn_speed": (5.0, 6.0, 7.0, 8.0),
    "collision_radius": (3.0, 3.5, 4.0, 4.5),
    "max_accel": (2.0, 2.5, 3.5),
}
#: ``--wide``: also slower speeds, shorter horizons and thresholds (CommonRoad's ZAM_Tjunction: slow traffic,
#: 14.7 s episodes, a follower behind the ego)
WIDE_GRID = {
    "ttc_threshold": (1.0, 1.5, 2.0, 2.5, 3.0, 4.0),
    "cruise_speed": (5.0, 6.0, 7.0, 8.0, 10.0, 12.0),
    "turn_speed": (3.0, 4.0, 5.0, 6.0, 7.0),
    "collision_radius": (2.5, 3.0, 3.5, 4.0, 4.5),
    "max_accel": (1.5, 2.0, 2.5, 3.5),
    "horizon": (2.0, 3.0, 5.0),
    "brake": (-3.0, -4.5, -6.0),
}


def run(scenarios: str, ids: list[str], cfg: TTCConfig, env_cfg: EnvConfig) -> dict[str, str]:
    """Outcome of each scenario ``ids`` driven by TTC with ``cfg``."""
    env = JunctionEnv(scenarios, split=None, curriculum="none", evaluation=True, config=env_cfg)
    policy = TTCPolicy(cfg, waypoint_offsets=env_cfg.waypoint_offsets)
    out = {}
    try:
        for sid in ids:
            obs, _ = env.reset(options={"scenario": sid})
            while True:
                action, _ = policy.predict(obs)
                obs, _, terminated, truncated, info = env.step(np.asarray(action)[0])
                if terminated or truncated:
                    break
            out[sid] = info.get("outcome", "time_out")
    finally:
        env.close()
    return out


def success(sets: list[tuple[str, list[str]]], cfg: TTCConfig, env_cfg: EnvConfig) -> tuple[float, list[float]]:
    rates = []
    for root, ids in sets:
        outcomes = run(root, ids, cfg, env_cfg)
        rates.append(sum(o == "goal" for o in outcomes.values()) / len(outcomes))
    return float(np.mean(rates)), rates


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", required=True, help="scenario set directories")
    ap.add_argument("--limit", type=int, default=150, help="fit scenarios per set used for tuning")
    ap.add_argument("--passes", type=int, default=2)
    ap.add_argument("--wide", action="store_true", help="the wider grid (WIDE_GRID)")
    ap.add_argument("--out", type=Path, required=True, help="JSON of every trial and the choice")
    args = ap.parse_args(argv)
    if args.limit < 1 or args.passes < 1:
        ap.error("--limit and --passes must be >= 1")
    env_cfg = EnvConfig()  # a set that prescribes its episode length (CommonRoad) sets it in the env
    tune = [(root, [s.id for s in load_scenario_set(root).split("fit")[: args.limit]]) for root in args.scenarios]
    cfg = TTCConfig()
    best, rates = success(tune, cfg, env_cfg)
    trials = [{"settings": dataclasses.asdict(cfg), "fit_success": best, "per_set": rates}]
    print(f"start {best:.4f} {rates}", flush=True)
    for _ in range(args.passes):
        for name, values in (WIDE_GRID if args.wide else GRID).items():
            for v in values:
                if v == getattr(cfg, name):
                    continue
                trial = dataclasses.replace(cfg, **{name: v})
                score, rates = success(tune, trial, env_cfg)
                trials.append({"settings": dataclasses.asdict(trial), "fit_success": score, "per_set": rates})
                print(f"{name}={v}: {score:.4f} {rates}", flush=True)
                if score > best:
                    best, cfg = score, trial
            print(f"-> {name}={getattr(cfg, name)} ({best:.4f})", flush=True)
    val = {}
    for root in args.scenarios:
        ids = [s.id for s in load_scenario_set(root).split("val")]
        outcomes = run(root, ids, cfg, env_cfg)
        val[root] = sum(o == "goal" for o in outcomes.values()) / len(outcomes)
    report = {
        "command": " ".join(sys.argv),
        "env": env_cfg.to_dict(),
        "limit": args.limit,
        "chosen": dataclasses.asdict(cfg),
        "fit_success": best,
        "val_success": val,
        "trials": trials,
    }
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps({"chosen": report["chosen"], "fit_success": best, "val_success": val}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
