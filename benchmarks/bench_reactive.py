"""Env steps per second of replay against reactive traffic, interleaved in one run.

    python benchmarks/bench_reactive.py --scenarios DIR [--n-envs 1 32 128] [--steps 300] [--repeats 5]

For each repeat and each E, builds the batched VecEnv (``env.adapters.vector.BatchedJunctionVecEnv``,
all envs in this process) once with ``traffic="replay"`` (the trajectory bank) and once with
``traffic="reactive"`` (one libsumo simulation of E tiles), in alternating order, and steps each
``--steps`` vector steps with actions drawn as an untrained policy draws them (N(0, 0.37) clipped),
resets included. Construction (the bank's fill or cache read, the tiled net's build) is not timed.
Prints the median env steps/s by the wall clock and by this process's CPU clock (libsumo runs in
it, so its CPU time is all of the work), the reactive/replay ratio of each repeat's pair, and the
share of a reactive step spent in SUMO (placing the egos, SUMO's step, reading the targets back).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np


def measure(root: Path, n_envs: int, traffic: str, steps: int, seed: int) -> dict:
    from env.adapters.vector import BatchedJunctionVecEnv
    from env.task.config import EnvConfig

    venv = BatchedJunctionVecEnv(root, n_envs=n_envs, config=EnvConfig(traffic=traffic))
    sumo_s = [0.0]
    if traffic == "reactive":  # time the SUMO part of each step
        source = venv.targets
        advance = source.advance

        def timed(ego):
            t = time.perf_counter()
            advance(ego)
            sumo_s[0] += time.perf_counter() - t

        source.advance = timed
    try:
        venv.seed(seed)
        venv.reset()
        rng = np.random.default_rng(seed)
        dim = venv.action_space.shape[0]
        actions = np.clip(rng.normal(scale=0.37, size=(steps + 20, n_envs, dim)), -1, 1).astype(np.float32)
        for k in range(20):  # warm-up: first steps, numba's cache
            venv.step(actions[k])
        sumo_s[0] = 0.0
        wall, cpu = time.perf_counter(), time.process_time()
        for k in range(20, steps + 20):
            venv.step(actions[k])
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    finally:
        venv.close()
    n = steps * n_envs
    return {"wall": n / wall, "cpu": n / cpu, "sumo_share": sumo_s[0] / wall}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenarios", type=Path, required=True, help="a generated scenario set")
    p.add_argument("--n-envs", type=int, nargs="+", default=[1, 32, 128])
    p.add_argument("--steps", type=int, default=300, help="timed vector steps per measurement")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()}")
    rows: dict[tuple[int, str], list[dict]] = {}
    ratios: dict[int, list[float]] = {}
    for r in range(args.repeats):
        for n in args.n_envs:
            order = ("replay", "reactive") if (r + n) % 2 == 0 else ("reactive", "replay")
            got = {t: measure(args.scenarios, n, t, args.steps, seed=r) for t in order}
            for t, m in got.items():
                rows.setdefault((n, t), []).append(m)
            ratios.setdefault(n, []).append(got["reactive"]["cpu"] / got["replay"]["cpu"])
            print(
                f"repeat {r} E={n:4d}: "
                + ", ".join(f"{t} {got[t]['wall']:9,.0f} wall {got[t]['cpu']:9,.0f} cpu" for t in order),
                flush=True,
            )
    print(f"\nload average after: {os.getloadavg()}")
    print("| E | replay, wall | reactive, wall | replay, CPU | reactive, CPU | reactive / replay (CPU) | SUMO share |")
    print("|---|---|---|---|---|---|---|")
    for n in args.n_envs:
        rp, ra = rows[(n, "replay")], rows[(n, "reactive")]

        def med(ms, key):
            return statistics.median(m[key] for m in ms)

        print(
            f"| {n} | {med(rp, 'wall'):,.0f} | {med(ra, 'wall'):,.0f} | {med(rp, 'cpu'):,.0f} | {med(ra, 'cpu'):,.0f} "
            f"| {statistics.median(ratios[n]):.2f} | {med(ra, 'sumo_share'):.0%} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
