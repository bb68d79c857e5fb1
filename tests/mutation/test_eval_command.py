"""``junction eval``'s command in process with the episodes faked (``train.evaluate``: its parser, request
checks, run snapshot, chunks and workers, report and printout; ``evaluate_chunk``'s policy loading;
``evaluate_policy``'s episode loop on a scripted env). No SUMO: a few milliseconds each, so that issue 36's
mutation run can afford them; tests/test_evaluate.py runs the same code on real episodes."""

from __future__ import annotations

import argparse
import json
import re
import sys
from concurrent.futures import Future
from pathlib import Path
from types import SimpleNamespace
from typing import ClassVar

import numpy as np
import pytest
from run_helpers import untrained_run

import env.adapters.junction_env as junction_env_module
import env.playback.recording as recording_module
import generate.scenario as scenario_module
import train.evaluate as ev
import train.policies as policies_module
from generate.paths import OutputPathError
from sumo_net.errors import UsageError
from train.checkpoint import CheckpointError, checkpoint_dir
from train.report_io import read_report, rows_path

IDS = ["s0", "s1", "s2", "s3", "s4"]
GOALS = {"s0": "left", "s1": "right", "s2": "left", "s3": "straight", "s4": "left"}
OUTCOMES = {"s0": "goal", "s1": "collision", "s2": "goal", "s3": "time_out", "s4": "off_road"}


def _sset(test_ids=IDS):
    scenarios = [SimpleNamespace(id=i, goal=SimpleNamespace(direction=GOALS[i])) for i in IDS]
    splits = {"test": [s for s in scenarios if s.id in test_ids], "val": []}
    return SimpleNamespace(layout=SimpleNamespace(kind="four-way"), scenarios=scenarios, split=splits.__getitem__)


@pytest.fixture
def fake(monkeypatch, tmp_path):
    """The scenario set and the episodes faked: ``calls`` records each evaluate_chunk call."""
    calls = []

    def chunk(spec, scenarios, ids, seed=0, record=None, env_config=None, allow_pickle=False, traffic=None):
        assert traffic is None  # no --set env.traffic in these tests: the task's own traffic
        calls.append((spec, scenarios, list(ids), seed, record, env_config, allow_pickle))
        pred = 0.5 if spec != "ttc" else None
        return [{"scenario": i, "outcome": OUTCOMES[i], "reward": 1.0, "length": 3, "mean_pred": pred} for i in ids]

    state = SimpleNamespace(sset=_sset(), calls=calls)
    monkeypatch.setattr(scenario_module, "load_scenario_set", lambda path: state.sset)
    monkeypatch.setattr(ev, "evaluate_chunk", chunk)
    monkeypatch.setattr(sys, "argv", ["junction", "eval", "--policy", "ttc"])
    monkeypatch.chdir(tmp_path)
    return state


def _parse(*argv):
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command")
    ev.add_parsers(sub)
    return ap.parse_args(["eval", *map(str, argv)]), sub


def test_the_parser_s_defaults_types_and_choices():
    args, sub = _parse("--scenarios", "s")
    assert vars(args) == {
        "command": "eval", "run_dir": None, "policy": None, "scenarios": Path("s"), "split": "test", "limit": None,
        "workers": 1, "seed": 0, "out": None, "record": None, "allow_pickle": False, "func": ev.run_eval,
        "zero_shot": False, "overrides": [],
    }  # fmt: skip
    args, _ = _parse("r", "--scenarios", "s", "--split", "val", "--limit", 2, "--workers", 3, "--seed", 4,
                     "--out", "o.json", "--record", "rec", "--allow-pickle")  # fmt: skip
    assert (args.run_dir, args.split, args.limit, args.workers, args.seed) == (Path("r"), "val", 2, 3, 4)
    assert (args.out, args.record, args.allow_pickle) == (Path("o.json"), Path("rec"), True)
    assert _parse("--scenarios", "s", "--split", "fit", "--policy", "random")[0].policy == "random"
    for bad in (["--policy", "ppo"], ["--split", "all"], []):
        with pytest.raises(SystemExit):
            _parse(*(["--scenarios", "s"] if bad else []), *bad)
    assert sub.choices["eval"].prog.endswith(" eval")
    assert [a.help for a in sub._choices_actions] == [
        "success rate on a scenario split (a run, or --policy ttc|random)"
    ]
    helps = {a.dest: a.help for a in sub.choices["eval"]._actions}
    assert helps["run_dir"] == "run directory of `junction train`" and helps["policy"] == "a baseline instead of a run"
    assert helps["split"] == "test (default); val and fit are the two parts of the train split used for tuning"
    assert helps["limit"] == "only the first N >= 1 scenarios of the split (the report says complete: false)"
    assert (helps["workers"], helps["seed"]) == ("parallel processes", "seed of the random policy")
    assert helps["out"] == (
        "report JSON (default: eval-RUN-SPLIT.json or eval-POLICY-SPLIT.json in the working directory, "
        "RUN the run's or agent's directory name; never inside a run or agent directory unless --out says so); "
        "the per-episode rows go beside it, in X.episodes.jsonl"
    )
    assert helps["record"] == "save every episode to this directory" and helps["allow_pickle"] == ev.ALLOW_PICKLE_HELP


def test_a_baseline_s_report_and_printout(fake, tmp_path, capsys):
    args, _ = _parse("--policy", "ttc", "--scenarios", "set", "--limit", 4, "--out", tmp_path / "d" / "r.json")
    assert ev.run_eval(args) == 0
    assert fake.calls == [("ttc", "set", IDS[:4], 0, None, None, False)]
    rep = read_report(tmp_path / "d" / "r.json")
    assert rows_path(tmp_path / "d" / "r.json").is_file()
    head = {k: rep[k] for k in ("policy", "scenarios", "layout", "split", "split_size", "complete", "limit")}
    assert head == {"policy": "ttc", "scenarios": "set", "layout": "four-way", "split": "test", "split_size": 5,
                    "complete": False, "limit": 4}  # fmt: skip
    assert (rep["curriculum"], rep["command"], rep["episodes"]) == ("ttc", "junction eval --policy ttc", 4)
    assert [r["goal"] for r in rep["results"]] == ["left", "right", "left", "straight"]
    assert capsys.readouterr().out.splitlines() == [
        f"ttc on set [test]: success 50.00% of 4 (collision 1, off_road 0, dynamics 0, goal 2, time_out 1); report "
        f"{tmp_path / 'd' / 'r.json'}",
        "  goal left: success 100.00% of 2",
        "  goal right: success 0.00% of 1 (collision 1)",
        "  goal straight: success 0.00% of 1 (time_out 1)",
    ]


def test_the_default_report_is_named_after_the_policy_or_run_in_the_working_directory(fake, tmp_path, capsys):
    args, _ = _parse("--policy", "random", "--scenarios", "set", "--seed", 7)
    assert ev.run_eval(args) == 0
    rep = read_report(tmp_path / "eval-random-test.json")
    assert fake.calls[0][3] == 7 and rep["curriculum"] == "random" and rep["complete"] is True
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("random on set [test]: success 40.00% of 5 (") and out[-1] == (
        "  pred (confidence): mean 0.500, std 0.000"
    )
    assert ev.default_report(None, "ttc", "val") == Path("eval-ttc-val.json")
    assert ev.default_report(tmp_path / "x" / ".." / "runA", None, "fit") == Path("eval-runA-fit.json")


class _Pool:
    """ProcessPoolExecutor in this process (the episodes are faked here, not in the workers)."""

    made: ClassVar[list] = []

    def __init__(self, workers, mp_context=None):
        self.made.append((workers, mp_context.get_start_method()))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def submit(self, fn, *args):
        f = Future()
        f.set_result(list(reversed(fn(*args))))  # out of order: run_eval sorts the rows back
        return f


def test_workers_split_the_scenarios_round_robin_with_their_own_seeds(fake, tmp_path, monkeypatch):
    monkeypatch.setattr(ev, "ProcessPoolExecutor", _Pool)
    _Pool.made.clear()
    args, _ = _parse("--policy", "random", "--scenarios", "set", "--workers", 2, "--seed", 3, "--record", "rec")
    ev.run_eval(args)
    assert _Pool.made == [(2, "forkserver")]
    assert fake.calls == [
        ("random", "set", ["s0", "s2", "s4"], 3, "rec", None, False),
        ("random", "set", ["s1", "s3"], 4, "rec", None, False),
    ]
    assert [r["scenario"] for r in read_report(tmp_path / "eval-random-test.json")["results"]] == IDS
    fake.calls.clear()
    args, _ = _parse("--policy", "random", "--scenarios", "set", "--workers", 9, "--limit", 1)
    ev.run_eval(args)  # never more workers than scenarios: one, in this process
    assert fake.calls == [("random", "set", ["s0"], 0, None, None, False)] and len(_Pool.made) == 1


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenarios", "set"], "give either RUN_DIR or --policy ttc|random"),
        (["r", "--policy", "ttc", "--scenarios", "set"], "give either RUN_DIR or --policy ttc|random"),
        (["--policy", "ttc", "--scenarios", "set", "--limit", "0"], "--limit must be >= 1, got 0"),
        (["--policy", "ttc", "--scenarios", "set", "--workers", "0"], "--workers must be >= 1, got 0"),
        (
            ["--policy", "ttc", "--scenarios", "set", "--split", "val"],
            "split 'val' of set has no scenarios (was it generated with --test-fraction 0 or 1?)",
        ),
    ],
)
def test_requests_refused_before_any_episode(fake, argv, message):
    with pytest.raises(UsageError) as exc:
        ev.run_eval(_parse(*argv)[0])
    assert str(exc.value) == message and fake.calls == []


def test_outputs_refused_before_any_episode(fake, tmp_path):
    (tmp_path / "file").write_text("")
    for argv, message in [
        (["--out", "file/r.json"], f"--out file/r.json: {tmp_path / 'file'} is a file, not a directory"),
        (["--out", "r.json", "--record", "file"], "--record file: is a file, not a directory"),
    ]:
        with pytest.raises(OutputPathError, match="^" + re.escape(message) + "$"):
            ev.run_eval(_parse("--policy", "ttc", "--scenarios", "set", *argv)[0])
    (tmp_path / "eval-ttc-test.episodes.jsonl").mkdir()
    with pytest.raises(OutputPathError, match=r"^--out's episode rows "):
        ev.run_eval(_parse("--policy", "ttc", "--scenarios", "set")[0])
    assert fake.calls == []


def test_a_run_or_agent_directory_as_working_directory_needs_out(fake, tmp_path, monkeypatch):
    run = tmp_path / "run"
    (run / "checkpoint").mkdir(parents=True)
    (run / "config.json").write_text("{}")
    monkeypatch.chdir(run)
    with pytest.raises(UsageError) as exc:
        ev.run_eval(_parse("--policy", "ttc", "--scenarios", "set")[0])
    assert str(exc.value) == (
        f"the working directory {run} is a run or agent directory; eval writes there only when --out says so "
        "(give --out, or run it from another directory)"
    )
    assert ev._holds_a_run(run, None) and ev._holds_a_run(run / "checkpoint", run)
    assert not ev._holds_a_run(run / "checkpoint", None) and not ev._holds_a_run(tmp_path, run)
    (run / "checkpoint").rmdir()
    (run / "checkpoint").write_text("")
    assert not ev._holds_a_run(run, None)
    (run / "agent.json").write_text("{}")
    assert ev._holds_a_run(run, None) and not ev._holds_a_run(tmp_path, None)
    (run / "config.json").unlink()
    (run / "agent.json").unlink()
    assert not ev._holds_a_run(run, None)
    assert ev.run_eval(_parse("--policy", "ttc", "--scenarios", "set", "--out", tmp_path / "r.json")[0]) == 0


def test_a_run_is_evaluated_on_a_snapshot_and_its_report_names_the_run(fake, tmp_path, capsys):
    run = untrained_run(tmp_path / "run", seed=0)
    assert ev.run_eval(_parse(run, "--scenarios", "set", "--limit", 1, "--out", tmp_path / "r.json")[0]) == 0
    (spec, scenarios, ids, seed, record, env_config, allow_pickle) = fake.calls[0]
    assert Path(spec).name == "run" and Path(spec) != run and not Path(spec).exists()  # the snapshot, removed
    assert (scenarios, ids, seed, record, env_config, allow_pickle) == ("set", ["s0"], 0, None, None, False)
    rep = read_report(tmp_path / "r.json")
    assert (rep["policy"], rep["curriculum"], rep["iteration"]) == (str(run), "c1", 1)
    assert capsys.readouterr().out.startswith(f"{run} on set [test]: success 100.00% of 1 (collision 0, ")
    (run / "run.json").write_text(json.dumps({"layout": "t-junction"}))
    with pytest.raises(UsageError) as exc:
        ev.run_eval(_parse(run, "--scenarios", "set", "--out", tmp_path / "r2.json")[0])
    assert (
        str(exc.value)
        == f"{run} was trained on t-junction scenarios, set is four-way (--zero-shot evaluates it there anyway)"
    )
    (run / "run.json").write_text(json.dumps({"layout": "four-way"}))
    assert ev.run_eval(_parse(run, "--scenarios", "set", "--out", tmp_path / "r3.json")[0]) == 0
    (run / "run.json").write_text(json.dumps({}))
    assert ev.run_eval(_parse(run, "--scenarios", "set", "--out", tmp_path / "r4.json")[0]) == 0
    assert len(fake.calls) == 3


def test_a_bad_run_directory_is_named_not_its_snapshot(fake, tmp_path):
    run = untrained_run(tmp_path / "run", seed=0)
    config = json.loads((run / "config.json").read_text())
    config["ppo"]["hidden_units"] = 8  # not the network of the checkpoint: refused by load_policy
    (run / "config.json").write_text(json.dumps(config))
    with pytest.raises(CheckpointError) as exc:
        ev.run_eval(_parse(run, "--scenarios", "set", "--out", tmp_path / "r.json")[0])
    policy = checkpoint_dir(run) / "policy.safetensors"
    assert (
        str(exc.value)
        == f"{policy}: tensor mlp_extractor.policy_net.0.weight is (4, 129) float32, expected (8, 129) torch.float32"
    )
    state = checkpoint_dir(run) / "state.json"
    state.write_text(state.read_text().replace('"iteration": 1', '"iteration": 2'))
    with pytest.raises(CheckpointError, match=f"^{re.escape(str(checkpoint_dir(run)))}: no whole copy in 20 tries"):
        ev.run_eval(_parse(run, "--scenarios", "set", "--out", tmp_path / "r.json")[0])
    with pytest.raises(UsageError, match=f"^no checkpoint in {tmp_path / 'none'}"):
        ev.run_eval(_parse(tmp_path / "none", "--scenarios", "set", "--out", tmp_path / "r.json")[0])
    assert fake.calls == []


def test_evaluate_chunk_loads_the_policy_for_the_layout_and_runs_it(monkeypatch):
    import torch

    loaded, ran = [], []

    def load(spec, seed, env_config, layout=None, allow_pickle=False):
        loaded.append((spec, seed, env_config, layout, allow_pickle))
        return "POLICY", "c2", "CONFIG"

    monkeypatch.setattr(policies_module, "load_policy", load)
    monkeypatch.setattr(scenario_module, "load_scenario_set", lambda path: _sset())
    monkeypatch.setattr(ev, "evaluate_policy", lambda *a: ran.append(a) or ["row"])
    threads = torch.get_num_threads()
    try:
        assert ev.evaluate_chunk("ttc", "set", ["s1"], 5, "rec", "ENV", True) == ["row"]
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(threads)
    assert ev.evaluate_chunk("random", "set", ["s2"]) == ["row"]
    assert loaded == [("ttc", 5, "ENV", "four-way", True), ("random", 0, None, None, False)]
    assert ran == [("POLICY", "c2", "CONFIG", "set", ["s1"], "rec"), ("POLICY", "c2", "CONFIG", "set", ["s2"], None)]


class _Env:
    """A scripted JunctionEnv: per scenario, a list of (reward, terminated, truncated, info) steps."""

    SCRIPT: ClassVar[dict] = {
        "a": [(0.1234, False, False, {"pred": 0.25}), (0.2, True, False, {"outcome": "goal", "pred": 0.5})],
        "b": [(-1.0, False, True, {})],
    }
    made: ClassVar[list] = []
    instances: ClassVar[list] = []

    def __init__(self, scenarios, split, curriculum, evaluation, config):
        self.made.append((scenarios, split, curriculum, evaluation, config))
        self.instances.append(self)
        self.log, self.closed = [], False

    def reset(self, options):
        self.sid, self.t = options["scenario"], 0
        self.log.append(("reset", self.sid))
        return np.array([self.t], float), {}

    def step(self, action):
        self.log.append(("step", self.sid, action.tolist()))
        reward, term, trunc, info = self.SCRIPT[self.sid][self.t]
        self.t += 1
        return np.array([self.t], float), reward, term, trunc, info

    def close(self):
        self.closed = True


class _Policy:
    def __init__(self, fail=False):
        self.seen, self.fail = [], fail

    def predict(self, obs, deterministic=False):
        if self.fail:
            raise RuntimeError("policy")
        self.seen.append((obs.tolist(), deterministic))
        return np.array([[obs[0] + 1.0, -1.0]]), None


def test_evaluate_policy_runs_each_scenario_to_its_end_and_closes_the_env(monkeypatch, tmp_path):
    monkeypatch.setattr(junction_env_module, "JunctionEnv", _Env)
    _Env.made.clear()
    _Env.instances.clear()
    policy = _Policy()
    rows = ev.evaluate_policy(policy, "c2", "CFG", "set", ["a", "b"])
    assert _Env.made == [("set", None, "c2", True, "CFG")]
    assert rows == [
        {"scenario": "a", "outcome": "goal", "reward": 0.323, "length": 2, "mean_pred": 0.375},
        {"scenario": "b", "outcome": "time_out", "reward": -1.0, "length": 1, "mean_pred": None},
    ]
    assert policy.seen == [([0.0], True), ([1.0], True), ([0.0], True)]
    assert _Env.instances[-1].log == [("reset", "a"), ("step", "a", [1.0, -1.0]), ("step", "a", [2.0, -1.0]),
                                      ("reset", "b"), ("step", "b", [1.0, -1.0])]  # fmt: skip
    assert _Env.instances[-1].closed

    envs, recorded = [], []

    class Recorder:
        def __init__(self, env, path):
            envs.append(env)
            recorded.append(path)
            self.reset, self.step = env.reset, env.step

    monkeypatch.setattr(recording_module, "EpisodeRecorder", Recorder)
    reset = _Env.reset
    monkeypatch.setattr(_Env, "reset", lambda self, options: (self.log.append("r"), reset(self, options))[1])
    assert ev.evaluate_policy(_Policy(), "none", "CFG", "set", ["b"], str(tmp_path))[0]["length"] == 1
    assert recorded == [tmp_path] and envs[0].log[0] == "r" and envs[0].closed
    with pytest.raises(RuntimeError, match="policy"):
        ev.evaluate_policy(_Policy(fail=True), "none", "CFG", "set", ["a"])
    assert len(_Env.made) == 3 and _Env.instances[-1].closed
