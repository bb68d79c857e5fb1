"""Record the golden file that pins the environment's behaviour: ``python tests/golden/make_golden.py``.

Fixed seeded action scripts over two small generated sets of 10 scenarios (both layouts),
run through the live :class:`env.adapters.junction_env.JunctionEnv` (libsumo) and the batched
:class:`env.adapters.vector.BatchedJunctionVecEnv` (trajectory bank). Every step's observation, reward
terms, float32 total reward, outcome code, terminated/truncated flags and float64 ego state go
to ``tests/golden/golden.npz`` (``allow_pickle=False``), together with the actions that produced
them. ``tests/test_golden.py`` regenerates the scenario sets, feeds the stored actions and
compares. See ``tests/golden/README.md`` for when regenerating is legitimate.

The scripts (a driver picks each action from the observation while recording; replay reads
the stored actions instead):

- ``random``: N(0, 0.37) clipped to [-1, 1] (``pred`` too, under curriculum 2);
- ``pursuit``: pure pursuit on the 5 m waypoint at 5 m/s, so most episodes reach the goal and some
  hit a target; under curriculum 2, ``pred`` walks a fixed cycle that crosses every kappa_i;
- ``standstill``: zero action; the ego stays at rest until a target hits it or the time-out.

Standstill episodes use ``EnvConfig(time_out=10.0)`` (100 steps) so that the time-out outcome is
pinned in few recorded steps; one default-config standstill runs to the default time-out of 15 s
(150 steps; capped at 160).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if __name__ == "__main__":  # the worktree's packages, not an installed copy
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

GOLDEN = Path(__file__).with_name("golden.npz")
LAYOUTS = {"fw": "four-way", "tj": "t-junction"}
SET_COUNT, SET_SEED = 10, 0
SHORT_TIME_OUT = 10.0  # [s] of the standstill cases (see the module docstring)
PRED_CYCLE = np.array([-1.0, -0.5, 0.0, 0.5, 0.8, 1.0, 0.3, -0.8], dtype=np.float32)


@dataclass(frozen=True)
class LiveCase:
    """One episode of the live env on scenario ``scenario`` (index into the set)."""

    name: str
    layout: str
    scenario: int
    driver: str
    curriculum: str = "none"
    phase: int = 0
    evaluation: bool = False
    time_out: float | None = None
    max_steps: int = 300
    seed: int = 0


@dataclass(frozen=True)
class VecCase:
    """``steps`` vector steps of ``n_envs`` batched envs (with auto-resets)."""

    name: str
    layout: str
    n_envs: int
    driver: str
    steps: int
    curriculum: str = "none"
    phase: int = 0
    time_out: float | None = None
    seed: int = 0


def live_cases() -> list[LiveCase]:
    cases = []
    for lay in LAYOUTS:
        for i in range(SET_COUNT):
            cases.append(LiveCase(f"live.{lay}.random.{i}", lay, i, "random", max_steps=200, seed=10 + i))
            cases.append(LiveCase(f"live.{lay}.pursuit.{i}", lay, i, "pursuit", seed=20 + i))
        cases.append(LiveCase(f"live.{lay}.standstill_default.1", lay, 1, "standstill", max_steps=160))
        for i in (0, 3):
            cases.append(LiveCase(f"live.{lay}.standstill.{i}", lay, i, "standstill", time_out=SHORT_TIME_OUT))
        for p in range(5):
            cases.append(LiveCase(f"live.{lay}.c1_phase{p}.{p}", lay, p, "pursuit", "c1", phase=p, seed=30 + p))
        for i in (1, 4):
            cases.append(LiveCase(f"live.{lay}.c2.{i}", lay, i, "pursuit", "c2", seed=40 + i))
        cases.append(LiveCase(f"live.{lay}.c2_eval.2", lay, 2, "pursuit", "c2", evaluation=True, seed=50))
    return cases


def vec_cases() -> list[VecCase]:
    cases = []
    for lay in LAYOUTS:
        cases.append(VecCase(f"vec.{lay}.random", lay, 4, "random", 200, seed=60))
        cases.append(VecCase(f"vec.{lay}.pursuit_c1", lay, 3, "pursuit", 200, "c1", phase=2, seed=61))
        cases.append(VecCase(f"vec.{lay}.pursuit_c2", lay, 3, "pursuit", 200, "c2", seed=62))
        cases.append(VecCase(f"vec.{lay}.standstill", lay, 2, "standstill", 130, time_out=SHORT_TIME_OUT, seed=63))
    return cases


# ------------------------------------------------------------ drivers
def drive(driver: str, obs: np.ndarray, action_dim: int, rng: np.random.Generator, t: int) -> np.ndarray:
    """Actions (E, A) float32 of ``driver`` for observations (E, 129) at step ``t``."""
    from env.physics.dynamics import VEHICLE1
    from env.task.observation import LAYOUT

    n = len(obs)
    if driver == "random":
        return np.clip(rng.normal(0.0, 0.37, size=(n, action_dim)), -1, 1).astype(np.float32)
    act = np.zeros((n, action_dim), dtype=np.float32)
    if driver == "pursuit":
        ego, path = LAYOUT.slices["ego"].start, LAYOUT.slices["path"].start
        v, steer = obs[:, ego].astype(np.float64), obs[:, ego + 2].astype(np.float64)
        wx, wy = obs[:, path + 6].astype(np.float64), obs[:, path + 7].astype(np.float64)  # the 5 m waypoint
        ld2 = np.maximum(wx * wx + wy * wy, 1.0)
        want = np.arctan(2.0 * VEHICLE1.wheelbase * wy / ld2)
        act[:, 0] = np.clip(0.5 * (want - steer) / (VEHICLE1.steer_rate_max * 0.1), -1, 1)
        act[:, 1] = np.clip(0.3 * (5.0 - v), -0.2, 0.2)
    elif driver != "standstill":
        raise ValueError(f"unknown driver {driver!r}")
    if action_dim == 3:
        act[:, 2] = PRED_CYCLE[t % len(PRED_CYCLE)]
    return act


# ------------------------------------------------------------ runs
def make_sets(root: Path) -> dict[str, Path]:
    """The two small scenario sets under ``root`` (deterministic in ``SET_SEED``). Their egos start at
    rest in both layouts, as the golden file was recorded: it pins the engine, not the sampler's
    defaults (the T-junction's moving start is tested in tests/test_ego_speed.py)."""
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return {
        lay: generate_set(default_settings(kind, count=SET_COUNT, seed=SET_SEED, ego_speed=(0.0, 0.0)), root / lay)
        for lay, kind in LAYOUTS.items()
    }


def _config(time_out):
    from env.task.config import EnvConfig, RewardConfig

    # recorded on the paper's reward (before the reward for motion became the default): pinned, so
    # that a default's change cannot pass for a change of the step math
    paper = RewardConfig(moving=0.0)
    return EnvConfig(reward=paper) if time_out is None else EnvConfig(time_out=time_out, reward=paper)


def run_live(sets: dict[str, Path], golden: dict | None = None) -> dict[str, np.ndarray]:
    """Every live case; with ``golden``, the stored actions are fed instead of the drivers'.
    One env per (layout, curriculum, evaluation, time-out), reused across its cases (which
    :func:`live_cases` lists together: each switch restarts SUMO)."""
    from env.adapters.junction_env import JunctionEnv
    from generate.scenario import load_scenario_set

    out: dict[str, np.ndarray] = {}
    envs: dict[tuple, JunctionEnv] = {}
    try:
        for case in live_cases():
            key = (case.layout, case.curriculum, case.evaluation, case.time_out)
            for other_key, other in envs.items():  # libsumo: one simulation per process
                if other_key != key:
                    other.close()  # safe twice; a later reset() starts SUMO again
            if key not in envs:
                envs[key] = JunctionEnv(
                    sets[case.layout],
                    split=None,
                    curriculum=case.curriculum,
                    evaluation=case.evaluation,
                    config=_config(case.time_out),
                    targets="live",
                )
            env = envs[key]
            if case.curriculum == "c1":
                env.set_phase(case.phase)
            sc = load_scenario_set(sets[case.layout]).scenarios[case.scenario]
            actions = None if golden is None else golden[f"{case.name}.actions"]
            out.update(_live_episode(env, case, sc.id, actions))
    finally:
        for env in envs.values():
            env.close()
    return out


def _live_episode(env, case: LiveCase, scenario_id: str, actions: np.ndarray | None) -> dict[str, np.ndarray]:
    from env.task.reward import TERMS
    from env.task.termination import CODE

    rng = np.random.default_rng(case.seed)
    obs, _ = env.reset(seed=case.seed, options={"scenario": scenario_id})
    rec: dict[str, list] = {
        k: [] for k in ("actions", "obs", "terms", "reward", "code", "terminated", "truncated", "ego")
    }
    first, ego0 = obs.copy(), env.ego_state
    n = case.max_steps if actions is None else len(actions)
    for t in range(n):
        a = drive(case.driver, obs[None], env.action_space.shape[0], rng, t)[0] if actions is None else actions[t]
        obs, reward, terminated, truncated, info = env.step(a)
        rec["actions"].append(a)
        rec["obs"].append(obs)
        rec["terms"].append([info[k] for k in TERMS] + [info["dropout_bonus"]])
        rec["reward"].append(np.float32(reward))
        rec["code"].append(CODE[info["outcome"]] if terminated else 0)
        rec["terminated"].append(terminated)
        rec["truncated"].append(truncated)
        rec["ego"].append(env.ego_state)
        if terminated or truncated:
            break
    p = case.name
    return {
        f"{p}.first_obs": first,
        f"{p}.first_ego": ego0,
        f"{p}.scenario": np.array(scenario_id),
        f"{p}.actions": np.array(rec["actions"], dtype=np.float32),
        f"{p}.obs": np.array(rec["obs"], dtype=np.float32),
        f"{p}.terms": np.array(rec["terms"]),
        f"{p}.reward": np.array(rec["reward"], dtype=np.float32),
        f"{p}.code": np.array(rec["code"], np.int8),
        f"{p}.terminated": np.array(rec["terminated"]),
        f"{p}.truncated": np.array(rec["truncated"]),
        f"{p}.ego": np.array(rec["ego"]),
    }


def run_vec(sets: dict[str, Path], golden: dict | None = None) -> dict[str, np.ndarray]:
    """Every vector case; with ``golden``, the stored actions are fed instead of the drivers'."""
    from env.adapters.vector import BatchedJunctionVecEnv
    from env.task.reward import TERMS
    from env.task.termination import CODE

    out: dict[str, np.ndarray] = {}
    for case in vec_cases():
        vec = BatchedJunctionVecEnv(
            sets[case.layout], case.n_envs, split=None, curriculum=case.curriculum, config=_config(case.time_out)
        )
        try:
            if case.curriculum == "c1":
                vec.env_method("set_phase", case.phase)
            vec.seed(case.seed)
            rng = np.random.default_rng(case.seed)
            obs = vec.reset()
            p = case.name
            rec: dict[str, list] = {
                k: [] for k in ("actions", "obs", "terms", "reward", "code", "done", "ego", "terminal_obs", "ended")
            }
            out[f"{p}.first_obs"], out[f"{p}.first_ego"] = obs.copy(), vec.core.x.copy()
            out[f"{p}.first_scenarios"] = np.array([i["scenario"] for i in vec.reset_infos])
            for t in range(case.steps):
                a = (
                    drive(case.driver, obs, vec.action_space.shape[0], rng, t)
                    if golden is None
                    else golden[f"{p}.actions"][t]
                )
                obs, reward, done, infos = vec.step(a)
                rec["actions"].append(a)
                rec["obs"].append(obs.copy())
                rec["terms"].append([[i[k] for k in TERMS] + [i["dropout_bonus"]] for i in infos])
                rec["reward"].append(reward)
                rec["code"].append([CODE[i["outcome"]] if d else 0 for i, d in zip(infos, done, strict=True)])
                rec["done"].append(done)
                rec["ego"].append(vec.core.x.copy())
                for e in np.flatnonzero(done):
                    rec["terminal_obs"].append(infos[e]["terminal_observation"])
                    rec["ended"].append(infos[e]["scenario"])
        finally:
            vec.close()
        out.update(
            {
                f"{p}.actions": np.array(rec["actions"], dtype=np.float32),
                f"{p}.obs": np.array(rec["obs"], dtype=np.float32),
                f"{p}.terms": np.array(rec["terms"]),
                f"{p}.reward": np.array(rec["reward"], dtype=np.float32),
                f"{p}.code": np.array(rec["code"], np.int8),
                f"{p}.done": np.array(rec["done"]),
                f"{p}.ego": np.array(rec["ego"]),
                f"{p}.terminal_obs": np.array(rec["terminal_obs"], dtype=np.float32).reshape(-1, obs.shape[1]),
                f"{p}.ended": np.array(rec["ended"], dtype=str),
            }
        )
    return out


def set_hashes(sets: dict[str, Path]) -> dict[str, np.ndarray]:
    from generate.scenario import scenario_set_hash

    return {f"set_hash.{lay}": np.array(scenario_set_hash(path)) for lay, path in sets.items()}


def record(root: Path) -> dict[str, np.ndarray]:
    """Everything the golden file holds, generated into scenario sets under ``root``."""
    sets = make_sets(root)
    return {**set_hashes(sets), **run_live(sets), **run_vec(sets)}


def main() -> int:
    import io
    import tempfile

    from sumo_net.atomic import atomic_write

    with tempfile.TemporaryDirectory(prefix="golden-") as tmp:
        data = record(Path(tmp))
    buf = io.BytesIO()
    np.savez_compressed(buf, allow_pickle=False, **data)
    atomic_write(GOLDEN, buf.getvalue())
    steps = sum(len(v) for k, v in data.items() if k.endswith(".obs"))
    print(f"{GOLDEN}: {len(data)} arrays, {steps} recorded steps, {GOLDEN.stat().st_size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
