"""Shared fixtures: built nets and small scenario sets, made once per test session.

Importing this file points ``SUMO_JUNCTION_CACHE`` at a fresh temporary directory (removed at
exit), so tests never read or write the user's ``~/.cache/sumo-junction-rl`` and every build in
a session really runs netconvert once.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

_CACHE = tempfile.mkdtemp(prefix="sumo-junction-test-cache-")
os.environ["SUMO_JUNCTION_CACHE"] = _CACHE
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)

#: Scenarios per fixture set (train + test).
SET_COUNT = 60


@pytest.fixture(scope="session")
def sumo_cache() -> Path:
    """The session's net cache directory (``$SUMO_JUNCTION_CACHE``)."""
    return Path(_CACHE)


@pytest.fixture(scope="session")
def fourway_net(sumo_cache: Path) -> Path:
    """``.net.xml`` of the default four-way junction (:data:`sumo_net.layout.FOUR_WAY`)."""
    from sumo_net.build import build_net
    from sumo_net.layout import FOUR_WAY

    return build_net(FOUR_WAY)


@pytest.fixture(scope="session")
def tjunction_net(sumo_cache: Path) -> Path:
    """``.net.xml`` of the default T-junction (:data:`sumo_net.layout.T_JUNCTION`)."""
    from sumo_net.build import build_net
    from sumo_net.layout import T_JUNCTION

    return build_net(T_JUNCTION)


def _make_set(tmp_path_factory: pytest.TempPathFactory, layout: str) -> Path:
    from generate.sampling import default_settings
    from generate.writer import generate_set

    out = tmp_path_factory.mktemp(f"{layout}-set") / "set"
    return generate_set(default_settings(layout, count=SET_COUNT, seed=0), out)


@pytest.fixture(scope="session")
def fourway_set(tmp_path_factory: pytest.TempPathFactory, sumo_cache: Path) -> Path:
    """Directory of a four-way scenario set (paper defaults, 60 scenarios, seed 0). Read only:
    copy it before changing anything."""
    return _make_set(tmp_path_factory, "four-way")


@pytest.fixture(scope="session")
def tjunction_set(tmp_path_factory: pytest.TempPathFactory, sumo_cache: Path) -> Path:
    """Directory of a T-junction scenario set (paper defaults, 60 scenarios, seed 0). Read only:
    copy it before changing anything."""
    return _make_set(tmp_path_factory, "t-junction")


@pytest.fixture
def sumo():
    """``start(args)`` runs ``libsumo.start(["sumo", *args])`` and returns the libsumo module;
    the simulation is closed at teardown whatever happens (libsumo runs one simulation per
    process, so a test that leaves one open breaks every later test)."""
    import libsumo

    if libsumo.simulation.isLoaded():
        libsumo.close()

    def start(args: list[str]):
        libsumo.start(["sumo", *map(str, args)])
        return libsumo

    try:
        yield start
    finally:
        if libsumo.simulation.isLoaded():
            libsumo.close()


@pytest.fixture
def closing():
    """``closing(obj)`` registers an env or traffic to be closed at teardown, whatever happens
    (libsumo holds one simulation per process)."""
    opened = []

    def register(obj):
        opened.append(obj)
        return obj

    try:
        yield register
    finally:
        for obj in reversed(opened):
            obj.close()


@pytest.fixture
def fw_env(fourway_set, closing):
    """A four-way JunctionEnv over all 60 scenarios of ``fourway_set`` (train and test)."""
    from env.adapters.junction_env import JunctionEnv

    return closing(JunctionEnv(fourway_set, split=None))


#: CommonRoad's 547 ZAM_Tjunction-1 files (issue 32), where this machine has them
ZAM_TAR = Path(
    os.environ.get(
        "JUNCTION_COMMONROAD_TAR", Path(__file__).parents[2] / "shared/data/commonroad/ZAM_Tjunction-1.tar.xz"
    )
)


@pytest.fixture(scope="session")
def zam_whole_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The whole ZAM_Tjunction-1 set imported as the README does (``--train 380 --seed 0``: the table's
    set, hash c695a4f5...), once per session; skipped where ``ZAM_TAR`` is missing. Read only."""
    import tarfile

    from generate.commonroad import import_set

    if not ZAM_TAR.exists():
        pytest.skip(f"the whole ZAM_Tjunction-1 set is not here ({ZAM_TAR})")
    src = tmp_path_factory.mktemp("zam-all")
    with tarfile.open(ZAM_TAR) as tar:
        tar.extractall(src, filter="data")
    return import_set([src], tmp_path_factory.mktemp("zam-all-set") / "set", n_train=380, seed=0)
