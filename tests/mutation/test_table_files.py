"""``train.table``'s files: ``table.md`` rendered in full, ``table.json`` and ``table.md`` written only when
they change (issue 36's mutation run: each assertion pins a value a mutant changes)."""

from __future__ import annotations

import json
import os

from train.table import render_markdown, write_if_changed, write_table


def _table() -> dict:
    seed = {"run": "t_c1_seed0", "success_rate": 0.5, "by_goal": {"left": 0.5}, "convergence_iteration": None}
    entry = {"success": {"best": 0.5, "mean": 0.5, "sd": 0.0, "min": 0.5, "n": 1}, "by_goal": {"left": 0.5}}
    entry |= {"seeds": [seed], "paper": 99.39, "paper_convergence": "6 M"}
    return {"seeds": [0], "convergence_definition": "d", "command": "a", "layouts": {"t": {"c1": entry}}}


def test_write_if_changed_writes_only_new_content_and_says_so(tmp_path):
    path = tmp_path / "f.txt"
    assert write_if_changed(path, "é") is True and path.read_bytes() == "é".encode()
    os.utime(path, ns=(1, 1))
    assert write_if_changed(path, "é".encode()) is False and path.stat().st_mtime_ns == 1
    assert write_if_changed(path, b"x") is True and path.read_bytes() == b"x"


def test_write_table_keeps_a_table_that_differs_only_in_its_command(tmp_path):
    table = _table()
    write_table(table, tmp_path)
    assert (tmp_path / "table.json").read_text() == json.dumps(table, indent=1) + "\n"
    assert (tmp_path / "table.md").read_text() == render_markdown(table)
    for name in ("table.json", "table.md"):
        os.utime(tmp_path / name, ns=(1, 1))
    write_table({**table, "command": "b"}, tmp_path)
    assert [(tmp_path / n).stat().st_mtime_ns for n in ("table.json", "table.md")] == [1, 1]
    assert json.loads((tmp_path / "table.json").read_text())["command"] == "a"
    table["seeds"] = [0, 1]
    write_table(table, tmp_path)
    assert json.loads((tmp_path / "table.json").read_text())["seeds"] == [0, 1]
    assert "over seeds [0, 1]" in (tmp_path / "table.md").read_text()
    (tmp_path / "table.json").write_text("{not json")
    write_table(table, tmp_path)
    assert json.loads((tmp_path / "table.json").read_text()) == table
