"""``gym.make_vec(..., vectorization_mode="vector_entry_point")`` against SB3's ``BatchedJunctionVecEnv``.

    python benchmarks/bench_make_vec.py --scenarios DIR [--n-envs 32 512] [--steps 2000] [--repeats 7]

Both adapters of the same engine, in one process, interleaved: every repeat times ``--steps``
vector steps of one, then of the other (the order alternating between repeats), so load from
elsewhere falls on both alike. Actions as an untrained policy samples them (N(0, 0.37) clipped),
the same array for both. Prints, per E, the medians of env steps/s by wall clock and by this
process's CPU clock, and the ratio make_vec / SB3 adapter (1.00: the same speed).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time


def _time(step, actions, steps: int) -> tuple[float, float]:
    """(wall s, CPU s) of ``steps`` calls of ``step``."""
    w, c = time.perf_counter(), time.process_time()
    for k in range(steps):
        step(actions[k % len(actions)])
    return time.perf_counter() - w, time.process_time() - c


def measure(scenarios: str, n_envs: int, steps: int, repeats: int) -> dict:
    import gymnasium as gym
    import numpy as np

    import env.adapters.registration as registration
    from env.adapters.vector import BatchedJunctionVecEnv

    registration.register_envs()
    sb3 = BatchedJunctionVecEnv(scenarios, n_envs)
    gvec = gym.make_vec("junction/FourWay-v0", num_envs=n_envs, vectorization_mode="vector_entry_point",
                        scenarios=scenarios)  # fmt: skip
    sb3.seed(0)
    sb3.reset()
    gvec.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = np.clip(rng.normal(0.0, 0.37, (64, n_envs, 2)), -1, 1).astype(np.float32)

    def step_sb3(a):
        sb3.step_async(a)
        sb3.step_wait()

    def step_gym(a):
        gvec.step(a)

    runs = {"sb3": step_sb3, "make_vec": step_gym}
    for step in runs.values():  # warm-up (numba's cache, first allocations)
        _time(step, actions, 50)
    out: dict[str, list[tuple[float, float]]] = {k: [] for k in runs}
    for r in range(repeats):
        order = list(runs) if r % 2 == 0 else list(reversed(runs))
        for name in order:
            out[name].append(_time(runs[name], actions, steps))
    gvec.close()
    sb3.close()
    rate = {
        name: {
            "wall": statistics.median(steps * n_envs / w for w, _ in t),
            "cpu": statistics.median(steps * n_envs / c for _, c in t),
        }
        for name, t in out.items()
    }
    return rate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenarios", required=True)
    p.add_argument("--n-envs", type=int, nargs="+", default=[32, 512])
    p.add_argument("--steps", type=int, default=2000, help="vector steps per timing")
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args()
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; env steps/s, medians of {args.repeats}")
    print("| E | SB3 adapter, wall | make_vec, wall | ratio | SB3 adapter, CPU | make_vec, CPU | ratio |")
    print("|---|---|---|---|---|---|---|")
    for e in args.n_envs:
        r = measure(args.scenarios, e, max(1, args.steps * 32 // e), args.repeats)
        s, g = r["sb3"], r["make_vec"]
        print(
            f"| {e} | {s['wall']:,.0f} | {g['wall']:,.0f} | {g['wall'] / s['wall']:.2f} | "
            f"{s['cpu']:,.0f} | {g['cpu']:,.0f} | {g['cpu'] / s['cpu']:.2f} |"
        )


if __name__ == "__main__":
    main()
