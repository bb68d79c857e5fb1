"""How much of the input reaches the last hidden layer of the paper's policy network at initialisation
(8 tanh layers of 64), with PyTorch's default initialisation and with SB3's orthogonal one.

It builds the policy exactly as ``train.run.build_model`` does (SB3's ActorCriticPolicy, ``net_arch``
8 x 64 for pi and vf) and feeds it standard-normal observations (what the normaliser makes of live
inputs) or, with ``--scenarios``, real ones: curriculum 1 in phase 0 (every future state live), the
ego driven by random actions in 32 batched envs, normalised by ``train.normalize`` (masked) with
statistics fitted to those same steps. Printed per hidden layer: the std of each unit across the
inputs, averaged over the units; and the share of saturated units (|tanh| > 0.95) at the last
layer. Medians over seeds.

    python benchmarks/signal_propagation.py [--seeds 5] [--inputs 4096] [--scenarios DIR]
"""

from __future__ import annotations

import argparse
import os

import numpy as np


def real_observations(scenarios: str, count: int) -> np.ndarray:
    """``count`` normalised observations of curriculum 1's phase 0 under random actions."""
    from env.adapters.vector import BatchedJunctionVecEnv
    from train.normalize import MaskedRunningMeanStd, normalize_observation

    vec = BatchedJunctionVecEnv(scenarios, 32, split="fit", curriculum="c1")
    vec.seed(0)
    obs, rows, rng = vec.reset(), [], np.random.default_rng(0)
    while sum(len(r) for r in rows) < count:
        rows.append(obs.copy())
        obs, *_ = vec.step(rng.uniform(-1, 1, (32, 2)).astype(np.float32))
    vec.close()
    raw = np.concatenate(rows)[:count]
    rms = MaskedRunningMeanStd(shape=raw.shape[1:])
    rms.update(raw)
    return normalize_observation(raw, rms.mean, rms.var, 10.0, 1e-8)


def measure(ortho: bool, seed: int, inputs: int, real: np.ndarray | None = None) -> tuple[list[float], float]:
    import gymnasium as gym
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    from env.task.observation import LAYOUT

    torch.manual_seed(seed)
    obs_space = gym.spaces.Box(-np.inf, np.inf, (LAYOUT.size,), np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    arch = [64] * 8
    policy = ActorCriticPolicy(
        obs_space,
        act_space,
        lambda _: 0.0,
        net_arch={"pi": arch, "vf": arch},
        activation_fn=torch.nn.Tanh,
        ortho_init=ortho,
    )
    if real is None:
        x = torch.randn(inputs, LAYOUT.size, generator=torch.Generator().manual_seed(seed + 1000))
    else:
        x = torch.as_tensor(real, dtype=torch.float32)
    stds, h = [], x
    with torch.no_grad():
        for module in policy.mlp_extractor.policy_net:
            h = module(h)
            if isinstance(module, torch.nn.Tanh):
                stds.append(float(h.std(0).mean()))
    return stds, float((h.abs() > 0.95).float().mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--inputs", type=int, default=4096)
    ap.add_argument("--scenarios", help="a scenario set: real observations instead of standard-normal ones")
    args = ap.parse_args()
    real = real_observations(args.scenarios, args.inputs) if args.scenarios else None
    kind = f"curriculum-1 phase-0 observations of {args.scenarios}" if real is not None else "standard-normal inputs"
    print(f"cores: {os.cpu_count()}; {args.seeds} seeds, {args.inputs} {kind}")
    if real is not None:
        live = real != 0
        print(f"  inputs: {live.mean():.1%} non-zero; |x| > 3 in {(np.abs(real) > 3).mean():.2%} of all values")
    for ortho in (False, True):
        runs = [measure(ortho, s, args.inputs, real) for s in range(args.seeds)]
        stds = np.median([r[0] for r in runs], axis=0)
        sat = float(np.median([r[1] for r in runs]))
        name = "orthogonal (SB3, gain sqrt 2)" if ortho else "PyTorch default (ortho_init=false)"
        print(f"{name:36s} std per layer: " + " ".join(f"{s:.3f}" for s in stds) + f"; saturated {sat:.1%}")


if __name__ == "__main__":
    main()
