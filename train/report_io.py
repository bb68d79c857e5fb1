"""Eval reports on disk: a small summary JSON and the per-episode rows as JSONL beside it.

``junction eval --out X.json`` writes

- ``X.json``: everything but the per-episode rows (success rate, outcomes, per goal direction,
  pred statistics, the command...), plus ``episodes_file`` (the rows file's name, in the same
  directory), ``episodes_sha256``, ``episodes_rows`` and ``summary_sha256`` (its own SHA-256, so a
  flipped digit is found; reports written before release 0.4 have none);
- ``X.episodes.jsonl``: one JSON object per episode (scenario, outcome, reward, length,
  mean_pred, goal), in evaluation order.

The rows are written first and the summary last, each atomically (:func:`sumo_net.atomic.atomic_write`):
the summary is the commit point. A kill between the two leaves the previous summary, which every
summary reader (``junction plot``, the table) still reads as it was; :func:`read_report` refuses
rows that do not match their summary's SHA-256, by name, instead of pairing them with it. Two evals
writing one ``--out`` at once take turns (an exclusive ``flock`` of the report's directory around
the pair; :func:`read_report` takes it shared), so the pair on disk is always one eval's.

Old single-file reports (the rows under ``results`` in the one JSON file) are still read by
:func:`read_report` and :func:`read_summary`.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
from collections.abc import Iterator
from pathlib import Path

from sumo_net.atomic import atomic_write
from sumo_net.errors import JunctionError

ROWS_SUFFIX = ".episodes.jsonl"
#: Summary fields that describe the rows file.
ROWS_FIELDS = ("episodes_file", "episodes_sha256", "episodes_rows")


class ReportError(JunctionError, ValueError):
    """An eval report or its rows file that cannot be read; names the file."""


def rows_path(path: str | Path) -> Path:
    """The rows file of the summary ``path``: ``X.json`` -> ``X.episodes.jsonl``."""
    path = Path(path)
    stem = path.name[: -len(".json")] if path.name.endswith(".json") else path.name
    return path.with_name(stem + ROWS_SUFFIX)


def _rows_bytes(rows: list[dict]) -> bytes:
    return "".join(json.dumps(r) + "\n" for r in rows).encode("utf-8")


def write_report(path: str | Path, report: dict) -> Path:
    """Write ``report`` (a dict with the per-episode rows under ``results``) as a summary at ``path``
    and the rows beside it; returns ``path``."""
    path = Path(path)
    summary = {k: v for k, v in report.items() if k != "results"}
    rows = report.get("results", [])
    data = _rows_bytes(rows)
    rows_file = rows_path(path)
    summary.update(
        episodes_file=rows_file.name, episodes_sha256=hashlib.sha256(data).hexdigest(), episodes_rows=len(rows)
    )
    summary["summary_sha256"] = _summary_sha256(summary)
    with _pair_lock(path, fcntl.LOCK_EX):  # another eval to the same --out waits: never its rows, our summary
        atomic_write(rows_file, data)
        atomic_write(path, json.dumps(summary, indent=1) + "\n")
    return path


@contextlib.contextmanager
def _pair_lock(path: Path, kind: int) -> Iterator[None]:
    """``flock`` of ``path``'s directory (exclusive to write a summary and its rows, shared to read them);
    none where the directory cannot be opened."""
    try:
        fd = os.open(path.parent if str(path.parent) else ".", os.O_RDONLY)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, kind)
        yield
    finally:
        os.close(fd)  # releases the lock


def _summary_sha256(summary: dict) -> str:
    body = {k: v for k, v in summary.items() if k != "summary_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def summary_intact(data: dict) -> bool:
    """False if ``data`` (a summary) holds a ``summary_sha256`` that its content does not match, or holds
    none but a key a few edits from that name (a flipped byte there would make it look like a report
    written before release 0.4, which has no hash to check)."""
    if "summary_sha256" in data:
        return data["summary_sha256"] == _summary_sha256(data)
    return not any(_edits(str(k), "summary_sha256", 3) <= 3 for k in data)


def _edits(a: str, b: str, limit: int) -> int:
    """Levenshtein distance of ``a`` and ``b``, or ``limit + 1`` once it exceeds ``limit``."""
    if abs(len(a) - len(b)) > limit:
        return limit + 1
    row = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        prev, row[0] = row[0], i
        for j, cb in enumerate(b, 1):
            prev, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, prev + (ca != cb))
        if min(row) > limit:
            return limit + 1
    return row[-1]


def _load_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ReportError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ReportError(f"{path}: not a readable JSON file ({exc})") from None
    if not isinstance(data, dict):
        raise ReportError(f"{path}: not an eval report (a JSON {type(data).__name__}, expected an object)")
    if not summary_intact(data):
        raise ReportError(f"{path}: corrupt (its content does not match its own SHA-256, or that key is damaged)")
    return data


def read_summary(path: str | Path) -> dict:
    """The summary of the report at ``path`` (new or old form), without the per-episode rows."""
    return {k: v for k, v in _load_json(Path(path)).items() if k != "results"}


def read_rows(path: str | Path, summary: dict) -> list[dict]:
    """The per-episode rows named by ``summary`` (read from ``path``), checked against its SHA-256."""
    path = Path(path)
    name = summary.get("episodes_file")
    if not isinstance(name, str) or Path(name).name != name:
        raise ReportError(f"{path}: field 'episodes_file' must name a file beside it, got {name!r}")
    rows_file = path.with_name(name)
    try:
        data = rows_file.read_bytes()
    except OSError as exc:
        raise ReportError(f"{rows_file} (the episodes of {path}): cannot read it ({exc.strerror or exc})") from None
    if hashlib.sha256(data).hexdigest() != summary.get("episodes_sha256"):
        raise ReportError(
            f"{rows_file}: does not match the SHA-256 recorded in {path} (written by another "
            "evaluation, or an evaluation that was stopped between the two files); rerun it"
        )
    rows = []
    for i, line in enumerate(data.decode("utf-8").splitlines(), start=1):
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ReportError(f"{rows_file}: line {i}: not JSON ({exc})") from None
        if not isinstance(row, dict):
            raise ReportError(f"{rows_file}: line {i}: expected a JSON object")
        rows.append(row)
    return rows


def read_report(path: str | Path) -> dict:
    """The whole report at ``path`` with its rows under ``results``, as ``junction eval`` built it
    (the summary's ``episodes_*`` fields included). An old single-file report is returned as is."""
    path = Path(path)
    with _pair_lock(path, fcntl.LOCK_SH):
        data = _load_json(path)
        if "results" in data and "episodes_file" not in data:  # the old single-file form
            if not isinstance(data["results"], list):
                raise ReportError(f"{path}: field 'results' must be a list of episodes")
            return data
        return {**data, "results": read_rows(path, data)}
