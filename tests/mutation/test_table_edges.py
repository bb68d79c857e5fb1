"""Edges of table.md and the figures left open by the first tests (issue 36's mutation run): a run exactly
at the direction floor, every run above it, two runs below it and two without directions, a method row
without seeds, convergence steps in millions rounded, the figures' layout and output directory."""

from __future__ import annotations

import matplotlib
import pytest

from train import table as tb

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def _seed(run, by_goal, timesteps=1_135_000):
    return {"run": run, "success_rate": 0.9, "by_goal": by_goal, "convergence_iteration": 2,
            "convergence_timesteps": timesteps}  # fmt: skip


def _table(seeds, **c1):
    one = {"best": 0.9, "mean": 0.9, "sd": 0.0, "min": 0.9, "n": 1}
    row = {"success": one, "by_goal": {}, "seeds": seeds, "paper": None, **c1}
    return {"seeds": [0], "convergence_definition": "d", "layouts": {"t": {"c1": row}}}


def _floor_line(seeds) -> str:
    return tb.render_markdown(_table(seeds)).splitlines()[-1]


def test_a_run_exactly_at_the_floor_meets_it():
    assert tb.DIRECTION_FLOOR == 0.8
    assert _floor_line([_seed("a", {"left": 0.8, "right": 1.0})]) == "Every direction at 80% or more: 1 of 1 runs."


def test_two_runs_below_the_floor_and_two_without_directions_are_listed():
    seeds = [_seed("a", {"l": 0.5}), _seed("b", {"l": 0.25}), _seed("c", {}), _seed("d", {}), _seed("e", {"l": 0.9})]
    assert _floor_line(seeds) == (
        "Every direction at 80% or more: 1 of 5 runs; below it: a (l 50.00), b (l 25.00); "
        "no directions in the report: c, d."
    )


def test_convergence_steps_are_millions_to_two_decimals():
    md = tb.render_markdown(_table([_seed("a", {"l": 1.0}, timesteps=1_135_000)]))
    assert "| a | 90.00 | 100.00 | l 100.00 |  | 2 / 1.14 |" in md.splitlines()


def test_a_method_row_without_seeds_has_no_run_rows():
    table = _table([])
    del table["layouts"]["t"]["c1"]["seeds"]
    md = tb.render_markdown(table)
    assert "Every run:" not in md and md.splitlines()[-1] == "| Curriculum 1 | 90.00 | 90.00 | 90.00 |  |  |  |"


@pytest.fixture(autouse=True)
def _no_open_figures():
    plt.close("all")
    yield
    plt.close("all")


def test_the_figures_go_to_a_new_nested_directory_side_by_side(tmp_path, monkeypatch):
    saved = []
    monkeypatch.setattr(tb, "_save", lambda fig, path: saved.append(fig))
    out = tmp_path / "a" / "b"
    tb.plot_layout("t", {}, {}, out)
    assert out.is_dir()
    ax_r, ax_s = saved[0].axes
    (x0, y0), (x1, y1) = ax_r.get_position().p0, ax_s.get_position().p0
    assert x0 < x1 and y0 == pytest.approx(y1)  # one row, two columns


def test_save_closes_its_own_figure_not_the_current_one(tmp_path):
    fig = plt.figure()
    other = plt.figure()  # the current figure
    tb._save(fig, tmp_path / "f.png")
    assert not plt.fignum_exists(fig.number) and plt.fignum_exists(other.number)
