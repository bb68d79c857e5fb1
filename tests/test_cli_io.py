"""Output paths checked before the work, bad values refused with one line, and output that would
be silently wrong (replay on another scenario set, plots of several or partial reports): every
command in a subprocess, real SUMO where an episode runs."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import junction

from generate.sampling import default_settings
from generate.scenario import MANIFEST, ScenarioError, load_scenario_set, scenario_set_hash
from generate.writer import generate_set
from train.plot import _bar_label, bar_groups, load_report


def refused(proc: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit 2, one error line naming every needle, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if "error:" in ln]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])


@pytest.fixture(scope="module")
def two_sets(tmp_path_factory) -> tuple[Path, Path]:
    """Two four-way sets with the same 6 ids but other seeds (other egos, goals, targets)."""
    root = tmp_path_factory.mktemp("two-sets")
    a = generate_set(default_settings("four-way", count=6, seed=0), root / "a")
    b = generate_set(default_settings("four-way", count=6, seed=1), root / "b")
    return a, b


# ---------------------------------------------------------------- generate


@pytest.mark.slow
def test_generate_out_rules(tmp_path, two_sets):
    a_file = tmp_path / "f.txt"
    a_file.write_text("keep")
    refused(junction("generate", "--count", 3, "--out", a_file, "--force"), str(a_file), "is a file")
    assert a_file.read_text() == "keep"  # --force no longer deletes a file
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    refused(junction("generate", "--count", 3, "--out", other, "--force"), str(other), "not a scenario set")
    assert (other / "notes.txt").read_text() == "keep"
    refused(junction("generate", "--count", 3, "--out", ".", "--force", cwd=other), "current directory")
    refused(junction("generate", "--count", 3, "--out", a_file / "x"), str(a_file), "is a file")
    refused(junction("generate", "--count", 3, "--seed", -1, "--out", tmp_path / "s"), "seed", "-1")
    assert not (tmp_path / "s").exists()
    broken = tmp_path / "broken"  # a set whose manifest is damaged can still be replaced
    shutil.copytree(two_sets[0], broken)
    (broken / MANIFEST).write_text("{")
    proc = junction("generate", "--count", 3, "--out", broken, "--force")
    assert proc.returncode == 0, proc.stderr
    assert len(load_scenario_set(broken).scenarios) == 3


def test_duplicate_vehicle_id_is_refused_naming_the_file(tmp_path, two_sets):
    dest = tmp_path / "dup"
    shutil.copytree(two_sets[0], dest)
    sc = load_scenario_set(dest).scenarios[0]
    path = dest / sc.routes_file
    text = path.read_text()
    second = sc.targets[1].id
    path.write_text(text.replace(f'id="{second}"', f'id="{sc.targets[0].id}"'))
    with pytest.raises(ScenarioError, match=rf"{path}: duplicate <vehicle id='{sc.targets[0].id}'>"):
        load_scenario_set(dest)


def test_scenario_set_hash_follows_content_not_place(tmp_path, two_sets):
    a, b = two_sets
    assert [s.id for s in load_scenario_set(a).scenarios] == [s.id for s in load_scenario_set(b).scenarios]
    assert scenario_set_hash(a) != scenario_set_hash(b)
    moved = shutil.copytree(a, tmp_path / "moved")
    assert scenario_set_hash(moved) == scenario_set_hash(a)
    routes = next((moved / "routes").iterdir())
    routes.write_text(routes.read_text().replace('departSpeed="', 'departSpeed="1'))
    assert scenario_set_hash(moved) != scenario_set_hash(a)
    (moved / "net.net.xml").unlink()
    with pytest.raises(ScenarioError, match=r"net\.net\.xml"):
        scenario_set_hash(moved)


# ---------------------------------------------------------------- eval


@pytest.mark.slow
def test_eval_refuses_bad_values_and_paths_before_any_episode(tmp_path, two_sets):
    a, _ = two_sets
    for limit in (0, -15):
        refused(junction("eval", "--policy", "random", "--scenarios", a, "--limit", limit), "--limit", str(limit))
    refused(junction("eval", "--policy", "random", "--scenarios", a, "--workers", 0), "--workers")
    no_test = generate_set(default_settings("four-way", count=4, seed=0, test_fraction=0.0), tmp_path / "no-test")
    refused(junction("eval", "--policy", "ttc", "--scenarios", no_test, "--split", "test"), "'test'", "no scenarios")
    a_file = tmp_path / "file"
    a_file.write_text("")
    refused(junction("eval", "--policy", "ttc", "--scenarios", a, "--out", a_file / "x.json"), str(a_file), "is a file")
    refused(junction("eval", "--policy", "ttc", "--scenarios", a, "--out", tmp_path), "is a directory")
    refused(
        junction("eval", "--policy", "ttc", "--scenarios", a, "--record", a_file, "--out", tmp_path / "r.json"),
        "--record",
        "is a file",
    )
    assert not (tmp_path / "r.json").exists()


@pytest.mark.slow
def test_partial_eval_is_recorded_as_partial(tmp_path, two_sets):
    a, _ = two_sets
    n_test = len(load_scenario_set(a).split("test"))
    out = tmp_path / "part.json"
    proc = junction("eval", "--policy", "ttc", "--scenarios", a, "--limit", 1, "--out", out)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(out.read_text())
    assert (rep["episodes"], rep["split_size"], rep["complete"], rep["limit"]) == (1, n_test, False, 1)
    assert load_report(out)["complete"] is False


# ---------------------------------------------------------------- plot


def _report(path: Path, method: str, rate: float, episodes: int = 10, layout: str = "four-way", **kw) -> Path:
    path.write_text(
        json.dumps(
            {
                "policy": method,
                "curriculum": method,
                "layout": layout,
                "success_rate": rate,
                "episodes": episodes,
                "command": "junction eval",
                **kw,
            }
        )
    )
    return path


@pytest.mark.slow
def test_plot_aggregates_seeds_and_labels_partial_reports(tmp_path):
    reps = [load_report(_report(tmp_path / f"c1-{i}.json", "c1", r)) for i, r in enumerate((0.5, 0.9, 0.7))]
    reps.append(load_report(_report(tmp_path / "ttc.json", "ttc", 0.8, 5, complete=False)))
    reps.append(load_report(_report(tmp_path / "old.json", "none", 0.6, 3, command="junction eval --limit 3")))
    layouts, methods, groups = bar_groups(reps)
    assert (layouts, methods) == (["four-way"], ["c1", "ttc", "none"])
    g = groups["c1", "four-way"]
    assert (g["n"], g["min"], g["max"], g["partial"]) == (3, 50.0, 90.0, False)
    assert g["mean"] == pytest.approx(70.0)  # the mean, not the maximum of the three
    assert _bar_label(g) == "70.0\nmean of 3\n50.0-90.0"
    assert _bar_label(groups["ttc", "four-way"]) == "80.0\npartial: 5 ep."
    assert groups["none", "four-way"]["partial"]  # an old report: --limit in its command
    png = tmp_path / "bars.png"
    proc = junction("plot", "--eval", *(tmp_path / f"{n}.json" for n in ("c1-0", "c1-1", "c1-2", "ttc")), "--out", png)
    assert proc.returncode == 0, proc.stderr
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_plot_refuses_bad_inputs_by_name(tmp_path, two_sets):
    good = _report(tmp_path / "good.json", "ttc", 0.5)
    bad = tmp_path / "bad.json"
    bad.write_text('{"layout": ')
    refused(junction("plot", "--eval", bad, "--out", tmp_path / "p.png"), str(bad), "malformed JSON")
    manifest = two_sets[0] / MANIFEST
    refused(junction("plot", "--eval", manifest, "--out", tmp_path / "p.png"), str(manifest), "not an eval report")
    refused(junction("plot", "--eval", good, "--out", tmp_path / "p.txt"), "p.txt", ".png")
    (tmp_path / "d.png").mkdir()
    refused(junction("plot", "--eval", good, "--out", tmp_path / "d.png"), "is a directory")
    no_rate = _report(tmp_path / "norate.json", "ttc", 2.0)
    refused(junction("plot", "--eval", no_rate, "--out", tmp_path / "p.png"), str(no_rate), "success_rate")
    assert not (tmp_path / "p.png").exists()


# ---------------------------------------------------------------- replay


@pytest.fixture(scope="module")
def episode_a(two_sets, tmp_path_factory) -> Path:
    """A short episode recorded on set a (real SUMO)."""
    from env.adapters.junction_env import JunctionEnv
    from env.playback.recording import EpisodeRecorder

    env = EpisodeRecorder(JunctionEnv(two_sets[0], split=None), tmp_path_factory.mktemp("eps"))
    try:
        env.reset(options={"scenario": env.unwrapped.scenario_set.scenarios[0].id})
        for _ in range(5):
            env.step(np.zeros(2, dtype=np.float32))
    finally:
        env.close()
    return env.last_path


@pytest.mark.slow
def test_replay_refuses_another_scenario_set_with_the_same_ids(tmp_path, two_sets, episode_a):
    a, b = two_sets
    refused(
        junction("replay", episode_a, "--scenarios", b, "--no-gui", "--fcd", tmp_path / "b.xml"),
        str(episode_a),
        "another scenario set",
        str(b),
    )
    assert not (tmp_path / "b.xml").exists()
    proc = junction("replay", episode_a, "--scenarios", a, "--no-gui", "--fcd", tmp_path / "a.xml")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "a.xml").stat().st_size > 0


@pytest.mark.slow
def test_replay_checks_every_output_path_first(tmp_path, episode_a):
    a_file = tmp_path / "file"
    a_file.write_text("")
    refused(junction("replay", episode_a, "--no-gui", "--fcd", a_file / "x.xml"), "--fcd", "is a file")
    refused(
        junction("replay", episode_a, "--no-gui", "--fcd", tmp_path / "ok.xml", "--video", tmp_path / "v.txt"),
        "--video",
        ".gif",
    )
    refused(junction("replay", episode_a, "--screenshot", tmp_path), "--screenshot", "must end in")
    assert not (tmp_path / "ok.xml").exists()  # nothing written before the last path was checked


@pytest.mark.slow
def test_old_episode_without_a_set_hash_is_refused_with_the_way_out(tmp_path, episode_a):
    old = tmp_path / "old.npz"
    with zipfile.ZipFile(episode_a) as zin, zipfile.ZipFile(old, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "header.npy":
                header = json.loads(str(np.load(io.BytesIO(data))[()]))
                header["version"] = 1
                del header["scenario_set_hash"]
                buf = io.BytesIO()
                np.save(buf, np.array(json.dumps(header)))
                data = buf.getvalue()
            zout.writestr(item, data)
    refused(junction("replay", old, "--no-gui"), str(old), "version", "junction eval --record")


def _run_dir(path: Path, curriculum: str, seed: int) -> Path:
    path.mkdir()
    (path / "config.json").write_text(json.dumps({"curriculum": curriculum, "seed": seed}))
    rows = "".join(f"{1000 * (i + 1)},{i + seed},{0.1 * i},{min(i, 4)}\n" for i in range(6))
    (path / "progress.csv").write_text("timesteps,mean_reward_10,success_rate,phase\n" + rows)
    return path


@pytest.mark.slow
def test_plot_tells_seeds_of_one_method_apart(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from train.plot import _draw_curves, read_progress

    runs = [_run_dir(tmp_path / f"c1-s{s}", "c1", s) for s in (0, 1)] + [_run_dir(tmp_path / "ppo", "none", 3)]
    fig, (ax_r, ax_s) = plt.subplots(1, 2)
    _draw_curves(ax_r, ax_s, [(r, *read_progress(r)) for r in runs])
    lines = {
        ln.get_label(): (ln.get_color(), ln.get_linestyle()) for ln in ax_r.get_lines() if ln.get_label()[0] != "_"
    }
    plt.close(fig)
    assert lines == {
        "Curriculum 1 seed 0 (c1-s0)": ("tab:orange", "-"),
        "Curriculum 1 seed 1 (c1-s1)": ("tab:orange", "--"),
        "PPO seed 3 (ppo)": ("tab:blue", "-"),
    }
    png = tmp_path / "curves.svg"
    proc = junction("plot", *runs, "--out", png)
    assert proc.returncode == 0, proc.stderr
    assert "Curriculum 1 seed 1 (c1-s1)" in png.read_text()
