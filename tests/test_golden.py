"""Behaviour pinned by ``tests/golden/golden.npz`` (real SUMO): the stored actions, replayed
through the live env and the batched vector env, give the stored steps.

Float32 rewards, outcome codes, terminated/truncated/done flags, scenario ids and the vector
env's observations must be equal exactly; float64 ego states to 1e-12 [m, rad, m/s], reward
terms to 1e-9 and the live env's observations to 1e-9 absolute. The tolerances date from when
the one-env path was a Python-float copy of the batched one; since issue 13 one compiled
implementation (env/physics/kernels.py) serves every E, and it sums the KS1 step in another order than
the old numpy matrix products (ego states differ by at most about 7e-15). The "live" cases run
``JunctionEnv(targets="live")`` (libsumo every step); the vector cases read the trajectory bank.
``tests/golden/README.md`` says when regenerating is legitimate.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

_HERE = Path(__file__).with_name("golden")
_spec = importlib.util.spec_from_file_location("make_golden", _HERE / "make_golden.py")
mg = sys.modules.setdefault("make_golden", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(mg)

#: Fields compared with an absolute tolerance [the field's unit], by run kind; all others exactly.
TOLERANCE = {
    "live.": {"ego": 1e-12, "first_ego": 1e-12, "terms": 1e-9, "obs": 1e-9, "first_obs": 1e-9},
    "vec.": {"ego": 1e-12, "first_ego": 1e-12, "terms": 1e-9},
    "set_hash.": {},
}


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(mg.GOLDEN, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def golden_sets(tmp_path_factory: pytest.TempPathFactory, sumo_cache: Path) -> dict[str, Path]:
    return mg.make_sets(tmp_path_factory.mktemp("golden-sets"))


def _compare(golden: dict, got: dict, prefix: str) -> None:
    want = sorted(k for k in golden if k.startswith(prefix))
    assert want, f"{mg.GOLDEN} holds no {prefix}* arrays"
    assert sorted(k for k in got if k.startswith(prefix)) == want
    for key in want:
        a, b = golden[key], got[key]
        field = key.rsplit(".", 1)[1]
        assert a.shape == b.shape, f"{key}: shape {b.shape}, golden {a.shape} (an episode ended at another step)"
        assert a.dtype == b.dtype, f"{key}: dtype {b.dtype}, golden {a.dtype}"
        tol = TOLERANCE[prefix].get(field)
        if tol is not None:
            bad = np.abs(a.astype(np.float64) - b.astype(np.float64)) > tol
        else:
            bad = a != b
        if bad.any():
            where = np.argwhere(bad)[0]
            pytest.fail(
                f"{key}: first differs at index {tuple(where.tolist())}: got {b[tuple(where)]!r}, "
                f"golden {a[tuple(where)]!r} ({int(bad.sum())} value(s) differ)"
            )


def test_golden_scenario_sets_regenerate(golden, golden_sets):
    """The sets are regenerated from their seed, not stored: a changed generator fails here first."""
    _compare(golden, mg.set_hashes(golden_sets), "set_hash.")


def test_golden_live_env(golden, golden_sets):
    _compare(golden, mg.run_live(golden_sets, golden), "live.")


def test_golden_batched_vec_env(golden, golden_sets):
    _compare(golden, mg.run_vec(golden_sets, golden), "vec.")


def test_golden_covers_every_outcome(golden):
    """The recorded scripts end episodes in every outcome, both envs (else the file pins too little)."""
    from env.task.termination import OUTCOMES

    for kind in ("live.", "vec."):
        codes = np.concatenate([golden[k].ravel() for k in golden if k.startswith(kind) and k.endswith(".code")])
        assert sorted({OUTCOMES[c] for c in codes.tolist()}) == sorted(OUTCOMES), kind
