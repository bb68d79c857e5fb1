"""Soak: RSS over 2 M batched env steps and over a 50-iteration training run (not a CI test).

    python benchmarks/soak.py [--scenarios DIR] [--steps 2000000] [--envs 32] [--iterations 50]
                              [--n-steps 512] [--samples 20]

Part 1 steps ``BatchedJunctionVecEnv`` (``--envs`` envs, random actions) for ``--steps`` env
steps in this process, sampling its RSS ``--samples`` times. Part 2 runs ``junction train`` for
``--iterations`` iterations in a subprocess and samples that process's RSS at every new row of
progress.csv. Prints RSS at the start and end of each part and the largest sample.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def rss_mb(pid: int | str = "self") -> float:
    """Resident set size [MB] from /proc."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def soak_env(scenarios: Path, steps: int, n_envs: int, samples: int) -> list[tuple[int, float]]:
    from env.adapters.vector import BatchedJunctionVecEnv
    from env.task.curriculum import make_curriculum

    venv = BatchedJunctionVecEnv(scenarios, n_envs, split="train", curriculum=make_curriculum("none"))
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    dim = venv.action_space.shape[0]
    calls = max(1, steps // n_envs)
    every = max(1, calls // samples)
    trace = [(0, rss_mb())]
    for k in range(1, calls + 1):
        venv.step(np.clip(rng.normal(scale=0.37, size=(n_envs, dim)), -1, 1).astype(np.float32))
        if k % every == 0 or k == calls:
            trace.append((k * n_envs, rss_mb()))
    venv.close()
    return trace


def soak_train(scenarios: Path, iterations: int, n_envs: int, n_steps: int) -> list[tuple[int, float]]:
    out = Path(tempfile.mkdtemp(prefix="soak-runs-"))
    cmd = [
        sys.executable,
        "-m",
        "train.cli",
        "train",
        "--scenarios",
        str(scenarios),
        "--curriculum",
        "c1",
        "--iterations",
        str(iterations),
        "--envs",
        str(n_envs),
        "--n-steps",
        str(n_steps),
        "--batch-size",
        str(min(2048, n_envs * n_steps)),
        "--out",
        str(out),
        "--name",
        "soak",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    csv_path, trace, seen = out / "soak" / "progress.csv", [], -1
    try:
        while proc.poll() is None:
            rows = len(csv_path.read_text().splitlines()) - 1 if csv_path.exists() else -1
            if rows != seen:
                seen = rows
                try:
                    trace.append((max(rows, 0), rss_mb(proc.pid)))
                except FileNotFoundError:
                    break
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            proc.terminate()
        _, err = proc.communicate()
    shutil.rmtree(out, ignore_errors=True)
    if proc.returncode != 0:
        raise SystemExit(f"training failed ({proc.returncode}):\n{err}")
    return trace


def report(name: str, unit: str, trace: list[tuple[int, float]]) -> None:
    print(
        f"{name}: RSS start {trace[0][1]:.0f} MB ({unit} {trace[0][0]}), end {trace[-1][1]:.0f} MB "
        f"({unit} {trace[-1][0]}), max {max(r for _, r in trace):.0f} MB"
    )
    print("  samples: " + ", ".join(f"{n}:{r:.0f}" for n, r in trace))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=Path)
    ap.add_argument("--steps", type=int, default=2_000_000)
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--n-steps", type=int, default=512)
    ap.add_argument("--samples", type=int, default=20)
    args = ap.parse_args()
    scenarios, tmp = args.scenarios, None
    if scenarios is None:
        from generate.sampling import default_settings
        from generate.writer import generate_set

        tmp = Path(tempfile.mkdtemp(prefix="soak-set-"))
        scenarios = generate_set(default_settings("four-way", count=200, seed=0), tmp / "fw")
    t = time.perf_counter()
    report(
        f"env: {args.steps} batched steps, {args.envs} envs",
        "step",
        soak_env(scenarios, args.steps, args.envs, args.samples),
    )
    print(f"  {time.perf_counter() - t:.0f} s")
    t = time.perf_counter()
    report(
        f"train: {args.iterations} iterations of {args.envs} x {args.n_steps}",
        "iteration",
        soak_train(scenarios, args.iterations, args.envs, args.n_steps),
    )
    print(f"  {time.perf_counter() - t:.0f} s")
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
