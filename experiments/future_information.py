"""How much do the curricula's privileged future states tell beyond the current state? Issue 12.

The curricula show each target's states 1..N steps ahead (N = 4, 0.1 s apart: at most 0.4 s).
A network that sees a target's current position, speed and heading can already guess them by
constant-velocity extrapolation; what the future states add is the error of that guess. This
script reads the trajectory bank of a scenario set (every frame an episode can observe, computed
by SUMO; ``junction generate`` then any training or evaluation fills it) and reports, for each
look-ahead i, the position error of the constant-velocity guess, the speed and heading changes
and, for scale, how far the target moved. Pure numpy over the cached bank: no SUMO is run.

    python experiments/future_information.py scenarios/four-way scenarios/t-junction
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from env.targets.trajectories import TrajectoryBank
from env.task.config import EnvConfig
from generate.scenario import load_scenario_set


def extrapolation_errors(states: np.ndarray, present: np.ndarray, n: int, dt: float) -> dict[str, np.ndarray]:
    """Constant-velocity guess of the state ``n`` frames on, against the bank's: position error [m],
    absolute speed change [m/s] and displacement [m], over every (scenario, frame, slot) present in both."""
    a, b = states[:, :-n], states[:, n:]
    ok = present[:, :-n] & present[:, n:]
    t = n * dt
    gx = a[..., 0] + a[..., 2] * t * np.cos(a[..., 3])
    gy = a[..., 1] + a[..., 2] * t * np.sin(a[..., 3])
    return {
        "error": np.hypot(gx - b[..., 0], gy - b[..., 1])[ok],
        "dv": np.abs(b[..., 2] - a[..., 2])[ok],
        "moved": np.hypot(b[..., 0] - a[..., 0], b[..., 1] - a[..., 1])[ok],
        "turned": np.abs(np.angle(np.exp(1j * (b[..., 3] - a[..., 3]))))[ok],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sets", nargs="+", help="scenario set directories")
    args = ap.parse_args(argv)
    config = EnvConfig()
    for root in args.sets:
        bank = TrajectoryBank(load_scenario_set(root), config)
        if not bank.filled.any():
            ap.error(f"{root}: its trajectory bank is empty (train or evaluate on the set once to fill it)")
        rows = np.flatnonzero(bank.filled)
        dense = [bank.dense(i) for i in rows]
        states, present = np.stack([d[0] for d in dense]), np.stack([d[1] for d in dense])
        print(f"{root}: {len(rows)} scenarios, {int(present.sum())} target frames")
        print("  future    guess error median / p99 / max [m]   |dv| median / p99 [m/s]   moved [m]   |dheading| p99")
        for n in range(1, config.lookahead + 1):
            e = extrapolation_errors(states, present, n, config.step_length)
            err, dv = e["error"], e["dv"]
            print(
                f"  {n} ({n * config.step_length:.1f} s)"
                f"  {np.median(err):6.3f} / {np.percentile(err, 99):5.3f} / {err.max():5.3f}"
                f"          {np.median(dv):5.3f} / {np.percentile(dv, 99):5.3f}"
                f"         {np.median(e['moved']):5.2f}       {np.percentile(e['turned'], 99):5.3f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
