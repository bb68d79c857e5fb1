"""Torch threads under load: policy forward (batch 32) and forward+backward (batch 2048).

Runs each case in a fresh subprocess (``OMP_WAIT_POLICY`` is read when torch loads): torch
threads 1 and 2, OpenMP's default wait policy and ``PASSIVE``, with and without a CPU hog (a busy
Python loop) in another process. Prints the core count, the load average and the median time
per call over ``--repeats`` timed blocks.

    python benchmarks/bench_threads.py [--repeats 15] [--train-iterations 6]

With ``--train-iterations N`` it also runs ``junction train`` (32 envs x 64 steps, minibatch 2048,
a 40-scenario four-way set) for N iterations with ``--threads 1`` and ``--threads 2``, the latter
with OpenMP's default wait policy (``OMP_WAIT_POLICY=""``) and with ``PASSIVE`` (the trainer's
default), each with and without the hog, and prints the median rollout and update seconds of
progress.csv.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

_CHILD = r"""
import json, os, statistics, sys, time
import numpy as np, torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy

threads, repeats, mode = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
torch.manual_seed(0)
torch.set_num_threads(threads)
obs_space = spaces.Box(-10, 10, (129,), np.float32)
act_space = spaces.Box(-1, 1, (2,), np.float32)
policy = ActorCriticPolicy(obs_space, act_space, lambda _: 5e-4, net_arch={"pi": [64] * 8, "vf": [64] * 8},
                           activation_fn=torch.nn.Tanh, ortho_init=False)
small = torch.randn(32, 129)
big, acts = torch.randn(2048, 129), torch.randn(2048, 2).clamp(-1, 1)

def forward():
    with torch.no_grad():
        policy(small)

def update():
    values, logp, ent = policy.evaluate_actions(big, acts)
    loss = -(logp.mean()) + values.pow(2).mean() - 0.0 * ent.mean()
    policy.optimizer.zero_grad()
    loss.backward()
    policy.optimizer.step()

fn, inner = (forward, 50) if mode == "forward" else (update, 3)
for _ in range(3):
    fn()
times = []
for _ in range(repeats):
    t = time.perf_counter()
    for _ in range(inner):
        fn()
    times.append((time.perf_counter() - t) / inner * 1e3)
print(json.dumps({"median_ms": statistics.median(times), "max_ms": max(times)}))
"""


def run_case(threads: int, repeats: int, mode: str, passive: bool) -> dict:
    env = dict(os.environ)
    env.pop("OMP_WAIT_POLICY", None)
    if passive:
        env["OMP_WAIT_POLICY"] = "PASSIVE"
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(threads), str(repeats), mode],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _hogged(fn, hog: bool):
    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if hog else None
    try:
        time.sleep(0.3 if hog else 0)
        return fn()
    finally:
        if proc is not None:
            proc.kill()
            proc.wait()


def train_case(scenarios: Path, out: Path, name: str, threads: int, wait_policy: str, iterations: int) -> str:
    import csv
    import statistics

    env = {**os.environ, "OMP_WAIT_POLICY": wait_policy}
    subprocess.run(
        [
            sys.executable,
            "-m",
            "train.cli",
            "train",
            "--scenarios",
            str(scenarios),
            "--curriculum",
            "none",
            "--iterations",
            str(iterations),
            "--envs",
            "32",
            "--n-steps",
            "64",
            "--batch-size",
            "2048",
            "--threads",
            str(threads),
            "--out",
            str(out),
            "--name",
            name,
            "--no-progress",
        ],
        env=env,
        check=True,
        capture_output=True,
    )
    with (out / name / "progress.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))[1:]  # the first iteration includes warm-up
    med = {k: statistics.median(float(r[k]) for r in rows) for k in ("rollout_s", "update_s")}
    return f"rollout {med['rollout_s']:.2f} s, update {med['update_s']:.2f} s"


def bench_train(iterations: int) -> None:
    import tempfile

    from generate.sampling import default_settings
    from generate.writer import generate_set

    tmp = Path(tempfile.mkdtemp(prefix="bench-threads-"))
    scenarios = generate_set(default_settings("four-way", count=40, seed=0), tmp / "set")
    print(f"junction train, 32 envs x 64 steps, minibatch 2048, {iterations} iterations (median of 2..N):")
    for threads, policy in ((1, "PASSIVE"), (2, ""), (2, "PASSIVE")):
        for hog in (False, True):
            name = f"t{threads}-{policy or 'default'}-{'hog' if hog else 'nohog'}"
            res = _hogged(
                lambda name=name, threads=threads, policy=policy: train_case(
                    scenarios, tmp / "runs", name, threads, policy, iterations
                ),
                hog,
            )
            label = f"--threads {threads}, OMP_WAIT_POLICY={policy or '(default)'}, {'hog' if hog else 'no hog'}"
            print(f"  {label:<58}{res}", flush=True)
    shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--train-iterations", type=int, default=0, help="also time junction train (0: skip)")
    ap.add_argument("--skip-micro", action="store_true", help="skip the forward / forward+backward timings")
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()} (usable: {len(os.sched_getaffinity(0))}), load average: {os.getloadavg()}")
    if args.train_iterations:
        bench_train(args.train_iterations)
    if args.skip_micro:
        return
    print(f"{'case':<34}{'no hog [ms]':>14}{'with hog [ms]':>16}")
    for mode, label in (("forward", "forward b=32"), ("update", "fwd+bwd b=2048")):
        for passive in (False, True):
            for threads in (1, 2):
                res = [
                    _hogged(lambda: run_case(threads, args.repeats, mode, passive), hog)  # noqa: B023
                    for hog in (False, True)
                ]
                name = f"{label}, {threads} thr, {'PASSIVE' if passive else 'default'}"
                print(f"{name:<34}{res[0]['median_ms']:>14.2f}{res[1]['median_ms']:>16.2f}", flush=True)


if __name__ == "__main__":
    main()
