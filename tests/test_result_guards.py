"""Guards on the numbers the project reports: each test pins the exact value that a small, plausible bug
in the code deciding a result would change (issue 36: four such bugs survived the whole suite, or were
caught only by accident).

- ``train/table.py``: the table's best seed is the maximum, not the mean (two seeds that differ);
- ``train/checkpoint.py``: a checkpoint file that still loads but is not the one its SHA-256 names is refused;
- ``train/ttc.py``: the TTC driver brakes only *below* its threshold (a TTC of exactly the threshold);
- ``generate/sampling.py``: the test split is ``round(count * test_fraction)``, not the floor (9 x 0.3).

All pure or near-pure (no simulation, tiny PPO models), about 3 s together.
"""

from __future__ import annotations

import collections
import csv
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from run_helpers import untrained_run

from generate.sampling import default_settings
from generate.writer import sample_set
from train.table import build_table, render_markdown
from train.ttc import TTCConfig, TTCPolicy

# --- the table: best, mean, sd, min of two seeds that differ ------------------------------------------


def _run_dir(path: Path, rewards: list[float]) -> Path:
    """A run directory holding only the ``progress.csv`` columns the table reads."""
    path.mkdir(parents=True)
    with (path / "progress.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["iteration", "timesteps", "mean_reward_10", "success_rate"])
        w.writeheader()
        for i, r in enumerate(rewards, 1):
            w.writerow({"iteration": i, "timesteps": 100 * i, "mean_reward_10": r, "success_rate": 0.5})
    return path


def test_the_table_takes_the_best_seed_not_the_mean(tmp_path):
    rates = [0.9, 0.7]  # seed 0 and seed 1 on the test split
    runs = [
        {
            "seed": seed,
            "run_dir": _run_dir(tmp_path / f"four-way_c1_seed{seed}", [-50.0, 100.0, 100.0]),
            "report": {"success_rate": rate, "by_goal": {"left": {"success_rate": rate}}},
        }
        for seed, rate in enumerate(rates)
    ]
    ttc = {"success_rate": 0.6, "by_goal": {"left": {"success_rate": 0.6}}}
    table = build_table({"four-way": {"runs": {"c1": runs}, "baselines": {"ttc": ttc}}}, {"seeds": [0, 1]})
    rows = table["layouts"]["four-way"]
    sd = float(np.std(rates, ddof=1))
    assert rows["c1"]["success"] == {"best": 0.9, "mean": np.mean(rates), "sd": sd, "min": 0.7, "n": 2}
    assert rows["c1"]["by_goal"] == {"left": np.mean(rates)}
    assert [s["success_rate"] for s in rows["c1"]["seeds"]] == rates
    assert [s["convergence_iteration"] for s in rows["c1"]["seeds"]] == [2, 2]
    assert rows["ttc"]["success"] == {"best": 0.6, "mean": 0.6, "sd": 0.0, "min": 0.6, "n": 1}
    md = render_markdown(table)
    assert f"| Curriculum 1 | 90.00 | 80.00 ± {100 * sd:.2f} | 70.00 | 92.66 | 80.00 |" in md
    assert "| TTC | 60.00 | 60.00 | 60.00 | 84.33 | 60.00 |" in md


# --- checkpoints: a loadable file whose hash is not the recorded one ----------------------------------


def test_a_checkpoint_file_that_loads_but_is_not_the_hashed_one_is_refused(tmp_path):
    """Every checkpoint file of run ``a`` replaced in turn by run ``b``'s (a complete, loadable file of
    the same kind): ``junction eval``'s loader refuses ``a`` and names the file; ``a`` and ``b`` load."""
    from train.checkpoint import STATE, CheckpointError, checkpoint_dir
    from train.policies import load_policy

    a = untrained_run(tmp_path / "a", seed=0)
    b = untrained_run(tmp_path / "b", seed=1)
    load_policy(a)
    load_policy(b)
    ck_a, ck_b = checkpoint_dir(a), checkpoint_dir(b)
    # the files that differ between the two seeds (an untrained optimiser has no state: the same file)
    names = sorted(p.name for p in ck_a.iterdir() if p.is_file() and p.read_bytes() != (ck_b / p.name).read_bytes())
    assert STATE in names and {"policy.safetensors", "normalizer.safetensors"} <= set(names)
    names.remove(STATE)
    for name in names:
        original = (ck_a / name).read_bytes()
        shutil.copyfile(ck_b / name, ck_a / name)
        with pytest.raises(CheckpointError, match=f"^{re.escape(str(ck_a / name))}: .*SHA-256"):
            load_policy(a)
        (ck_a / name).write_bytes(original)
    load_policy(a)


# --- the TTC driver: braking below the threshold, not at it -------------------------------------------


def _ttc_observation(target_x: float, v: float) -> np.ndarray:
    """Raw observation: ego at ``v`` m/s on a straight path along x, one stationary target at
    (``target_x``, 0) in the ego frame."""
    from env.task.config import EnvConfig
    from env.task.observation import LAYOUT

    o = np.zeros(LAYOUT.size)
    o[LAYOUT.slices["ego"]] = [v, 0.0, 0.0, 0.0]
    offsets = EnvConfig().waypoint_offsets
    o[LAYOUT.slices["path"]] = np.column_stack([offsets, np.zeros(5), np.zeros(5)]).ravel()
    o[LAYOUT.slices["targets_now"].start] = target_x
    return o


def test_ttc_brakes_below_its_threshold_and_not_at_it():
    from env.physics.dynamics import VEHICLE1

    cfg = TTCConfig()
    policy = TTCPolicy(cfg)
    v = cfg.min_plan_speed  # the ego's extrapolation speed; the path's far end is beyond 4 s of it
    # first step within collision_radius: the ego at v * t meets the target's rear zone at exactly 4.0 s
    at_threshold = cfg.ttc_threshold * v + cfg.collision_radius - 0.2  # inside only from t = 4.0 s on
    assert cfg.ttc_threshold == 4.0 and float(np.arange(0, 5 + 1e-9, 0.1)[40]) == 4.0
    o_at, o_below = _ttc_observation(at_threshold, v), _ttc_observation(at_threshold - v * cfg.time_step, v)
    assert policy.time_to_collision(o_at) == cfg.ttc_threshold
    assert policy.time_to_collision(o_below) == pytest.approx(cfg.ttc_threshold - cfg.time_step, abs=1e-12)
    cruise = np.clip(cfg.accel_gain * (cfg.cruise_speed - v), cfg.brake, cfg.max_accel) / VEHICLE1.a_max
    brake = cfg.brake / VEHICLE1.a_max
    (act_at,), _ = policy.predict(o_at)
    (act_below,), _ = policy.predict(o_below)
    assert act_at[1] == np.float32(cruise) and cruise > 0
    assert act_below[1] == np.float32(brake)
    assert act_at[0] == act_below[0] == 0.0  # straight path, wheels straight: no steering either way


# --- split sizes: rounded, not floored -----------------------------------------------------------------


def test_the_test_split_is_rounded_where_rounding_and_flooring_differ(fourway_net):
    settings = default_settings("four-way", count=9)  # 9 x 0.3 = 2.7: round 3, floor 2
    assert settings.test_fraction == 0.3 and settings.n_test == 3
    assert default_settings("t-junction", count=10).n_test == 3  # 10 x 164/544 = 3.01
    assert default_settings("t-junction", count=5).n_test == 2  # 5 x 164/544 = 1.51: round 2, floor 1
    splits = collections.Counter(s.split for s in sample_set(settings, fourway_net))
    assert splits == {"train": 6, "test": 3}


def test_the_table_json_in_full_for_two_seeds_of_curriculum_2(tmp_path):
    """Every field of a method's table entry, by hand: seeds, directions (a report without them), time-outs
    (a report without ``outcomes``), convergence, iterations, pred."""
    from train.table import read_curve

    def report(rate, goals, outcomes, pred):
        rep = {"success_rate": rate, "episodes": 8, "pred": pred}
        if goals:
            rep["by_goal"] = {g: {"success_rate": v} for g, v in goals.items()}
        if outcomes:
            rep["outcomes"] = outcomes
        return rep

    def pred(mean, std, **by_outcome):
        return {"mean": mean, "std": std, "by_outcome": by_outcome}

    runs = [
        {
            "seed": 3,
            "run_dir": _run_dir(tmp_path / "t_c2_seed3", [-9.0, 50.0, 99.0, 100.0]),
            "report": report(
                0.75,
                {"left": 1.0, "right": 0.5},
                {"goal": 6, "time_out": 2},
                {"mean": 0.5, "std": 0.1, "by_outcome": {"goal": 0.6}},
            ),
        },
        {
            "seed": 4,
            "run_dir": _run_dir(tmp_path / "t_c2_seed4", [10.0, 20.0]),
            "report": report(0.25, None, None, pred(0.3, 0.3, goal=0.2, collision=0.1)),
        },
    ]
    curve = read_curve(runs[0]["run_dir"])
    assert curve == {
        "iteration": [1, 2, 3, 4],
        "timesteps": [100, 200, 300, 400],
        "reward10": [-9.0, 50.0, 99.0, 100.0],
        "success": [0.5] * 4,
    }
    rows = build_table({"t": {"runs": {"c2": runs}, "baselines": {"ttc": {"success_rate": 0.5}}}}, {})["layouts"]["t"]
    assert rows["ttc"]["by_goal"] == {} and rows["ttc"]["success"]["best"] == 0.5
    assert rows["c2"] == {
        "success": {"best": 0.75, "mean": 0.5, "sd": float(np.std([0.75, 0.25], ddof=1)), "min": 0.25, "n": 2},
        "by_goal": {"left": 1.0, "right": 0.5},
        "seeds": [
            {
                "seed": 3, "run": "t_c2_seed3", "success_rate": 0.75, "by_goal": {"left": 1.0, "right": 0.5},
                "time_outs": 2, "episodes": 8, "convergence_iteration": 3, "convergence_timesteps": 300,
                "iterations": 4,
            },
            {
                "seed": 4, "run": "t_c2_seed4", "success_rate": 0.25, "by_goal": {},
                "convergence_iteration": 2, "convergence_timesteps": 200, "iterations": 2,
            },
        ],
        "pred": {"mean": 0.4, "std": 0.2, "by_outcome": {"collision": 0.1, "goal": 0.4}},
        "paper": None,
        "paper_convergence": None,
    }  # fmt: skip
    # time-outs from the outcomes when the report does not say how many episodes it ran
    del runs[0]["report"]["episodes"]
    seeds = build_table({"t": {"runs": {"c2": runs[:1]}, "baselines": {}}}, {})["layouts"]["t"]["c2"]["seeds"]
    assert (seeds[0]["time_outs"], seeds[0]["episodes"]) == (2, 8)
    runs[0]["report"]["outcomes"] = {"goal": 8}
    seeds = build_table({"t": {"runs": {"c2": runs[:1]}, "baselines": {}}}, {})["layouts"]["t"]["c2"]["seeds"]
    assert (seeds[0]["time_outs"], seeds[0]["episodes"]) == (0, 8)
    empty = _run_dir(tmp_path / "empty", [])
    runs[0]["run_dir"] = empty
    seed = build_table({"t": {"runs": {"c2": runs[:1]}, "baselines": {}}}, {})["layouts"]["t"]["c2"]["seeds"][0]
    assert (seed["iterations"], seed["convergence_iteration"]) == (0, None)
