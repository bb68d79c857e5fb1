"""``junction eval`` in process: the report's arithmetic on hand-made rows, the episode loop against
the env driven by hand (real SUMO, real scenario set), and the command's refusals and report.

The subprocess tests of the command (tests/test_cli_io.py, tests/test_train.py) check the same
command end to end; these run in the test process, so that a mutation-testing run sees them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from run_helpers import untrained_run

from env.adapters.junction_env import JunctionEnv
from env.task.config import EnvConfig
from generate.scenario import load_scenario_set
from train.cli import main
from train.config import TrainConfig
from train.evaluate import REPORT_OUTCOMES, build_report, evaluate_chunk, evaluate_policy, summarize
from train.report_io import read_report, rows_path
from train.ttc import RandomPolicy, TTCPolicy


def _row(scenario, outcome, reward, length, goal, pred=None):
    return {"scenario": scenario, "outcome": outcome, "reward": reward, "length": length, "mean_pred": pred} | {
        "goal": goal
    }


def test_summarize_counts_outcomes_directions_and_pred_by_hand():
    rows = [
        _row("a", "goal", 10.0, 100, "left", 0.5),
        _row("b", "collision", -5.0, 20, "left", 0.25),
        _row("c", "goal", 8.0, 80, "right", 1.0),
        _row("d", "time_out", 1.0, 1500, "right", 0.75),
        _row("e", "goal", 6.0, 60, "right", 0.5),
    ]
    rep = summarize(rows)
    zero = dict.fromkeys(REPORT_OUTCOMES, 0)
    assert REPORT_OUTCOMES == ("collision", "off_road", "dynamics", "goal", "time_out")
    assert rep == {
        "episodes": 5,
        "success_rate": 3 / 5,
        "outcomes": {**zero, "goal": 3, "collision": 1, "time_out": 1},
        "rates": {**dict.fromkeys(REPORT_OUTCOMES, 0.0), "goal": 0.6, "collision": 0.2, "time_out": 0.2},
        "mean_reward": 4.0,
        "mean_length": 352.0,
        "by_goal": {
            "left": {"episodes": 2, "success_rate": 0.5, "outcomes": {**zero, "goal": 1, "collision": 1}},
            "right": {"episodes": 3, "success_rate": 2 / 3, "outcomes": {**zero, "goal": 2, "time_out": 1}},
        },
        "pred": {
            "mean": 0.6,
            "std": float(np.std([0.5, 0.25, 1.0, 0.75, 0.5])),
            "by_outcome": {"collision": 0.25, "goal": (0.5 + 1.0 + 0.5) / 3, "time_out": 0.75},
        },
    }


def test_summarize_without_directions_or_pred_and_of_no_rows():
    rep = summarize([{"scenario": "a", "outcome": "off_road", "reward": -2.0, "length": 3, "mean_pred": None}])
    assert rep["success_rate"] == 0.0 and rep["outcomes"]["off_road"] == 1 and rep["rates"]["off_road"] == 1.0
    assert "by_goal" not in rep and "pred" not in rep
    empty = summarize([])
    assert empty["episodes"] == 0 and empty["rates"] == {} and empty["outcomes"] == dict.fromkeys(REPORT_OUTCOMES, 0)
    assert all(math.isnan(empty[k]) for k in ("success_rate", "mean_reward", "mean_length"))


def test_build_report_gives_each_row_its_direction_and_says_whether_it_is_complete():
    scenarios = [SimpleNamespace(id=i, goal=SimpleNamespace(direction=d)) for i, d in (("a", "left"), ("b", "right"))]
    sset = SimpleNamespace(layout=SimpleNamespace(kind="t-junction"), scenarios=scenarios)
    rows = [{"scenario": "b", "outcome": "goal", "reward": 1.0, "length": 5, "mean_pred": None}]
    rep = build_report("ttc", Path("set"), sset, "test", 2, rows, 1, "junction eval x")
    assert rows[0]["goal"] == "right"
    assert {k: rep[k] for k in ("policy", "scenarios", "layout", "split", "split_size", "complete", "limit")} == {
        "policy": "ttc",
        "scenarios": "set",
        "layout": "t-junction",
        "split": "test",
        "split_size": 2,
        "complete": False,
        "limit": 1,
    }
    assert rep["command"] == "junction eval x" and rep["results"] is rows and rep["by_goal"]["right"]["episodes"] == 1
    assert build_report("ttc", "set", sset, "test", 1, rows, None, "")["complete"] is True


def _by_hand(env: JunctionEnv, policy, sid: str) -> dict:
    """One episode driven by hand: the oracle of :func:`evaluate_policy`."""
    obs, _ = env.reset(options={"scenario": sid})
    rewards, preds = [], []
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0][0])
        rewards.append(reward)
        preds += [info["pred"]] if "pred" in info else []
        done = terminated or truncated
    return {"outcome": info["outcome"], "reward": round(sum(rewards), 3), "length": len(rewards), "preds": preds}


@pytest.mark.parametrize("curriculum", ["none", "c2"])
def test_evaluate_policy_equals_the_episodes_driven_by_hand(fourway_set, curriculum, closing):
    ids = [s.id for s in load_scenario_set(fourway_set).split("test")][:2]
    cfg = EnvConfig()
    if curriculum == "none":
        policy, make = TTCPolicy(), TTCPolicy
    else:
        policy, make = RandomPolicy(action_dim=3, seed=4), lambda: RandomPolicy(action_dim=3, seed=4)
    results = evaluate_policy(policy, curriculum, cfg, str(fourway_set), ids)
    env = closing(JunctionEnv(fourway_set, split=None, curriculum=curriculum, evaluation=True, config=cfg))
    oracle = make()
    assert [r["scenario"] for r in results] == ids
    for r, sid in zip(results, ids, strict=True):
        want = _by_hand(env, oracle, sid)
        assert (r["outcome"], r["reward"], r["length"]) == (want["outcome"], want["reward"], want["length"])
        assert r["mean_pred"] == (float(np.mean(want["preds"])) if curriculum == "c2" else None)
    assert {r["outcome"] for r in results} <= set(REPORT_OUTCOMES)


def _eval(capsys, *args) -> tuple[int, str, str]:
    code = main(["eval", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def test_junction_eval_report_equals_the_episodes_and_is_printed(fourway_set, tmp_path, capsys):
    out = tmp_path / "r.json"
    code, stdout, _ = _eval(capsys, "--policy", "ttc", "--scenarios", fourway_set, "--limit", 1, "--out", out)
    assert code == 0
    sset = load_scenario_set(fourway_set)
    split = [s.id for s in sset.split("test")]
    rows = evaluate_chunk("ttc", str(fourway_set), split[:1])
    want = build_report("ttc", fourway_set, sset, "test", len(split), rows, 1, "")
    rep = read_report(out)
    assert rep["curriculum"] == "ttc" and rows_path(out).exists()
    for key, value in want.items():
        if key != "command":
            assert rep[key] == json.loads(json.dumps(value)), key
    lines = stdout.splitlines()
    outcomes = ", ".join(f"{k} {v}" for k, v in want["outcomes"].items())
    success = f"{want['success_rate']:.2%}"
    assert lines[0] == f"ttc on {fourway_set} [test]: success {success} of 1 ({outcomes}); report {out}"
    for line, (g, sub) in zip(lines[1:], want["by_goal"].items(), strict=True):
        assert line.startswith(f"  goal {g}: success {sub['success_rate']:.2%} of {sub['episodes']}")


def test_junction_eval_of_a_run_reads_its_checkpoint_and_names_its_layout(fourway_set, tmp_path, capsys, monkeypatch):
    run = untrained_run(tmp_path / "run", seed=0)
    monkeypatch.chdir(tmp_path)  # the default report goes to the working directory, named after the run
    code, _, err = _eval(capsys, run, "--scenarios", fourway_set, "--split", "val", "--limit", 1)
    assert code == 0, err
    assert not list(run.glob("eval-*"))
    rep = read_report(tmp_path / "eval-run-val.json")
    split = [s.id for s in load_scenario_set(fourway_set).split("val")]
    want = (str(run), TrainConfig().curriculum, 1, "val")
    assert (rep["policy"], rep["curriculum"], rep["iteration"], rep["split"]) == want
    assert (rep["episodes"], rep["split_size"], rep["results"][0]["scenario"]) == (1, len(split), split[0])
    (run / "run.json").write_text(json.dumps({"layout": "t-junction"}))
    code, _, err = _eval(capsys, run, "--scenarios", fourway_set, "--out", tmp_path / "x.json")
    assert code == 2 and f"{run} was trained on t-junction scenarios, {fourway_set} is four-way" in err
    assert not (tmp_path / "x.json").exists()
    code, _, err = _eval(
        capsys, run, "--scenarios", fourway_set, "--limit", 1, "--out", tmp_path / "z.json", "--zero-shot"
    )
    assert code == 0, err
    assert read_report(tmp_path / "z.json")["trained_on"] == "t-junction"


def test_junction_eval_refuses_bad_requests_before_any_episode(fourway_set, tmp_path, capsys):
    from generate.sampling import default_settings
    from generate.writer import generate_set

    def refused(*args) -> str:
        code, _, err = _eval(capsys, *args)
        assert code == 2 and err.startswith("junction eval: error: "), err
        return err

    base = ("--scenarios", fourway_set, "--out", tmp_path / "r.json")
    assert "--limit must be >= 1, got 0" in refused("--policy", "random", *base, "--limit", 0)
    assert "--workers must be >= 1, got 0" in refused("--policy", "random", *base, "--workers", 0)
    assert "give either RUN_DIR or --policy ttc|random" in refused(*base)
    assert "give either RUN_DIR or --policy ttc|random" in refused(tmp_path, "--policy", "ttc", *base)
    no_test = generate_set(default_settings("four-way", count=3, test_fraction=0.0), tmp_path / "no-test")
    err = refused("--policy", "ttc", "--scenarios", no_test, "--split", "test")
    assert f"split 'test' of {no_test} has no scenarios" in err
    (tmp_path / "file").write_text("")
    assert "--record" in refused("--policy", "ttc", *base, "--record", tmp_path / "file")
    assert "no checkpoint in" in refused(tmp_path / "nothing", *base)
    assert not (tmp_path / "r.json").exists()
