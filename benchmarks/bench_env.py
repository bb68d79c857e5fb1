"""Env steps per second and reset cost: one env, one process, random actions, resets included.

    python benchmarks/bench_env.py [--scenarios DIR] [--steps N] [--repeats R] [--actions uniform|policy]
        [--profile]

Prints the median over repeats, with the machine's core count. Public interfaces only; where a
step's time goes: ``--profile`` (cProfile of one repeat). Before/after a change, interleaved:
benchmarks/bench_compare.py.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", type=Path, help="scenario set (default: a fresh 200-scenario four-way set)")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--actions",
        choices=("uniform", "policy"),
        default="uniform",
        help="uniform in [-1, 1] (default), or N(0, 0.37) clipped, as an untrained policy samples",
    )
    ap.add_argument("--profile", action="store_true", help="print a cProfile of one repeat")
    args = ap.parse_args()

    from env.adapters.junction_env import JunctionEnv
    from generate.sampling import default_settings
    from generate.writer import generate_set

    root = args.scenarios
    if root is None:
        root = Path(tempfile.mkdtemp()) / "fw"
        generate_set(default_settings("four-way", count=200), root)
    env = JunctionEnv(root, split="train")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    if args.actions == "policy":  # what an untrained policy samples (log_std_init -1: std 0.37)
        actions = np.clip(rng.normal(scale=0.37, size=(args.steps, 2)), -1, 1).astype(np.float32)
    else:
        actions = rng.uniform(-1, 1, (args.steps, 2)).astype(np.float32)

    def run() -> tuple[float, float, int]:
        reset_time, resets = 0.0, 0
        t0 = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                t = time.perf_counter()
                env.reset()
                reset_time += time.perf_counter() - t
                resets += 1
        return time.perf_counter() - t0, reset_time, resets

    run()  # warm-up
    if args.profile:
        import cProfile
        import pstats

        cProfile.runctx("run()", globals(), locals(), "/tmp/bench_env.prof")
        pstats.Stats("/tmp/bench_env.prof").sort_stats("tottime").print_stats(20)
    results = [run() for _ in range(args.repeats)]
    rates = sorted(args.steps / r[0] for r in results)
    rate = statistics.median(rates)
    step_us = statistics.median((r[0] - r[1]) / (args.steps - r[2]) * 1e6 for r in results)
    reset_ms = statistics.median(r[1] / max(r[2], 1) * 1e3 for r in results)
    resets = statistics.median(r[2] for r in results)
    print(f"cores={os.cpu_count()} steps={args.steps} repeats={args.repeats} actions={args.actions}")
    print(f"env steps/s (resets included): {rate:,.0f}   (repeats from {rates[0]:,.0f} to {rates[-1]:,.0f})")
    print(f"step: {step_us:.1f} us   reset: {reset_ms:.2f} ms   resets per {args.steps} steps: {resets:.0f}")
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
