"""Fuzz (hypothesis) every file loader and the env's step/reset inputs.

Each input either loads or raises the project's own error naming the file: ScenarioError
(scenario sets, routes files), EpisodeFormatError (episodes), PlotInputError (eval reports given
to ``junction plot``), ValueError naming the file (``config.json``). Never another exception
type, never a hang. Derandomized and bounded (60 examples per test; ``JUNCTION_FUZZ_EXAMPLES=2000``
for the long run, docs/reliability.md).
The env is fuzzed against one real env (libsumo): a bad action raises ValueError and leaves
the episode usable.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from env.playback.recording import EpisodeFormatError, load_episode
from generate.sampling import default_settings
from generate.scenario import MANIFEST, ScenarioError, load_scenario_set
from generate.writer import generate_set
from train.plot import PlotInputError, load_report

pytestmark = pytest.mark.slow  # hundreds of derandomized examples per loader


def fuzz_settings(default_examples: int):
    """The fuzz suites' hypothesis settings: derandomized, ``JUNCTION_FUZZ_EXAMPLES`` examples per test
    (default ``default_examples``; 2000 for the long run in docs/reliability.md)."""
    return settings(
        max_examples=int(os.environ.get("JUNCTION_FUZZ_EXAMPLES", str(default_examples))),
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )


FUZZ = fuzz_settings(60)

JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**12), 10**12) | st.floats(allow_nan=False) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


def bytes_mutation():
    """(kind, position fraction, byte): truncate at, flip, or insert at a point of a file."""
    return st.tuples(st.sampled_from(["truncate", "flip", "insert"]), st.floats(0, 1), st.integers(0, 255))


def mutate(blob: bytes, mutations) -> bytes:
    b = bytearray(blob)
    for kind, where, value in mutations:
        i = min(int(where * len(b)), max(len(b) - 1, 0))
        if kind == "truncate":
            del b[i:]
        elif kind == "flip" and b:
            b[i] ^= value or 1
        else:
            b[i:i] = bytes([value])
    return bytes(b)


@pytest.fixture(scope="module")
def base_set(tmp_path_factory) -> Path:
    return generate_set(default_settings("t-junction", count=3, seed=0), tmp_path_factory.mktemp("fz") / "set")


@pytest.fixture
def work_set(base_set, tmp_path) -> Path:
    return Path(shutil.copytree(base_set, tmp_path / "set"))


def expect_loads_or_names(fn, error: type[Exception], name: str):
    """``fn()`` loads, or raises exactly ``error`` (a subclass is fine) with ``name`` in the message."""
    try:
        return fn()
    except error as exc:
        assert name in str(exc), f"{type(exc).__name__} does not name {name}: {exc}"
    return None


# ---------------------------------------------------------------- scenario sets and routes files


def _paths(root: Path) -> list[Path]:
    return [root / MANIFEST, root / "net.net.xml", *sorted((root / "routes").iterdir())]


@FUZZ
@given(which=st.integers(0, 4), mutations=st.lists(bytes_mutation(), min_size=1, max_size=3))
def test_fuzz_scenario_set_bytes(work_set, base_set, which, mutations):
    files = _paths(work_set)
    target = files[which % len(files)]
    original = target.read_bytes()
    try:
        target.write_bytes(mutate(original, mutations))
        expect_loads_or_names(lambda: load_scenario_set(work_set), ScenarioError, str(work_set))
    finally:
        target.write_bytes(original)


@FUZZ
@given(
    path=st.lists(
        st.sampled_from(
            [
                "scenarios",
                0,
                1,
                "ego",
                "goal",
                "lane",
                "s",
                "split",
                "routes",
                "layout",
                "id",
                "version",
                "net",
                "speed",
                "s_min",
                "heading_tolerance",
                "arms",
            ]
        ),
        min_size=1,
        max_size=4,
    ),
    value=JSON,
)
def test_fuzz_manifest_fields(work_set, path, value):
    mpath = work_set / MANIFEST
    original = mpath.read_text()
    data = json.loads(original)
    node = data
    for key in path[:-1]:  # walk as far as the path exists, then replace the value there
        nxt = (
            node[key]
            if isinstance(node, dict) and key in node
            else (node[key] if isinstance(node, list) and isinstance(key, int) and key < len(node) else None)
        )
        if not isinstance(nxt, dict | list):
            break
        node = nxt
    if isinstance(node, dict):
        node[path[-1] if isinstance(path[-1], str) else str(path[-1])] = value
    elif isinstance(node, list) and node:
        node[path[-1] % len(node) if isinstance(path[-1], int) else 0] = value
    try:
        mpath.write_text(json.dumps(data))
        expect_loads_or_names(lambda: load_scenario_set(work_set), ScenarioError, str(work_set))
    finally:
        mpath.write_text(original)


@FUZZ
@given(
    tag=st.sampled_from(["vType", "route", "vehicle"]),
    attr=st.sampled_from(
        [
            "id",
            "type",
            "route",
            "edges",
            "depart",
            "departLane",
            "departPos",
            "departSpeed",
            "length",
            "width",
            "accel",
            "sigma",
            "maxSpeed",
        ]
    ),
    value=st.text(max_size=10) | st.sampled_from(["nan", "-1", "1e309", "0", "t0.1", ""]),
    drop=st.booleans(),
)
def test_fuzz_routes_attributes(work_set, tag, attr, value, drop):
    from lxml import etree

    path = sorted((work_set / "routes").iterdir())[0]
    original = path.read_bytes()
    tree = etree.parse(str(path))
    for el in tree.getroot().iter(tag):
        if drop:
            el.attrib.pop(attr, None)
        else:
            el.set(attr, "".join(c for c in value if c.isprintable()))
        break
    try:
        tree.write(str(path))
        expect_loads_or_names(lambda: load_scenario_set(work_set), ScenarioError, str(work_set))
    finally:
        path.write_bytes(original)


# ---------------------------------------------------------------- episode files


@pytest.fixture(scope="module")
def episode_file(base_set, tmp_path_factory) -> Path:
    from env.adapters.junction_env import JunctionEnv
    from env.playback.recording import EpisodeRecorder

    env = EpisodeRecorder(JunctionEnv(base_set, split=None), tmp_path_factory.mktemp("ep"))
    try:
        env.reset(seed=0)
        for _ in range(4):
            env.step(np.zeros(2, dtype=np.float32))
    finally:
        env.close()
    return env.last_path


@FUZZ
@given(mutations=st.lists(bytes_mutation(), min_size=1, max_size=4))
def test_fuzz_episode_bytes(episode_file, tmp_path, mutations):
    bad = tmp_path / "ep.npz"
    bad.write_bytes(mutate(episode_file.read_bytes(), mutations))
    expect_loads_or_names(lambda: load_episode(bad), EpisodeFormatError, str(bad))


@FUZZ
@given(
    key=st.sampled_from(
        [
            "format",
            "version",
            "scenario",
            "scenarios_dir",
            "scenario_set_hash",
            "step_length",
            "lookahead",
            "steps",
            "outcome",
            "total_reward",
            "ego",
            "reward_terms",
            "path_resolution",
        ]
    ),
    value=JSON,
    drop=st.booleans(),
)
def test_fuzz_episode_header(episode_file, tmp_path, key, value, drop):
    with np.load(episode_file) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(str(arrays.pop("header")[()]))
    if drop:
        header.pop(key, None)
    else:
        header[key] = value
    bad = tmp_path / "hdr.npz"
    np.savez_compressed(bad, header=np.array(json.dumps(header)), **arrays)
    expect_loads_or_names(lambda: load_episode(bad), EpisodeFormatError, str(bad))


# ---------------------------------------------------------------- eval reports and config.json


@FUZZ
@given(value=JSON, base=st.booleans())
def test_fuzz_eval_reports(tmp_path, value, base):
    report = {"policy": "ttc", "curriculum": "ttc", "layout": "four-way", "success_rate": 0.5, "episodes": 4}
    if base and isinstance(value, dict):
        report.update(value)
        value = report
    path = tmp_path / "rep.json"
    path.write_text(json.dumps(value))
    rep = expect_loads_or_names(lambda: load_report(path), PlotInputError, str(path))
    if rep is not None:
        assert 0 <= rep["success_rate"] <= 1 and isinstance(rep["layout"], str) and isinstance(rep["complete"], bool)


@FUZZ
@given(blob=st.binary(max_size=40))
def test_fuzz_eval_report_bytes(tmp_path, blob):
    path = tmp_path / "rep.json"
    path.write_bytes(blob)
    expect_loads_or_names(lambda: load_report(path), PlotInputError, str(path))


@settings(FUZZ)
@given(value=JSON, key=st.sampled_from(["ppo", "env", "c2", "iterations", "seed", "c1_phase_shares", "curriculum"]))
def test_fuzz_config_json(tmp_path, value, key):
    from train.config import TrainConfig

    path = tmp_path / "config.json"
    path.write_text(json.dumps({key: value}) if key != "curriculum" else json.dumps(value))
    expect_loads_or_names(lambda: TrainConfig.load(path), ValueError, str(path))


# ---------------------------------------------------------------- the env's step and reset inputs

DTYPES = st.sampled_from(
    [np.float16, np.float32, np.float64, np.int8, np.int64, np.uint8, np.bool_, np.complex64, np.str_, object]
)


@st.composite
def actions(draw):
    shape = tuple(draw(st.lists(st.integers(0, 3), max_size=3)))
    if draw(st.booleans()):
        shape = (2,)  # the right shape half of the time, so that values and dtypes are reached
    dtype = draw(DTYPES)
    n = int(np.prod(shape))
    values = draw(
        st.lists(
            st.floats(allow_nan=True, allow_infinity=True, width=32) | st.integers(-300, 300), min_size=n, max_size=n
        )
    )
    arr = np.array(values, dtype=object).reshape(shape)
    try:
        with np.errstate(all="ignore"):
            return arr.astype(dtype)
    except (ValueError, OverflowError, TypeError):
        return arr


@pytest.fixture(scope="module")
def one_env(base_set):
    from env.adapters.junction_env import JunctionEnv

    env = JunctionEnv(base_set, split=None)
    yield env
    env.close()


@FUZZ
@given(action=actions(), as_list=st.booleans())
def test_fuzz_env_step(one_env, action, as_list):
    env = one_env
    if env._done:
        env.reset(seed=0)
    given_action = action.tolist() if as_list and action.dtype != object else action
    arr = np.asarray(given_action)
    valid = arr.shape == (2,) and arr.dtype.kind in "fiu" and np.isfinite(arr.astype(np.float64)).all()
    try:
        obs, reward, *_ = env.step(given_action)
    except ValueError as exc:
        assert not valid, f"a valid action was refused: {exc}"
        assert "action" in str(exc)
        return
    assert valid, f"accepted {given_action!r}"
    assert obs.shape == env.observation_space.shape and np.isfinite(obs).all() and np.isfinite(reward)


@FUZZ
@given(
    seed=st.none() | st.integers(-5, 2**40) | st.booleans() | st.floats(),
    options=st.none()
    | st.just([])
    | st.dictionaries(
        st.sampled_from(["scenario", "any_split", "other"]),
        st.text(max_size=8) | st.integers() | st.sampled_from(["tj-00000", "tj-00001", "tj-00002"]),
        max_size=2,
    ),
)
def test_fuzz_env_reset(one_env, seed, options):
    try:
        obs, info = one_env.reset(seed=seed, options=options)
    except ValueError as exc:  # ScenarioError is a ValueError too
        assert any(w in str(exc) for w in ("seed", "options", "scenario")), exc
        return
    assert obs.shape == one_env.observation_space.shape and info["scenario"] == one_env.scenario.id


@FUZZ
@given(
    csv_blob=st.binary(max_size=60)
    | st.sampled_from(
        [
            b"timesteps,mean_reward_10,success_rate\n1,nan,0.5\n",
            b"timesteps,mean_reward_10\n1,2\n",
            b"timesteps,mean_reward_10,success_rate,phase\nx,1,1,0\n",
            b"\xff\xfe",
            b"a\0b\n",
        ]
    ),
    cfg=JSON | st.just({"curriculum": "c1", "seed": 0}),
)
def test_fuzz_run_dirs_given_to_plot(tmp_path, csv_blob, cfg):
    from train.plot import read_progress

    (tmp_path / "progress.csv").write_bytes(csv_blob)
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    expect_loads_or_names(lambda: read_progress(tmp_path), PlotInputError, str(tmp_path))
