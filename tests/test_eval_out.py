"""``junction eval`` never writes into a run or agent directory unless ``--out`` says so (issue 33).

Before, the README's own ``junction eval results/agents/RUN --scenarios DIR`` wrote its report into
the agent's directory, and every later eval of that agent was refused ("unexpected file in an agent
directory"). Real SUMO, a shipped agent (copied), a 60-scenario four-way set.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from cli_helpers import ROOT, junction

from train.evaluate import default_report

pytestmark = pytest.mark.slow  # subprocesses with torch and SUMO

AGENT = ROOT / "results" / "agents" / "four-way_none_seed0"


def _files(d: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(d.iterdir())}


def test_default_report_is_in_the_working_directory_named_by_run_and_split(tmp_path):
    assert default_report(tmp_path / "runs" / "four-way_c1_seed0", None, "val") == Path(
        "eval-four-way_c1_seed0-val.json"
    )
    assert default_report(Path("results/agents/x/"), None, "test") == Path("eval-x-test.json")
    assert default_report(None, "ttc", "test") == Path("eval-ttc-test.json")


def test_eval_of_an_agent_without_out_leaves_the_agent_alone(tmp_path, fourway_set):
    agent = shutil.copytree(AGENT, tmp_path / "agents" / AGENT.name)
    before = _files(agent)
    work = tmp_path / "work"
    work.mkdir()
    for _ in range(2):  # the second eval of the same agent runs too (it was refused before)
        r = junction("eval", agent, "--scenarios", fourway_set, "--limit", 1, cwd=work)
        assert r.returncode == 0, r.stderr
        assert _files(agent) == before
    assert sorted(p.name for p in work.iterdir()) == [
        "eval-four-way_none_seed0-test.episodes.jsonl",
        "eval-four-way_none_seed0-test.json",
    ]
    assert "report eval-four-way_none_seed0-test.json" in r.stdout


def test_eval_from_inside_an_agent_directory_needs_out(tmp_path, fourway_set):
    agent = shutil.copytree(AGENT, tmp_path / AGENT.name)
    before = _files(agent)
    r = junction("eval", ".", "--scenarios", fourway_set, "--limit", 1, cwd=agent)
    assert r.returncode == 2 and "run or agent directory" in r.stderr and "--out" in r.stderr
    assert _files(agent) == before
    # --out says so: then it writes where it is told, even there
    r = junction("eval", ".", "--scenarios", fourway_set, "--limit", 1, "--out", "mine.json", cwd=agent)
    assert r.returncode == 0, r.stderr
    assert set(_files(agent)) - set(before) == {"mine.json", "mine.episodes.jsonl"}
