"""``train.table.plot_layout``'s two figures, read back from matplotlib (curves, bands, bars, seed dots, the
paper's marks, labels, limits, colours) and ``_save``'s PNG (size at 120 dpi, figure closed): issue 36's
mutation run, each assertion a value a mutant changes."""

from __future__ import annotations

import csv
import struct

import matplotlib
import pytest

from train import table as tb

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def _run(path, rewards, success):
    path.mkdir(parents=True)
    with (path / "progress.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["iteration", "timesteps", "mean_reward_10", "success_rate"])
        w.writeheader()
        for i, (r, s) in enumerate(zip(rewards, success, strict=True), 1):
            w.writerow({"iteration": i, "timesteps": 10 * i, "mean_reward_10": r, "success_rate": s})
    return {"run_dir": str(path)}


@pytest.fixture(autouse=True)
def _no_open_figures():
    plt.close("all")
    yield
    plt.close("all")


@pytest.fixture
def figures(tmp_path, monkeypatch):
    saved = []
    monkeypatch.setattr(tb, "_save", lambda fig, path: saved.append((fig, path)))
    runs = {
        "c1": [
            _run(tmp_path / "a", [1.0, 3.0, 5.0], [0.2, 0.4, 0.6]),
            _run(tmp_path / "b", [3.0, float("nan")], [0.4, 0.8]),
        ],
        "none": [_run(tmp_path / "c", [], [])],  # no progress row yet: no curve
    }
    one = {"best": 0.5, "mean": 0.5, "sd": 0.0, "min": 0.5, "n": 1}
    rows = {
        "c1": {
            "success": {**one, "best": 0.9},
            "seeds": [{"success_rate": 0.9}, {"success_rate": 0.7}],
            "paper": 92.66,
        },
        "ttc": {"success": one, "paper": None},
    }
    paths = tb.plot_layout("four-way", rows, runs, tmp_path / "fig")
    return saved, paths, tmp_path / "fig"


def test_training_curves_are_the_seeds_mean_with_their_min_max_band(figures):
    saved, paths, out = figures
    assert out.is_dir() and paths == [out / "four-way-training.png", out / "four-way-success.png"]
    assert [p for _, p in saved] == paths
    fig = saved[0][0]
    assert tuple(fig.get_size_inches()) == pytest.approx((11, 4.2))
    ax_r, ax_s = fig.axes
    for ax, mean, low, high in ((ax_r, [2.0, 3.0], [1.0, 3.0], [3.0, 3.0]), (ax_s, [0.3, 0.6], [0.2, 0.4], [0.4, 0.8])):
        (line,) = ax.lines
        assert list(line.get_xdata()) == [10, 20] and list(line.get_ydata()) == pytest.approx(mean)
        assert line.get_color() == "tab:orange" and line.get_label() == "Curriculum 1"
        (band,) = ax.collections
        assert band.get_alpha() == 0.2
        assert matplotlib.colors.same_color(band.get_facecolor()[0][:3], matplotlib.colors.to_rgb("tab:orange"))
        xy = band.get_paths()[0].vertices
        assert {tuple(v) for v in xy} >= {(10, low[0]), (20, low[1]), (10, high[0]), (20, high[1])}
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["Curriculum 1"]
        assert ax.get_legend().get_texts()[0].get_fontsize() == 8
        assert ax.xaxis.get_gridlines()[0].get_alpha() == 0.3 and ax.get_xlabel() == "environment steps"
    assert ax_r.get_ylabel() == "mean episode reward (10-update average)"
    assert ax_r.get_title() == "four-way: training" and ax_s.get_title() == "four-way: train success"
    assert ax_s.get_ylabel() == "train success rate" and ax_s.get_ylim() == (0, 1)


def test_success_bars_are_the_best_seed_with_a_dot_per_seed_and_the_paper(figures):
    fig = figures[0][1][0]
    (ax,) = fig.axes
    assert tuple(fig.get_size_inches()) == pytest.approx((6, 4.2))
    bars = ax.patches
    assert [b.get_height() for b in bars] == [50.0, 90.0] and [b.get_x() + b.get_width() / 2 for b in bars] == [0, 1]
    assert [b.get_alpha() for b in bars] == [0.8, 0.8]
    assert matplotlib.colors.same_color(bars[0].get_facecolor()[:3], matplotlib.colors.to_rgb("tab:purple"))
    assert matplotlib.colors.same_color(bars[1].get_facecolor()[:3], matplotlib.colors.to_rgb("tab:orange"))
    ttc_dots, c1_dots, paper = ax.collections
    assert ttc_dots.get_offsets().shape == (0, 2)
    assert c1_dots.get_offsets().tolist() == [[1, 90.0], [1, 70.0]] and list(c1_dots.get_sizes()) == [14]
    assert c1_dots.get_zorder() == 3 and matplotlib.colors.same_color(c1_dots.get_facecolor()[0], "black")
    assert paper.get_offsets().tolist() == [[1, 92.66]] and list(paper.get_sizes()) == [400]
    assert paper.get_zorder() == 4 and matplotlib.colors.same_color(paper.get_edgecolor()[0], "red")
    assert [t.get_text() for t in ax.get_xticklabels()] == ["TTC", "Curriculum 1"] and list(ax.get_xticks()) == [0, 1]
    assert ax.get_ylabel() == "test success [%] (bar: best seed, dots: seeds, red: paper)"
    assert ax.get_ylim() == (0, 105) and ax.get_title() == "four-way"


def test_a_layout_without_progress_rows_has_no_curve_and_no_legend(tmp_path, monkeypatch):
    saved = []
    monkeypatch.setattr(tb, "_save", lambda fig, path: saved.append(fig))
    tb.plot_layout("t", {}, {"c1": [_run(tmp_path / "a", [], [])]}, tmp_path)
    assert [(list(ax.lines), ax.get_legend()) for ax in saved[0].axes] == [([], None), ([], None)]
    assert list(saved[1].axes[0].patches) == []


def test_save_writes_a_png_at_120_dpi_once_and_closes_the_figure(tmp_path):
    fig = plt.figure(figsize=(2, 1.5))
    tb._save(fig, tmp_path / "f.png")
    data = (tmp_path / "f.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and struct.unpack(">II", data[16:24]) == (240, 180)
    assert not plt.fignum_exists(fig.number)
    with pytest.raises(ValueError):  # the suffix names the format
        tb._save(plt.figure(), tmp_path / "f.nosuchformat")
    assert plt.get_fignums() == []  # closed even when saving failed
    fig = plt.figure(figsize=(1, 1))
    tb._save(fig, tmp_path / "g")  # no suffix: PNG
    assert (tmp_path / "g").read_bytes()[:4] == b"\x89PNG"
