"""Two commits' env speed, interleaved in one run: the batched VecEnv at several E and one env.

    python benchmarks/bench_compare.py --before e75e351 [--after HEAD|worktree] [--repeats R]
        [--n-envs 1 8 32 128 512] [--scenarios DIR] [--nice N]

Checks each commit out into a git worktree under /tmp (``--after worktree``, the default,
measures this checkout's files as they are), then alternates between the two: every repeat runs
one measuring process per commit (``--measure``, this file, with the commit on ``PYTHONPATH``)
at the same nice level, so load from elsewhere falls on both alike. Prints medians over repeats,
the ratios after/before, the machine's core count and a least-squares cost model per commit:
``vector step = fixed + per_env * E``.

Each measuring process times, after one warm-up: vector steps of ``BatchedJunctionVecEnv(root,
E)`` with actions as an untrained policy samples them (N(0, 0.37) clipped), and one env made by
``gym.make("junction/FourWay-v0", scenarios=root)`` stepping uniform random actions, resets
included. Only public interfaces are used, so the same file measures both commits.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def measure(root: Path, n_envs: list[int], env_steps: int, single_steps: int) -> dict:
    """One process's figures: seconds per vector step by E, and the single env's steps/s."""
    import gymnasium as gym
    import numpy as np

    try:
        from env.adapters.vector import BatchedJunctionVecEnv
    except ImportError:  # a commit before env/ had sub-packages
        from env.vector import BatchedJunctionVecEnv

    out: dict = {"vec_step_s": {}, "vec_step_cpu_s": {}}
    rng = np.random.default_rng(0)
    for e in n_envs:
        venv = BatchedJunctionVecEnv(root, e)
        venv.seed(0)
        venv.reset()
        steps = max(20, env_steps // e)
        acts = np.clip(rng.normal(scale=0.37, size=(steps, e, 2)), -1, 1).astype(np.float32)
        for a in acts[: max(5, steps // 10)]:  # warm-up
            venv.step(a)
        t, c = time.perf_counter(), time.process_time()
        for a in acts:
            venv.step(a)
        out["vec_step_cpu_s"][str(e)] = (time.process_time() - c) / steps
        out["vec_step_s"][str(e)] = (time.perf_counter() - t) / steps
        venv.close()
    from env.adapters.registration import register_envs

    register_envs()

    env = gym.make("junction/FourWay-v0", scenarios=root)
    env.reset(seed=0)
    acts = rng.uniform(-1, 1, (single_steps, 2)).astype(np.float32)

    def run(actions) -> tuple[float, float]:
        t, c = time.perf_counter(), time.process_time()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return time.perf_counter() - t, time.process_time() - c

    run(acts[: single_steps // 5])  # warm-up
    wall, cpu = run(acts)
    out["single_steps_per_s"], out["single_steps_per_cpu_s"] = single_steps / wall, single_steps / cpu
    env.close()
    return out


def fit(es: list[int], seconds: list[float]) -> tuple[float, float]:
    """Least-squares ``seconds = fixed + per_env * E``."""
    n = len(es)
    mx, my = sum(es) / n, sum(seconds) / n
    per = sum((x - mx) * (y - my) for x, y in zip(es, seconds, strict=True)) / sum((x - mx) ** 2 for x in es)
    return my - per * mx, per


def worktree(commit: str) -> Path:
    sha = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", commit], check=True, capture_output=True, text=True
    ).stdout.strip()
    path = Path(tempfile.gettempdir()) / f"bench-compare-{sha[:10]}"
    if not path.exists():
        subprocess.run(
            ["git", "-C", str(REPO), "worktree", "add", "--detach", str(path), sha], check=True, capture_output=True
        )
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", default="e75e351")
    ap.add_argument("--after", default="worktree", help="a commit, or 'worktree': this checkout as it is")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--n-envs", type=int, nargs="+", default=[1, 8, 32, 128, 512])
    ap.add_argument("--env-steps", type=int, default=20000, help="env steps per E and repeat (vector steps x E)")
    ap.add_argument("--single-steps", type=int, default=3000)
    ap.add_argument("--scenarios", type=Path, help="scenario set (default: a fresh 200-scenario four-way set)")
    ap.add_argument("--nice", type=int, default=15, help="nice level of every measuring process")
    ap.add_argument("--measure", type=Path, help=argparse.SUPPRESS)  # internal: one measuring process
    args = ap.parse_args()
    if args.measure is not None:
        print(json.dumps(measure(args.measure, args.n_envs, args.env_steps, args.single_steps)))
        return 0

    root = args.scenarios
    if root is None:
        sys.path.insert(0, str(REPO))
        from generate.sampling import default_settings
        from generate.writer import generate_set

        root = generate_set(default_settings("four-way", count=200), Path(tempfile.mkdtemp()) / "fw")
    trees = {"before": worktree(args.before), "after": REPO if args.after == "worktree" else worktree(args.after)}
    runs: dict[str, list[dict]] = {k: [] for k in trees}
    for r in range(args.repeats):
        for name, tree in trees.items():
            cmd = [
                "nice",
                "-n",
                str(args.nice),
                sys.executable,
                str(Path(__file__).resolve()),
                "--measure",
                str(root),
                "--n-envs",
                *map(str, args.n_envs),
                "--env-steps",
                str(args.env_steps),
                "--single-steps",
                str(args.single_steps),
            ]
            env = {**os.environ, "PYTHONPATH": str(tree)}
            res = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env, cwd=tree)
            runs[name].append(json.loads(res.stdout.strip().splitlines()[-1]))
            print(f"repeat {r + 1}/{args.repeats} {name}: {runs[name][-1]}", file=sys.stderr, flush=True)
    print(
        f"cores={os.cpu_count()} load={os.getloadavg()[0]:.1f} repeats={args.repeats} nice={args.nice} "
        f"before={args.before} after={args.after}"
    )
    for clock, vec_key, single_key in (
        ("wall", "vec_step_s", "single_steps_per_s"),
        ("cpu", "vec_step_cpu_s", "single_steps_per_cpu_s"),
    ):
        print(f"--- {clock} clock (cpu: the measuring process's own CPU time, robust to outside load)")
        print(f"{'':>26} {'before':>10} {'after':>12} {'after/before':>13}")
        med = {k: {} for k in trees}
        for e in args.n_envs:
            for k in trees:
                med[k][e] = statistics.median(x[vec_key][str(e)] for x in runs[k])
            b, a = med["before"][e], med["after"][e]
            print(f"E={e:<4} env steps/s         {e / b:>10,.0f} {e / a:>12,.0f} {b / a:>12.2f}x")
        single = {k: statistics.median(x[single_key] for x in runs[k]) for k in trees}
        print(
            f"one env (gym.make) steps/s {single['before']:>10,.0f} {single['after']:>12,.0f} "
            f"{single['after'] / single['before']:>12.2f}x"
        )
        for k in trees:
            fixed, per = fit(args.n_envs, [med[k][e] for e in args.n_envs])
            print(f"cost model {k:>6}: vector step = {fixed * 1e3:.3f} ms + {per * 1e6:.2f} us x E")
    return 0


if __name__ == "__main__":
    sys.exit(main())
