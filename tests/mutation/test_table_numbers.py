"""The table's numbers where issue 36's mutation run found the tests blind: the convergence iteration
(a flat curve, a final value off its neighbours, NaN and infinite values), the episodes of a report that
says how many it ran, and the paper's convergence for a layout of the paper."""

from __future__ import annotations

import csv

import pytest

from train.table import build_table, convergence

NAN, INF = float("nan"), float("inf")


def _conv(reward, tolerance=None):
    its = list(range(1, len(reward) + 1))
    kwargs = {} if tolerance is None else {"tolerance": tolerance}
    return convergence(its, [10 * i for i in its], reward, **kwargs)


@pytest.mark.parametrize(
    "reward, want",
    [
        ([5.0, 5.0, 5.0], (1, 10)),  # within the band from the first iteration
        ([95.5, 104.0, 100.0], (1, 10)),  # the band is around the final value: 104 is in, 95.5 too
        ([94.0, 104.0, 100.0], (2, 20)),
        ([-94.0, -104.0, -100.0], (2, 20)),  # |final|
        ([1.0, 2.0, NAN], (None, None)),  # a NaN final value: none
        ([NAN, 10.0, 10.0], (2, 20)),  # a NaN before: outside the band
        ([1.0, INF], (2, 20)),  # an infinite final value: only itself
        ([7.0], (1, 10)),
        ([], (None, None)),
    ],
)
def test_convergence_by_hand(reward, want):
    assert _conv(reward) == want


def test_convergence_tolerance():
    assert _conv([80.0, 100.0]) == (2, 20) and _conv([80.0, 100.0], tolerance=0.2) == (1, 10)
    assert _conv([79.0, 100.0], tolerance=0.2) == (2, 20)


def _run_dir(path, rewards):
    path.mkdir(parents=True)
    with (path / "progress.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "timesteps", "mean_reward_10", "success_rate"])
        w.writerows([i, 100 * i, r, 0.5] for i, r in enumerate(rewards, 1))
    return path


def test_a_report_s_own_episode_count_and_the_paper_s_figures_per_layout(tmp_path):
    report = {"success_rate": 0.5, "episodes": 10, "outcomes": {"goal": 5, "time_out": 3}}  # 2 not counted
    runs = [{"seed": 0, "run_dir": _run_dir(tmp_path / "r", [1.0]), "report": report}]
    table = build_table({"four-way": {"runs": {"c1": runs}, "baselines": {"ttc": {"success_rate": 0.8}}}}, {})
    rows = table["layouts"]["four-way"]
    assert (rows["c1"]["seeds"][0]["time_outs"], rows["c1"]["seeds"][0]["episodes"]) == (3, 10)
    assert (rows["c1"]["paper"], rows["c1"]["paper_convergence"]) == (92.66, "7.25 M")
    assert rows["ttc"]["paper"] == 84.33 and "paper_convergence" not in rows["ttc"]
    t = build_table({"t-junction": {"runs": {"none": runs}, "baselines": {}}}, {"seeds": [0]})
    assert (t["layouts"]["t-junction"]["none"]["paper"], t["layouts"]["t-junction"]["none"]["paper_convergence"]) == (
        92.68,
        "8.25 M",
    )
    assert t["seeds"] == [0]
    assert t["convergence_definition"] == (
        "first iteration after which mean_reward_10 stays within 5% of |final value|"
    )
