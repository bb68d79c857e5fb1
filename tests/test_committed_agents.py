"""The committed agents reproduce their committed test reports, episode for episode.

Every agent exported by ``junction reproduce --export`` under ``results/agents/`` (the 18 agents of
the table in ``reproduce/``, the 9 of ``reproduce-zam/``) has its run's test report beside its table
(``reproduce*/runs/<source>/eval-test.episodes.jsonl``). The archived tables' agents left the tree in
issue 33 (commit 15e8300 holds them, with this test run over them too). On the scenario set that
``junction generate`` makes on its defaults (for the ZAM agents: the whole ZAM_Tjunction-1 set imported as
the README does, where this machine has it, skipped elsewhere), with the report's content hash, the agent's
first test episodes, run by the function ``junction eval AGENT --scenarios DIR`` runs (and once
through that command itself), must end as the report says: same outcome, same length, the same reward.
So a committed number cannot silently drift from the committed weights (a loader change, an env
change that the golden files miss, a torch upgrade), and each agent loads on a fresh machine.
Real SUMO, real torch; no fake.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from generate.scenario import load_scenario_set, scenario_set_hash
from train.report_io import read_report

pytestmark = pytest.mark.slow  # real SUMO and torch, every committed agent

REPO = Path(__file__).resolve().parents[1]
#: (agents directory, the runs directory holding their reports)
ARCHIVES = [
    (REPO / "results" / "agents", REPO / "reproduce" / "runs"),
    (REPO / "results" / "agents", REPO / "reproduce-zam" / "runs"),
]
#: episodes checked per agent: the first ones of the test split
LIMIT = 10
LIMIT_2 = ("--limit", "2", "--out")  # the command-line check's episodes and its report flag


def _agents() -> list[tuple[Path, Path]]:
    out = []
    for agents, runs in ARCHIVES:
        for agent in sorted(agents.glob("*/agent.json")):
            source = json.loads(agent.read_text())["source"]
            report = runs / source / "eval-test.json"
            if report.exists() and (runs / source / "eval-test.episodes.jsonl").exists():
                out.append((agent.parent, report))
    return out


AGENTS = _agents()


@pytest.fixture(scope="module")
def default_sets(tmp_path_factory) -> dict[str, Path]:
    """The paper's default scenario sets, generated here (about 2 s for both)."""
    root = tmp_path_factory.mktemp("default_sets")
    sets = {}
    for layout in ("four-way", "t-junction"):
        out = root / layout
        proc = subprocess.run(
            [sys.executable, "-m", "train.cli", "generate", "--layout", layout, "--out", str(out)],
            capture_output=True,
            text=True,
            check=False,
        )
        assert proc.returncode == 0, proc.stderr
        sets[layout] = out
    return sets


def test_every_reproduced_agent_has_its_report():
    """Each agent of the table has its run's report committed, or this test file checks nothing."""
    exported = sorted(p.parent.name for p in (REPO / "results" / "agents").glob("*/agent.json"))
    checked = sorted(a.name for a, _ in AGENTS if a.parent == REPO / "results" / "agents")
    assert exported and checked == exported


#: runs in a subprocess, once per layout: one libsumo simulation at a time, and torch's import
#: paid once for all that layout's agents; the same function ``junction eval`` runs per chunk
_EVAL = """
import json, sys
from generate.scenario import load_scenario_set
from train.evaluate import evaluate_chunk
scenarios, limit, out, agents = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4:]
ids = [sc.id for sc in load_scenario_set(scenarios).split("test")][:limit]
with open(out, "w") as f:
    json.dump({a: evaluate_chunk(a, scenarios, ids) for a in agents}, f)
"""


@pytest.fixture(scope="module")
def sets(default_sets, request) -> dict[str, Path]:
    """Every layout's set: the generated defaults, and the imported ZAM set where its files are here."""
    out = dict(default_sets)
    if any(json.loads(r.read_text())["layout"] == "zam-tjunction" for _, r in AGENTS):
        try:
            out["zam-tjunction"] = request.getfixturevalue("zam_whole_set")
        except pytest.skip.Exception:  # no ../shared here: the ZAM agents' tests skip, the others run
            pass
    return out


@pytest.fixture(scope="module")
def evaluated(sets, tmp_path_factory) -> dict[str, list[dict]]:
    """Agent directory -> its first LIMIT test episodes' rows, evaluated now."""
    by_layout: dict[str, list[str]] = {}
    for agent, report in AGENTS:
        by_layout.setdefault(json.loads(report.read_text())["layout"], []).append(str(agent))
    out, tmp = {}, tmp_path_factory.mktemp("evaluated")
    for layout, agents in by_layout.items():
        if layout not in sets:
            continue
        rows = tmp / f"{layout}.json"
        proc = subprocess.run(
            [sys.executable, "-c", _EVAL, str(sets[layout]), str(LIMIT), str(rows), *agents],
            capture_output=True,
            text=True,
            check=False,
        )
        assert proc.returncode == 0, proc.stderr
        out.update(json.loads(rows.read_text()))
    return out


@pytest.mark.parametrize(("agent", "report"), AGENTS, ids=[f"{a.parent.parent.name}/{a.name}" for a, _ in AGENTS])
def test_agent_reproduces_its_report(agent, report, sets, evaluated):
    summary = json.loads(report.read_text())
    layout = summary["layout"]
    if layout not in sets:
        pytest.skip(f"the {layout} set is not on this machine (see tests/conftest.py, ZAM_TAR)")
    scenarios = sets[layout]
    assert scenario_set_hash(scenarios) == summary["scenario_hash"], (
        f"{report}: made on another scenario set than this project makes of {layout} today"
    )
    committed = {row["scenario"]: row for row in read_report(report)["results"]}
    got = evaluated[str(agent)]
    assert [r["scenario"] for r in got] == [sc.id for sc in load_scenario_set(scenarios).split("test")][:LIMIT]
    for row in got:
        want = committed[row["scenario"]]
        assert (row["outcome"], row["length"]) == (want["outcome"], want["length"]), (agent, row, want)
        assert row["reward"] == pytest.approx(want["reward"], abs=1e-2), (agent, row, want)


def test_junction_eval_runs_a_committed_agent(default_sets, tmp_path):
    """The README's command on one committed agent: its first episodes end as the committed report says."""
    agent, report = AGENTS[0]
    layout = json.loads(report.read_text())["layout"]
    out = tmp_path / "eval.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "train.cli",
            "eval",
            str(agent),
            "--scenarios",
            str(default_sets[layout]),
            *LIMIT_2,
            str(out),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in out.with_suffix(".episodes.jsonl").read_text().splitlines()]
    committed = {row["scenario"]: row for row in read_report(report)["results"]}
    assert len(rows) == 2
    for row in rows:
        want = committed[row["scenario"]]
        assert (row["outcome"], row["length"]) == (want["outcome"], want["length"]), (agent, row, want)
        assert row["reward"] == pytest.approx(want["reward"], abs=1e-2), (agent, row, want)
