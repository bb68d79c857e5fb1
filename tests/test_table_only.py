"""``junction reproduce --table-only`` leaves the table's files untouched (bytes and mtime) when nothing
changed: run twice on a copy of the committed table ``reproduce/``, the second run writes nothing.

Before, every call rewrote ``reproduce.json``, ``table.json`` and ``command.txt`` (three tracked files
of this repository) even with nothing to tabulate anew. Real scenario sets: the paper's defaults,
generated in the working directory as a user's first call does (about 8 s).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from cli_helpers import ROOT, junction

pytestmark = pytest.mark.slow  # generates the paper's two default scenario sets

#: the record of the committed table may predate settings added since (written once, then kept)
REFRESHED = {"reproduce.json", "table.json"}


def _files(d: Path) -> dict[str, tuple[bytes, int]]:
    return {str(p.relative_to(d)): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(d.rglob("*")) if p.is_file()}


def test_table_only_twice_writes_nothing_the_second_time(tmp_path):
    out = tmp_path / "reproduce"
    shutil.copytree(ROOT / "reproduce", out)
    committed = _files(out)
    r = junction("reproduce", "--out", out, "--table-only", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    first = _files(out)
    assert set(first) == set(committed)  # nothing added (no command.txt line either)
    changed = {name for name in first if first[name][0] != committed[name][0]}
    assert changed <= REFRESHED, changed  # the table, its figures and every run's files are as committed
    r = junction("reproduce", "--out", out, "--table-only", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert _files(out) == first  # bytes and mtime


def test_table_only_writes_what_changed(tmp_path):
    """A finished run's report changed: its table is rewritten, the untouched files are not."""
    import json

    out = tmp_path / "reproduce"
    shutil.copytree(ROOT / "reproduce", out)
    assert junction("reproduce", "--out", out, "--table-only", cwd=tmp_path).returncode == 0
    before = _files(out)
    report = out / "runs" / "t-junction_c1_seed0" / "eval-test.json"
    data = json.loads(report.read_text())
    data["success_rate"] = 0.5
    report.write_text(json.dumps(data))
    r = junction("reproduce", "--out", out, "--table-only", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    after = _files(out)
    changed = {name for name in after if after[name] != before[name]}
    assert {"table.json", "table.md", "runs/t-junction_c1_seed0/eval-test.json"} <= changed
    assert "reproduce.json" not in changed and "figures/four-way-success.png" not in changed
