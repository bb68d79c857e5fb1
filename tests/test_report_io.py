"""Eval reports as a small summary JSON plus per-episode JSONL rows (train/report_io.py): pure
file tests, no SUMO."""

from __future__ import annotations

import json

import pytest

from train.plot import load_report
from train.report_io import ReportError, read_report, read_summary, rows_path, write_report

ROWS = [
    {
        "scenario": f"s{i}",
        "outcome": "goal" if i % 2 else "collision",
        "reward": 1.125 * i,
        "length": 10 + i,
        "mean_pred": None,
        "goal": "left",
    }
    for i in range(5)
]
REPORT = {
    "policy": "ttc",
    "layout": "four-way",
    "split": "test",
    "episodes": 5,
    "success_rate": 0.4,
    "outcomes": {"goal": 2, "collision": 3},
    "curriculum": "ttc",
    "results": ROWS,
}


def test_summary_and_rows_round_trip(tmp_path):
    out = write_report(tmp_path / "eval-ttc-test.json", REPORT)
    assert rows_path(out) == tmp_path / "eval-ttc-test.episodes.jsonl"
    summary = json.loads(out.read_text())
    assert "results" not in summary and summary["episodes_file"] == "eval-ttc-test.episodes.jsonl"
    assert summary["episodes_rows"] == 5 and len(rows_path(out).read_text().splitlines()) == 5
    back = read_report(out)
    assert back["results"] == ROWS and {k: back[k] for k in REPORT} == REPORT
    assert read_summary(out) == summary
    assert load_report(out)["success_rate"] == 0.4  # junction plot reads the summary alone


def test_old_single_file_reports_are_still_read(tmp_path):
    old = tmp_path / "old.json"
    old.write_text(json.dumps(REPORT, indent=1))
    assert read_report(old) == REPORT
    assert "results" not in read_summary(old) and read_summary(old)["success_rate"] == 0.4


def test_rows_that_do_not_match_their_summary_are_refused_by_name(tmp_path):
    out = write_report(tmp_path / "a.json", REPORT)
    rows = rows_path(out)
    rows.write_text(rows.read_text().replace('"goal"', '"off_road"', 1))
    with pytest.raises(ReportError, match="does not match the SHA-256") as info:
        read_report(out)
    assert str(rows) in str(info.value) and str(out) in str(info.value)
    rows.unlink()
    with pytest.raises(ReportError, match="cannot read it"):
        read_report(out)


def test_a_summary_naming_a_file_elsewhere_is_refused(tmp_path):
    out = write_report(tmp_path / "a.json", REPORT)
    out.write_text(json.dumps({**json.loads(out.read_text()), "episodes_file": "../x.jsonl"}))
    with pytest.raises(ReportError, match="'episodes_file' must name a file beside it"):
        read_report(out)


def test_a_name_without_json_gets_the_suffix_appended(tmp_path):
    assert rows_path(tmp_path / "report") == tmp_path / "report.episodes.jsonl"
