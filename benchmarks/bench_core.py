"""CPU time of ``JunctionCore.apply`` and ``JunctionCore.observe`` alone, on a synthetic scene.

    python benchmarks/bench_core.py [--n-envs 1 32 512]

A straight 80 m road (no SUMO), every env's ego 10 m along it, 5 targets at random around the
origin; times each call with the process's CPU clock (robust to outside load), microseconds per
call. Run it on two commits (PYTHONPATH=<worktree>) to compare them.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import shapely

from env.physics.road import RoadGeometry
from env.task.config import EnvConfig
from env.task.core import JunctionCore


def straight_road(length: float = 80.0, ds: float = 0.25) -> RoadGeometry:
    s = np.arange(0.0, length + 1e-9, ds)
    n = len(s)
    return RoadGeometry(
        lanes=("a", "b"),
        ds=ds,
        xy=np.column_stack([s, np.zeros(n)]),
        heading=np.zeros(n),
        curvature=np.zeros(n),
        half_width=np.full(n, 1.75),
        clear_left=np.full(n, 5.25),
        clear_right=np.full(n, 1.75),
        boundary=np.full(n, 1.75),
        goal_s=(70.0, 75.0),
        goal_half_width=1.75,
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n-envs", type=int, nargs="+", default=[1, 32, 512])
    args = ap.parse_args()
    road = straight_road()
    print(f"cores={os.cpu_count()}")
    for n_envs in args.n_envs:
        core = JunctionCore(n_envs, EnvConfig(), shapely.box(-5, -1.75, 85, 5.25))
        for e in range(n_envs):
            core.reset(e, road, 10.0, 3.0, 0.5)
        rng = np.random.default_rng(0)
        states = rng.normal(size=(n_envs, 5, 5, 4)) * 10
        present, sizes = np.ones((n_envs, 5, 5), dtype=bool), np.ones((n_envs, 5, 2))
        action = np.zeros((n_envs, 2))
        action[:, 1] = 0.1
        core.observe(states, present, sizes, first=True)
        core.apply(action)
        core.observe(states, present, sizes)  # warm-up (and compile, without a cache)
        n = max(20, 2000 // n_envs)
        c0 = time.process_time()
        for _ in range(n):
            core.apply(action)
        c1 = time.process_time()
        for _ in range(n):
            core.observe(states, present, sizes)
        c2 = time.process_time()
        print(f"E={n_envs}: apply {(c1 - c0) / n * 1e6:.1f} us, observe {(c2 - c1) / n * 1e6:.1f} us (CPU)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
