"""Torch threads under load: policy forward (batch 32) and forward+backward (batch 2048).

Runs each case in a fresh subprocess (``OMP_WAIT_POLICY`` is read when torch loads): torch
threads 1 and 2, OpenMP's default wait policy and ``PASSIVE``, with and without a CPU hog (a busy
Python loop) in another process. Prints the core count, the load average and the median time
per call over ``--repeats`` timed blocks.

    python benchmarks/bench_threads.py [--repeats 15]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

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
    out = subprocess.run([sys.executable, "-c", _CHILD, str(threads), str(repeats), mode], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()} (usable: {len(os.sched_getaffinity(0))}), load average: {os.getloadavg()}")
    print(f"{'case':<34}{'no hog [ms]':>14}{'with hog [ms]':>16}")
    for mode, label in (("forward", "forward b=32"), ("update", "fwd+bwd b=2048")):
        for passive in (False, True):
            for threads in (1, 2):
                res = []
                for hog in (False, True):
                    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if hog else None
                    try:
                        time.sleep(0.3 if hog else 0)
                        res.append(run_case(threads, args.repeats, mode, passive))
                    finally:
                        if proc is not None:
                            proc.kill()
                            proc.wait()
                name = f"{label}, {threads} thr, {'PASSIVE' if passive else 'default'}"
                print(f"{name:<34}{res[0]['median_ms']:>14.2f}{res[1]['median_ms']:>16.2f}", flush=True)


if __name__ == "__main__":
    main()
