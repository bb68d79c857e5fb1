"""Throughput of the ways to step many environments, in one run on this machine.

    python benchmarks/bench_throughput.py [--scenarios DIR] [--steps N] [--repeats R] [--skip-subproc]

Compares: one live env (JunctionEnv, libsumo); SB3's SubprocVecEnv with 32 live envs; the
batched VecEnv with 32 envs in 1 process and in 2 worker processes; the floor, a bare libsumo
step of the same traffic (32 scenarios' targets in one simulation of the 32-tile net); and the
PPO iteration wall time (rollout and update) of the paper's config with the batched env.
Prints env steps per second and per core, medians over repeats.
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


def rate(fn, steps: int, repeats: int) -> float:
    """Median env steps per second of ``fn(steps)`` (which returns the env steps it made)."""
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        n = fn(steps)
        out.append(n / (time.perf_counter() - t))
    return statistics.median(out)


def vec_stepper(venv, seed: int = 0):
    venv.seed(seed)
    venv.reset()
    rng = np.random.default_rng(0)
    dim = venv.action_space.shape[0]

    def run(steps: int) -> int:
        for _ in range(steps):
            venv.step(np.clip(rng.normal(scale=0.37, size=(venv.num_envs, dim)), -1, 1).astype(np.float32))
        return steps * venv.num_envs

    return run


def single_env(root: Path):
    from env.adapters.junction_env import JunctionEnv

    env = JunctionEnv(root)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run(steps: int) -> int:
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(np.clip(rng.normal(scale=0.37, size=2), -1, 1).astype(np.float32))
            if term or trunc:
                env.reset()
        return steps

    return env, run


def bare_sumo(root: Path, tiles: int):
    """libsumo alone: 32 scenarios' targets in one simulation of the tiled net, stepped and read."""
    import libsumo

    from generate.scenario import load_scenario_set
    from sumo_net.build import build_net, tile_prefix

    sset = load_scenario_set(root)
    net = build_net(sset.layout, tiles=tiles)
    libsumo.start(["sumo", "-n", str(net), "--step-length", "0.1", "--no-step-log", "true", "--no-warnings", "true"])
    scs = sset.split("train")[:tiles]
    state = {"episode": 0}

    def load() -> None:
        for vid in (*libsumo.vehicle.getIDList(), *libsumo.simulation.getPendingVehicles()):
            libsumo.vehicle.unsubscribe(vid)
            libsumo.vehicle.remove(vid)
        state["episode"] += 1
        for k, sc in enumerate(scs):
            p = tile_prefix(k)
            for t in sc.targets:
                rid = f"r{k}:{','.join(t.edges)}"
                if rid not in libsumo.route.getIDList():
                    libsumo.route.add(rid, [p + e for e in t.edges])
                vid = f"{p}{t.id}.{state['episode']}"
                libsumo.vehicle.add(
                    vid,
                    rid,
                    departLane=str(t.depart_lane),
                    departPos=str(t.depart_pos),
                    departSpeed=str(t.depart_speed),
                )
                libsumo.vehicle.subscribe(
                    vid, (libsumo.constants.VAR_POSITION, libsumo.constants.VAR_ANGLE, libsumo.constants.VAR_SPEED)
                )

    def run(steps: int) -> int:
        load()
        for k in range(steps):
            if k % 150 == 149:
                load()
            libsumo.simulationStep()
            libsumo.vehicle.getAllSubscriptionResults()
        return steps * tiles

    return libsumo, run


def ppo_iteration(root: Path, repeats: int) -> tuple[float, float]:
    """Median rollout and update seconds of the paper's config (32 x 512, the whole batch) with the batched env."""
    from train.config import TrainConfig
    from train.envs import make_vec_env
    from train.run import build_model

    cfg = TrainConfig(curriculum="c1")
    venv = make_vec_env(root, cfg.ppo.n_envs, "c1", cfg.env, vec="batched")
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(venv, gamma=cfg.ppo.gamma)
    model = build_model(cfg, venv, Path(tempfile.mkdtemp()))
    times = {"rollout": [], "update": []}
    from stable_baselines3.common.callbacks import BaseCallback

    class Clock(BaseCallback):
        def _on_rollout_start(self):
            self.t0 = time.perf_counter()
            if hasattr(self, "t1"):
                times["update"].append(self.t0 - self.t1)

        def _on_rollout_end(self):
            self.t1 = time.perf_counter()
            times["rollout"].append(self.t1 - self.t0)

        def _on_step(self):
            return True

    model.learn(total_timesteps=(repeats + 1) * cfg.ppo.samples_per_iteration, callback=Clock())
    venv.close()
    return statistics.median(times["rollout"]), statistics.median(times["update"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", type=Path)
    ap.add_argument("--steps", type=int, default=300, help="vector steps per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-subproc", action="store_true", help="skip SubprocVecEnv (its 32 workers start slowly)")
    args = ap.parse_args()
    root = args.scenarios
    if root is None:
        from generate.sampling import default_settings
        from generate.writer import generate_set

        root = generate_set(default_settings("four-way", count=400), Path(tempfile.mkdtemp()) / "fw")
    cores = os.cpu_count()
    rows = []

    def report(name: str, r: float, procs: int) -> None:
        rows.append((name, r, procs))
        print(f"{name:42s} {r:10,.0f} env steps/s  {r / min(procs, cores):10,.0f} per core", flush=True)

    print(f"cores={cores} steps={args.steps} repeats={args.repeats} (medians)")
    env, run = single_env(root)
    run(args.steps * 10)  # warm-up: the routes' geometry is computed once per process
    report("1 live env (JunctionEnv, libsumo)", rate(run, args.steps * 10, args.repeats), 1)
    env.close()
    lib, run = bare_sumo(root, 32)
    report("floor: bare libsumo step, 32 tiles", rate(run, args.steps, args.repeats), 1)
    lib.close()
    from env.adapters.vector import BatchedJunctionVecEnv
    from env.adapters.vector_workers import WorkerVecEnv

    v = BatchedJunctionVecEnv(root, 32)
    report("batched, 32 envs, 1 process", rate(vec_stepper(v), args.steps, args.repeats), 1)
    v.close()
    v = WorkerVecEnv(2, 16, scenarios=root)
    report("batched, 32 envs, 2 worker processes", rate(vec_stepper(v), args.steps, args.repeats), 2)
    v.close()
    if not args.skip_subproc:
        from env.task.config import EnvConfig
        from train.envs import make_vec_env

        t = time.perf_counter()
        v = make_vec_env(root, 32, "none", EnvConfig(), vec="subproc")
        print(f"  (SubprocVecEnv start: {time.perf_counter() - t:.1f} s)")
        report("SB3 SubprocVecEnv, 32 live envs", rate(vec_stepper(v), args.steps, args.repeats), 32)
        v.close()
    rollout, update = ppo_iteration(root, args.repeats)
    print(
        f"PPO iteration, paper config (16384 samples), batched env: rollout {rollout:.2f} s + "
        f"update {update:.2f} s = {rollout + update:.2f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
