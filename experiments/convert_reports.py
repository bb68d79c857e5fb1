"""Convert single-file eval reports (the per-episode rows under ``results``, ~4,800 indented lines)
into the current form: a small summary ``X.json`` and ``X.episodes.jsonl`` beside it
(:mod:`train.report_io`). Every other field keeps its value and order; the rows keep theirs.

Usage: python experiments/convert_reports.py [DIR_OR_FILE ...]   (default: results/)
Files that are not single-file eval reports (already converted, tables, summaries) are skipped.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from train.report_io import read_report, write_report  # noqa: E402


def is_old_report(path: Path) -> bool:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return (
        isinstance(data, dict)
        and isinstance(data.get("results"), list)
        and "success_rate" in data
        and "episodes_file" not in data
    )


def convert(path: Path) -> None:
    old = read_report(path)
    write_report(path, old)
    new = read_report(path)
    assert {k: new[k] for k in old} == old, f"{path}: the converted report differs from the original"


def main(argv: list[str]) -> int:
    targets = [Path(a) for a in argv] or [ROOT / "results"]
    files = sorted(p for t in targets for p in ([t] if t.is_file() else t.rglob("*.json")))
    done = [p for p in files if is_old_report(p)]
    for p in done:
        convert(p)
        print(f"converted {p}")
    print(f"{len(done)} report(s) converted, {len(files) - len(done)} other JSON file(s) left as they are")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
