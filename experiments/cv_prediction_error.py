"""How far reactive traffic's constant-velocity future states are from the replay's ground truth.

    python experiments/cv_prediction_error.py SET [SET ...]

For every target in every frame of a set's trajectory bank (replay traffic, where the truth is known),
the state k = 1..4 steps ahead predicted as reactive traffic predicts it, ``x + v cos(h) k dt``,
``y + v sin(h) k dt`` (:meth:`env.targets.reactive.ReactiveTraffic.windows`), against the bank's frame
k steps later; prints the position error's mean, 95th and 99th percentiles and maximum [m].
"""

from __future__ import annotations

import sys

import numpy as np

from env.targets.trajectories import shared_bank
from env.task.config import EnvConfig
from generate.scenario import load_scenario_set


def main(roots: list[str]) -> int:
    config = EnvConfig()
    dt = config.step_length
    for root in roots:
        sset = load_scenario_set(root)
        bank = shared_bank(sset, config)
        bank.fill(np.arange(len(sset.scenarios)))
        print(f"{root}: {len(sset.scenarios)} scenarios")
        errors: dict[int, list[np.ndarray]] = {k: [] for k in range(1, config.lookahead + 1)}
        for i in range(len(sset.scenarios)):  # one scenario's dense frames at a time (the bank is compact)
            st, pr = bank.dense(i)  # (H, M, 4), (H, M)
            h = st.shape[0]
            for k in errors:
                now, later = st[: h - k], st[k:]
                ok = pr[: h - k] & pr[k:]
                px = now[..., 0] + now[..., 2] * np.cos(now[..., 3]) * k * dt
                py = now[..., 1] + now[..., 2] * np.sin(now[..., 3]) * k * dt
                errors[k].append(np.hypot(px - later[..., 0], py - later[..., 1])[ok])
        for k, parts in errors.items():
            err = np.concatenate(parts)
            p95, p99 = np.percentile(err, [95, 99])
            print(f"  {k * dt:.1f} s ahead: mean {err.mean():.3f} m, p95 {p95:.3f}, p99 {p99:.3f}, max {err.max():.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
