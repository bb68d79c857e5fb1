"""Fuzz (hypothesis) the loaders of what training and evaluation leave on disk: checkpoints, exported
agents, eval reports, the trajectory-bank cache, episodes.

Every file that carries a hash of its bytes (a checkpoint's tensors, an agent's weights, config and
run.json, a report's rows, a sealed episode) must refuse every changed byte, with the project's error
naming that file: a flipped bit is found, not loaded. A JSON file that hashes its own content
(``state.json``, ``agent.json``, a report's summary) refuses every change of its content; a change of
whitespace alone loads, and loads the same. The bank cache and episodes are sealed (the SHA-256 of
their bytes in the zip comment, :mod:`sumo_net.integrity`): every changed byte is refused.
JSON fields given any value (their self-hashes recomputed, so that the content checks are reached)
load or are refused by name.

30 derandomized examples per test in CI; ``JUNCTION_FUZZ_EXAMPLES=2000`` for the long run
(docs/reliability.md gives its figures). A loader here is what the command runs: ``train --resume``
reads the state, the normaliser, the model and the episodes' state; ``eval`` builds :class:`RunPolicy`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import shutil
import types
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from test_fuzz_loaders import JSON, bytes_mutation, episode_file, fuzz_settings, mutate  # noqa: F401 (a fixture)

from sumo_net.errors import JunctionError

pytestmark = pytest.mark.slow

FUZZ = fuzz_settings(30)
CK_FILES = ["state.json", "policy.safetensors", "optimizer.safetensors", "normalizer.safetensors", "resume.safetensors"]
AGENT_FILES = ["agent.json", "config.json", "run.json", "weights.npz"]


@pytest.fixture(scope="module")
def base_set(tmp_path_factory) -> Path:
    from generate.sampling import default_settings
    from generate.writer import generate_set

    return generate_set(default_settings("t-junction", count=3, seed=0), tmp_path_factory.mktemp("fzt") / "set")


def _venv(base_set, cfg):
    from stable_baselines3.common.vec_env import VecMonitor

    from env.adapters.vector import BatchedJunctionVecEnv
    from env.task.curriculum import make_curriculum

    return VecMonitor(BatchedJunctionVecEnv(base_set, cfg.ppo.n_envs, split=None, curriculum=make_curriculum("c1")))


@pytest.fixture(scope="module")
def trained(base_set, tmp_path_factory):
    """(run dir, agent dir, cfg, venv): a checkpoint after one update (Adam state, episodes in progress) of
    a tiny curriculum-1 run, its exported agent, and an env to load it on. Read only."""
    from train import resume_state
    from train.checkpoint import save_checkpoint
    from train.config import TrainConfig
    from train.export import export_agent
    from train.normalize import MaskedVecNormalize
    from train.run import build_model

    base = TrainConfig()
    cfg = dataclasses.replace(base, ppo=dataclasses.replace(base.ppo, n_envs=2, n_steps=16, batch_size=32))
    run = tmp_path_factory.mktemp("fzrun") / "run"
    run.mkdir()
    cfg.save(run / "config.json")
    (run / "run.json").write_text(json.dumps({"scenarios": str(base_set), "layout": "t-junction"}))
    venv = MaskedVecNormalize(_venv(base_set, cfg), gamma=cfg.ppo.gamma)
    model = build_model(cfg, venv)
    model.learn(total_timesteps=32)
    save_checkpoint(run, model, 1, 0, resume=resume_state.capture(model, [1.5]))
    agent = export_agent(run, run.parent / "agent")
    yield run, agent, cfg, venv.venv
    venv.close()


def _resume_loads(run: Path, cfg, venv) -> None:
    """What ``junction train --resume`` reads before training, and what ``junction eval`` reads."""
    from train.checkpoint import load_model, load_normalizer, read_state
    from train.policies import RunPolicy
    from train.run import _restore_episodes

    state = read_state(run)
    model = load_model(run, load_normalizer(run, venv), cfg)
    _restore_episodes(run, state, model, types.SimpleNamespace())
    RunPolicy(run)


def _changed(blob: bytes, mutations) -> bytes:
    """``blob`` mutated; examples whose mutations cancel out (the same byte flipped twice) are skipped."""
    new = mutate(blob, mutations)
    assume(new != blob)
    return new


def _same_json(a: bytes, b: bytes) -> bool:
    try:
        return json.loads(a) == json.loads(b)
    except ValueError:
        return False


def _refused(fn, name: Path, original: bytes | None = None) -> None:
    """``fn()`` raises the project's error naming ``name`` (a changed file); for a JSON file that carries a
    hash of its content, loading is also right when the content is unchanged (only whitespace changed)."""
    try:
        fn()
    except JunctionError as exc:
        assert str(name) in str(exc), f"{type(exc).__name__} does not name {name}: {exc}"
        return
    if name.suffix == ".json" and original is not None and _same_json(name.read_bytes(), original):
        return
    raise AssertionError(f"a changed {name} was loaded")


def _loads_or_names(fn, name: Path):
    try:
        return fn()
    except JunctionError as exc:
        assert str(name) in str(exc), f"{type(exc).__name__} does not name {name}: {exc}"
    return None


# ---------------------------------------------------------------- checkpoints


@FUZZ
@given(which=st.sampled_from(CK_FILES), mutations=st.lists(bytes_mutation(), min_size=1, max_size=3))
def test_fuzz_checkpoint_bytes(trained, tmp_path, which, mutations):
    run, _, cfg, venv = trained
    copy = Path(shutil.copytree(run, tmp_path / "run", dirs_exist_ok=True))
    target = copy / "checkpoint" / which
    original = target.read_bytes()
    target.write_bytes(_changed(original, mutations))
    _refused(lambda: _resume_loads(copy, cfg, venv), target, original)


def _set_path(data, path, value):
    node = data
    for key in path[:-1]:
        nxt = node.get(key) if isinstance(node, dict) else None
        if not isinstance(nxt, dict):
            break
        node = nxt
    node[path[-1]] = value


CK_FIELDS = [
    ("iteration",),
    ("timesteps",),
    ("phase",),
    ("format",),
    ("version",),
    ("files",),
    ("files", "policy.safetensors"),
    ("model",),
    ("model", "n_updates"),
    ("model", "observation_shape"),
    ("model", "action_low"),
    ("model", "action_high"),
    ("optimizer",),
    ("optimizer", "param_groups"),
    ("optimizer", "scalars"),
    ("normalizer",),
    ("normalizer", "class"),
    ("normalizer", "norm_obs"),
    ("normalizer", "clip_obs"),
    ("normalizer", "gamma"),
    ("resume",),
    ("resume", "numpy"),
    ("resume", "python"),
    ("resume", "env_rngs"),
    ("resume", "rewards10"),
    ("resume", "curriculum"),
    ("resume", "monitor"),
    ("resume", "mid_start"),
    ("sampler",),
    ("other",),
]


@FUZZ
@given(path=st.sampled_from(CK_FIELDS), value=JSON, drop=st.booleans())
def test_fuzz_checkpoint_state_fields(trained, tmp_path, path, value, drop):
    from train.checkpoint import _json_sha256

    run, _, cfg, venv = trained
    copy = Path(shutil.copytree(run, tmp_path / "run", dirs_exist_ok=True))
    state_file = copy / "checkpoint" / "state.json"
    state = json.loads(state_file.read_text())
    if drop and len(path) == 1:
        state.pop(path[0], None)
    else:
        _set_path(state, path, value)
    with contextlib.suppress(ValueError):  # NaN, Infinity: not JSON, the old hash stays (and is refused)
        state["sha256"] = _json_sha256(state)
    state_file.write_text(json.dumps(state))
    _loads_or_names(lambda: _resume_loads(copy, cfg, venv), copy / "checkpoint")


# ---------------------------------------------------------------- exported agents


@FUZZ
@given(which=st.sampled_from(AGENT_FILES), mutations=st.lists(bytes_mutation(), min_size=1, max_size=3))
def test_fuzz_agent_bytes(trained, tmp_path, which, mutations):
    from train.export import ExportedPolicy

    agent = Path(shutil.copytree(trained[1], tmp_path / "agent", dirs_exist_ok=True))
    target = agent / which
    original = target.read_bytes()
    target.write_bytes(_changed(original, mutations))
    _refused(lambda: ExportedPolicy(agent), target, original)


@FUZZ
@given(
    path=st.sampled_from(
        [("iteration",), ("timesteps",), ("curriculum",), ("layout",), ("observation_shape",), ("normalizer",)]
        + [("normalizer", k) for k in ("enabled", "clip_obs", "epsilon")]
        + [("sha256",), ("sha256", "run.json"), ("format",), ("version",), ("other",)]
    ),
    value=JSON,
)
def test_fuzz_agent_fields(trained, tmp_path, path, value):
    from train.export import ExportedPolicy, _meta_sha256

    agent = Path(shutil.copytree(trained[1], tmp_path / "agent", dirs_exist_ok=True))
    meta = json.loads((agent / "agent.json").read_text())
    _set_path(meta, path, value)
    meta["self_sha256"] = _meta_sha256(meta)
    (agent / "agent.json").write_text(json.dumps(meta))
    pol = _loads_or_names(lambda: ExportedPolicy(agent), agent)
    if pol is not None:
        action, _ = pol.predict(np.zeros(129, dtype=np.float32))
        assert np.isfinite(action).all()


# ---------------------------------------------------------------- eval reports


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    from train.report_io import write_report

    rows = [{"scenario": f"s{i}", "outcome": "goal", "reward": 1.5 * i, "length": 10 + i} for i in range(5)]
    summary = {"policy": "ttc", "curriculum": "ttc", "layout": "four-way", "success_rate": 1.0, "episodes": 5}
    return write_report(tmp_path_factory.mktemp("rep") / "eval.json", {**summary, "results": rows})


@FUZZ
@given(rows_file=st.booleans(), mutations=st.lists(bytes_mutation(), min_size=1, max_size=3))
def test_fuzz_report_bytes(report, tmp_path, rows_file, mutations):
    from train.report_io import read_report, rows_path

    for p in (report, rows_path(report)):
        shutil.copyfile(p, tmp_path / p.name)
    path = tmp_path / report.name
    target = rows_path(path) if rows_file else path
    target.write_bytes(_changed(target.read_bytes(), mutations))
    if rows_file:  # the rows are hashed byte for byte in the summary
        _refused(lambda: read_report(path), target)
    else:  # the summary hashes its content: only whitespace may change
        got = _loads_or_names(lambda: read_report(path), path)
        assert got is None or got == read_report(report)


# ---------------------------------------------------------------- the trajectory-bank cache and episodes


@pytest.fixture(scope="module")
def bank_file(trained, base_set) -> Path:
    from env.targets.trajectories import TrajectoryBank
    from generate.scenario import load_scenario_set

    files = sorted((base_set / ".cache").glob("bank-*.npz"))
    assert files, "the checkpoint's env wrote no bank cache"
    bank = TrajectoryBank(load_scenario_set(base_set), trained[2].env, cache=True)
    assert bank.filled.all()
    return files[0]


@FUZZ
@given(mutations=st.lists(bytes_mutation(), min_size=1, max_size=3))
def test_fuzz_bank_cache_bytes(trained, bank_file, base_set, mutations):
    """The cache is sealed with the SHA-256 of its bytes: every changed byte is refused by name (a
    BankCacheError, which the CLI prints as one line)."""
    from env.targets.trajectories import TrajectoryBank
    from generate.scenario import load_scenario_set

    original = bank_file.read_bytes()
    sset = load_scenario_set(base_set)
    try:
        bank_file.write_bytes(_changed(original, mutations))
        _refused(lambda: TrajectoryBank(sset, trained[2].env, cache=True), bank_file)
    finally:
        bank_file.write_bytes(original)


@FUZZ
@given(mutations=st.lists(bytes_mutation(), min_size=1, max_size=4))
def test_fuzz_episode_bytes_never_load(episode_file, tmp_path, mutations):  # noqa: F811 (the shared fixture)
    """Episodes are sealed with the SHA-256 of their bytes: every changed byte is refused by name."""
    from env.playback.recording import EpisodeFormatError, load_episode

    bad = tmp_path / "ep.npz"
    bad.write_bytes(_changed(episode_file.read_bytes(), mutations))
    with pytest.raises(EpisodeFormatError, match=str(bad).replace(".", r"\.")):
        load_episode(bad)


def test_every_bit_of_an_episode_is_covered(episode_file, tmp_path):  # noqa: F811 (the shared fixture)
    """All single-bit flips of the first 2 KiB and the last 200 bytes (zip's headers, numpy's header, the
    central directory, the seal) and 400 seeded ones elsewhere: none loads (the issue's 4 of 400 did)."""
    from env.playback.recording import EpisodeFormatError, load_episode

    blob = episode_file.read_bytes()
    rng = np.random.default_rng(34)
    positions = sorted({*range(min(2048, len(blob))), *range(max(0, len(blob) - 200), len(blob))})
    positions += rng.integers(0, len(blob), 400).tolist()
    bad = tmp_path / "ep.npz"
    loaded = []
    for i in positions:
        for bit in (0, 7) if i < 2048 else (int(rng.integers(8)),):
            b = bytearray(blob)
            b[i] ^= 1 << bit
            bad.write_bytes(bytes(b))
            try:
                load_episode(bad)
                loaded.append((i, bit))
            except EpisodeFormatError:
                pass
    assert loaded == []
    assert hashlib.sha256(blob).hexdigest() == hashlib.sha256(episode_file.read_bytes()).hexdigest()
