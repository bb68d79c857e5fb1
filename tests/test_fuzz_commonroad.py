"""Fuzz (hypothesis) the CommonRoad reader (``junction import-commonroad``) on the real fixture files, and
the files of a set imported from them.

A file with changed bytes (truncated, flipped, inserted), or with an element's text or attribute set to
any value or removed, is read into a scenario or refused with :class:`CommonRoadError` naming the file;
never another exception. The reader runs where the command runs it: a worker process with protobuf's
pure-Python implementation (:func:`generate.commonroad.read_files`), one for the module.

10 derandomized examples per test in CI; ``JUNCTION_FUZZ_EXAMPLES=2000`` for the long run
(docs/reliability.md gives its figures).
"""

from __future__ import annotations

import concurrent.futures
import itertools
import math
import multiprocessing
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from test_fuzz_loaders import bytes_mutation, fuzz_settings, mutate

from generate.commonroad import PROTOBUF_ENV, CommonRoadError, read_file

pytestmark = pytest.mark.slow  # a worker process reading 300 kB XML files

FUZZ = fuzz_settings(10)
FILES = sorted((Path(__file__).parent / "data" / "commonroad").glob("*.xml"))

#: Elements the reader's own code reads (after commonroad-io has parsed the file), and a few it does not.
TAGS = [
    "planningProblem",
    "initialState",
    "goalState",
    "position",
    "point",
    "x",
    "y",
    "orientation",
    "velocity",
    "time",
    "intervalStart",
    "intervalEnd",
    "exact",
    "dynamicObstacle",
    "shape",
    "rectangle",
    "length",
    "width",
    "trajectory",
    "state",
    "lanelet",
    "leftBound",
    "rightBound",
    "successor",
    "intersection",
    "incoming",
    "incomingLanelet",
    "successorsLeft",
    "successorsStraight",
    "successorsRight",
    "type",
    "commonRoad",
]
VALUES = st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e309", "", "x", "50195", "60000", "-0.0"]) | st.text(
    max_size=8
).map(lambda t: "".join(c for c in t if c.isprintable()))


def _read(path: str):
    """:func:`read_file` in the worker: the error's type and message, or a summary of the scenario."""
    try:
        got = read_file(Path(path))
    except CommonRoadError as exc:
        return "refused", str(exc)
    except Exception as exc:  # reported to the test, which fails on it
        return "leaked", f"{type(exc).__name__}: {exc}"
    finite = all(math.isfinite(float(v)) for row in got.rows for v in row[2:])
    return "loaded", (got.scenario.id, got.steps, len(got.rows), finite)


@pytest.fixture(scope="module")
def reader():
    """One spawned worker with protobuf's pure-Python implementation (set before it starts)."""
    old = os.environ.get(PROTOBUF_ENV)
    os.environ[PROTOBUF_ENV] = "python"
    pool = concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    try:
        assert pool.submit(_read, str(FILES[0])).result()[0] == "loaded"  # the worker starts now
    finally:
        if old is None:
            os.environ.pop(PROTOBUF_ENV, None)
        else:
            os.environ[PROTOBUF_ENV] = old
    yield lambda p: pool.submit(_read, str(p)).result()
    pool.shutdown()


def _check(reader, path: Path) -> None:
    kind, what = reader(path)
    assert kind != "leaked", f"{path}: {what}"
    if kind == "refused":
        assert str(path) in what and "\n" not in what, what
    else:
        assert what[3], f"{path} loaded with non-finite track values: {what}"


@FUZZ
@given(which=st.integers(0, len(FILES) - 1), mutations=st.lists(bytes_mutation(), min_size=1, max_size=3))
def test_fuzz_commonroad_bytes(reader, tmp_path, which, mutations):
    blob = FILES[which].read_bytes()
    new = mutate(blob, mutations)
    assume(new != blob)
    path = tmp_path / FILES[which].name
    path.write_bytes(new)
    _check(reader, path)


@FUZZ
@given(
    which=st.integers(0, len(FILES) - 1),
    tag=st.sampled_from(TAGS),
    index=st.integers(-4, 3),
    edit=st.sampled_from(["text", "attribute", "remove"]),
    attribute=st.sampled_from(["id", "ref", "commonRoadVersion", "timeStepSize", "benchmarkID"]),
    value=VALUES,
)
def test_fuzz_commonroad_elements(reader, tmp_path, which, tag, index, edit, attribute, value):
    """An element's text or attribute set to ``value``, or the element removed: one of the first or last
    four of its tag (the planning problem's, the ego's start and goal, come last in the file)."""
    from lxml import etree

    tree = etree.parse(str(FILES[which]))
    found = list(tree.getroot().iter(tag))
    assume(found)
    el = found[index] if -len(found) <= index < len(found) else found[index % len(found)]
    if edit == "text":
        el.text = value
    elif edit == "attribute":
        el.set(attribute, value)
    elif el.getparent() is not None:
        el.getparent().remove(el)
    else:
        el.clear()
    path = tmp_path / FILES[which].name
    tree.write(str(path))
    _check(reader, path)


# ---------------------------------------------------------------- a set imported from CommonRoad files


@pytest.fixture(scope="module")
def imported_set(tmp_path_factory) -> Path:
    from generate.commonroad import import_set

    return import_set(FILES, tmp_path_factory.mktemp("zam") / "set", n_train=2, seed=0)


_COPIES = itertools.count()


def _set_files(root: Path) -> list[Path]:
    return [root / "manifest.json", root / "map.json", root / "net.net.xml", *sorted((root / "tracks").iterdir())]


def _load_all(root: Path) -> None:
    """What an env of the set reads: the manifest, map and net (``load_scenario_set``), and every tracks file."""
    from generate.scenario import load_scenario_set, read_tracks

    sset = load_scenario_set(root)
    for sc in sset.scenarios:
        read_tracks(root / sc.tracks_file, 5)


@FUZZ
@given(which=st.integers(0, 5), mutations=st.lists(bytes_mutation(), min_size=1, max_size=3))
def test_fuzz_imported_set_bytes(imported_set, tmp_path, which, mutations):
    """An imported set's manifest, lanelet map, net or tracks file with changed bytes: the set loads or is
    refused with the project's error naming the set or the file (a fresh copy per example: the map reader
    caches by path)."""
    from sumo_net.errors import JunctionError

    root = Path(shutil.copytree(imported_set, tmp_path / f"set{next(_COPIES)}"))
    target = _set_files(root)[which]
    blob = target.read_bytes()
    new = mutate(blob, mutations)
    assume(new != blob)
    target.write_bytes(new)
    try:
        _load_all(root)
    except JunctionError as exc:
        assert str(root) in str(exc) and "\n" not in str(exc), exc
