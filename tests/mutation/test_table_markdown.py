"""``table.md`` in full (``train.table.render_markdown``): every heading, column, cell format, the seeds a
method lacks, Curriculum 2's pred line and the every-run rows with the direction floor, for a layout with
goal directions and one without (issue 36's mutation run: each character is a value a mutant changes)."""

from __future__ import annotations

from train.table import render_markdown


def _seed(run, rate, goals, conv=(3, 1_500_000), time_outs=None, episodes=8) -> dict:
    x = {"run": run, "success_rate": rate, "by_goal": goals, "convergence_iteration": conv and conv[0]}
    if conv:
        x["convergence_timesteps"] = conv[1]
    if time_outs is not None:
        x |= {"time_outs": time_outs, "episodes": episodes}
    return x


def _one(rate: float) -> dict:
    return {"best": rate, "mean": rate, "sd": 0.0, "min": rate, "n": 1}


TABLE = {
    "seeds": [0, 1, 2],
    "convergence_definition": "within 5 %",
    "overrides": {"ppo.n_envs": 4, "iterations": 2},
    "pending": ["t_c2_seed2", "t_none_seed0"],
    "layouts": {
        "t": {
            "random": {"success": _one(0.1), "by_goal": {}, "paper": None},
            "ttc": {"success": _one(0.9085), "by_goal": {"left": 0.75}, "paper": 90.85},
            "c1": {
                "success": {"best": 0.9, "mean": 0.8, "sd": 0.1414, "min": 0.7, "n": 2},
                "by_goal": {"left": 0.85, "right": 0.5},
                "seeds": [
                    _seed("t_c1_seed0", 0.9, {"left": 0.9, "right": 0.85}, time_outs=1),
                    _seed("t_c1_seed1", 0.7, {"left": 0.8, "right": 0.15}, conv=None),
                ],
                "paper": 99.39,
                "paper_convergence": "6 M",
            },
            "c2": {
                "success": _one(0.5),
                "by_goal": {},
                "seeds": [_seed("t_c2_seed0", 0.5, {}, time_outs=0, episodes=4)],
                "paper": 99.39,
                "paper_convergence": "6 M",
                "pred": {"mean": 0.41234, "std": 0.2, "by_outcome": {"goal": 0.6, "collision": 0.1}},
            },
        },
        "x": {"ttc": {"success": _one(1.0), "by_goal": {}, "paper": None}},
    },
}

WANT = """\
# Reproduction of the paper's table

Success rate on the test split [%]; best / mean ± sd / min over seeds [0, 1, 2]. Convergence: within 5 %.

Overrides: `ppo.n_envs=4`, `iterations=2`

Not in this table yet (2): t_c2_seed2, t_none_seed0.

## t

| method | best | mean ± sd | min | paper | goal left | goal right | \
convergence [iteration / M steps] | paper convergence |
|---|---|---|---|---|---|---|---|---|
| TTC | 90.85 | 90.85 | 90.85 | 90.85 | 75.00 |  |  |  |
| Random | 10.00 | 10.00 | 10.00 |  |  |  |  |  |
| Curriculum 1 | 90.00 | 80.00 ± 14.14 (2 of 3 seeds) | 70.00 | 99.39 | 85.00 | 50.00 | 3 / 1.50; n/a | 6 M |
| Curriculum 2 | 50.00 | 50.00 (1 of 3 seeds) | 50.00 | 99.39 |  |  | 3 / 1.50 | 6 M |

Curriculum 2 pred (confidence): mean 0.412, sd 0.200; by outcome: goal 0.600, collision 0.100

Every run:

| run | success | goal left | goal right | weakest | time-outs | convergence |
|---|---|---|---|---|---|---|
| t_c1_seed0 | 90.00 | 90.00 | 85.00 | right 85.00 | 1 of 8 | 3 / 1.50 |
| t_c1_seed1 | 70.00 | 80.00 | 15.00 | right 15.00 |  | n/a |
| t_c2_seed0 | 50.00 |  |  |  | 0 of 4 | 3 / 1.50 |

Every direction at 80% or more: 1 of 3 runs; below it: t_c1_seed1 (right 15.00); no directions in the report: \
t_c2_seed0.

## x

| method | best | mean ± sd | min | paper | convergence [iteration / M steps] | paper convergence |
|---|---|---|---|---|---|---|
| TTC | 100.00 | 100.00 | 100.00 |  |  |  |
"""


def test_table_md_in_full():
    assert render_markdown(TABLE) == WANT


def test_table_md_without_overrides_pending_seeds_or_runs():
    c1 = {"success": _one(0.5), "by_goal": {}, "seeds": [], "paper": None}  # no seed list: no "(n of m)"
    table = {"seeds": None, "convergence_definition": "d", "layouts": {"x": {**TABLE["layouts"]["x"], "c1": c1}}}
    assert render_markdown(table) == (
        "# Reproduction of the paper's table\n\n"
        "Success rate on the test split [%]; best / mean ± sd / min over seeds None. Convergence: d.\n\n"
        "## x\n\n"
        "| method | best | mean ± sd | min | paper | convergence [iteration / M steps] | paper convergence |\n"
        "|---|---|---|---|---|---|---|\n"
        "| TTC | 100.00 | 100.00 | 100.00 |  |  |  |\n"
        "| Curriculum 1 | 50.00 | 50.00 | 50.00 |  |  |  |\n"
    )
