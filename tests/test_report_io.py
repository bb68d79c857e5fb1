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
    from train.report_io import _summary_sha256

    out = write_report(tmp_path / "a.json", REPORT)
    summary = {**json.loads(out.read_text()), "episodes_file": "../x.jsonl"}
    out.write_text(json.dumps(summary))
    with pytest.raises(ReportError, match=r"corrupt \(its content does not match its own SHA-256"):
        read_report(out)  # a changed field, its hash not recomputed
    out.write_text(json.dumps({**summary, "summary_sha256": _summary_sha256(summary)}))
    with pytest.raises(ReportError, match="'episodes_file' must name a file beside it"):
        read_report(out)


def test_a_name_without_json_gets_the_suffix_appended(tmp_path):
    assert rows_path(tmp_path / "report") == tmp_path / "report.episodes.jsonl"


def test_two_evals_to_one_out_leave_one_evals_pair(tmp_path, monkeypatch):
    """Eval A has written its rows and not yet its summary when eval B writes the same --out. Before, B's
    rows and summary landed in between and A's summary then named B's rows: the report was unreadable. B
    now waits for A's pair (a flock of the directory), so the files on disk are one eval's."""
    import threading

    from train import report_io

    out = tmp_path / "eval.json"
    a = {**REPORT, "policy": "A", "results": ROWS}
    b = {**REPORT, "policy": "B", "results": ROWS[:2], "episodes": 2}
    real = report_io.atomic_write
    started = threading.Event()

    def b_writes():
        started.set()
        write_report(out, b)

    thread = threading.Thread(target=b_writes)

    def atomic_write(path, data, **kw):
        real(path, data, **kw)
        if path == rows_path(out) and not thread.is_alive() and not started.is_set():
            thread.start()  # B starts between A's rows and A's summary
            started.wait()
            thread.join(timeout=1.0)  # B blocks on the lock; without it B finishes here

    monkeypatch.setattr(report_io, "atomic_write", atomic_write)
    write_report(out, a)
    thread.join()
    got = read_report(out)
    assert got["policy"] == "B" and got["results"] == ROWS[:2]


def test_a_flip_in_the_hash_key_does_not_make_a_report_look_old(tmp_path):
    """Reports before release 0.4 have no summary_sha256 and still load; a flipped byte in that key's name
    (the 2,000-example fuzz found it) would have made a changed report look like one of them."""
    out = write_report(tmp_path / "a.json", REPORT)
    text = out.read_text()
    old = json.loads(text)
    del old["summary_sha256"]
    out.write_text(json.dumps(old))
    assert read_report(out)["policy"] == "ttc"  # an old report: no hash to check
    out.write_text(text.replace('"summary_sha256"', '"rummary_sha256"').replace('"ttc"', '"TTC"', 1))
    with pytest.raises(ReportError, match=r"a\.json: corrupt"):
        read_report(out)
