"""Loading a checkpoint back (``train.checkpoint``): the optimiser's moments and step, the normaliser's
statistics and settings (plain and masked), the resume arrays, every refusal naming its file, and the
refusal of a release-0.3 checkpoint (pickles) without ``allow_pickle``. Tiny models, no training: issue 36's
mutation run, each assertion a value a mutant changes."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle
import re

import numpy as np
import pytest
import torch
from run_helpers import _BoxEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from train.checkpoint import (
    ALLOW_PICKLE_HELP,
    CheckpointError,
    checkpoint_dir,
    load_model,
    load_normalizer,
    read_normalizer_arrays,
    read_resume,
    read_state,
    save_checkpoint,
)
from train.config import TrainConfig
from train.normalize import MaskedRunningMeanStd, MaskedVecNormalize
from train.run import build_model


def _cfg(seed=0) -> TrainConfig:
    base = TrainConfig()
    ppo = dataclasses.replace(base.ppo, n_envs=1, n_steps=8, hidden_layers=1, hidden_units=4)
    return dataclasses.replace(base, seed=seed, ppo=ppo)


def _venv(masked=False, **kwargs):
    cls = MaskedVecNormalize if masked else VecNormalize
    return cls(DummyVecEnv([_BoxEnv]), **kwargs)


def _stepped_run(tmp_path, masked=False, resume=None, **norm):
    """A run whose optimiser took one Adam step and whose normaliser holds distinct statistics."""
    cfg = _cfg()
    venv = _venv(masked, **norm)
    model = build_model(cfg, venv)
    loss = sum(p.sum() for p in model.policy.parameters())
    loss.backward()
    model.policy.optimizer.step()
    model._n_updates, model.num_timesteps = 7, 64
    if venv.norm_obs:
        venv.obs_rms.mean[:] = np.arange(129) / 10
        venv.obs_rms.var[:] = 2.5
        venv.obs_rms.count = np.full(129, 3.0) if masked else 5.0
    venv.ret_rms.mean, venv.ret_rms.var, venv.ret_rms.count = 0.5, 4.0, 9.0
    venv.returns[:] = 1.25
    run = tmp_path / "run"
    run.mkdir()
    cfg.save(run / "config.json")
    save_checkpoint(run, model, iteration=3, phase=1, resume=resume)
    return run, model, venv


def _resign(run, **changes):
    """Change ``state.json`` and recompute its own SHA-256 (keys sorted, as the writer does)."""
    path = checkpoint_dir(run) / "state.json"
    state = {k: v for k, v in {**json.loads(path.read_text()), **changes}.items() if k != "sha256"}
    state["sha256"] = hashlib.sha256(json.dumps(state, sort_keys=True).encode()).hexdigest()
    path.write_text(json.dumps(state))
    return path


def test_load_model_restores_the_optimiser_updates_and_timesteps(tmp_path):
    run, model, _ = _stepped_run(tmp_path)
    loaded = load_model(run, _venv())
    assert (loaded._n_updates, loaded.num_timesteps) == (7, 64)
    want, got = model.policy.optimizer.state_dict(), loaded.policy.optimizer.state_dict()
    assert got["param_groups"] == want["param_groups"] and set(got["state"]) == set(want["state"])
    for pid, st in want["state"].items():
        assert set(got["state"][pid]) == set(st)
        for key, value in st.items():
            # a 0-d value (Adam's step) comes back of shape (1,): np.ascontiguousarray in _save_tensors gives
            # every array at least one dimension (docs/reliability.md); the values are the same
            value = torch.as_tensor(value)
            assert torch.equal(torch.as_tensor(got["state"][pid][key]).reshape(value.shape), value), (pid, key)
    for a, b in zip(model.policy.parameters(), loaded.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    assert isinstance(got["param_groups"][0]["betas"], tuple)
    assert load_model(run, _venv(), _cfg())._n_updates == 7  # the config given, not read


def test_an_optimiser_file_that_does_not_fit_is_named(tmp_path):
    run, _, _ = _stepped_run(tmp_path)
    state = read_state(run)
    scalars = state["optimizer"]["scalars"]
    _resign(run, optimizer={**state["optimizer"], "scalars": {"x": 1, **scalars}})
    path = checkpoint_dir(run) / "optimizer.safetensors"
    with pytest.raises(
        CheckpointError, match=f"^{re.escape(str(path))}: does not fit the run's optimiser \\(ValueError"
    ):
        load_model(run, _venv())


@pytest.mark.parametrize("masked", [False, True])
def test_load_normalizer_restores_statistics_settings_and_returns(tmp_path, masked):
    norm = {"clip_obs": 5.0, "clip_reward": 3.0, "gamma": 0.9, "epsilon": 1e-6}
    run, _, venv = _stepped_run(tmp_path, masked=masked, **norm)
    got = load_normalizer(run, DummyVecEnv([_BoxEnv]))
    assert type(got) is (MaskedVecNormalize if masked else VecNormalize)
    assert isinstance(got.obs_rms, MaskedRunningMeanStd) is masked
    assert (got.norm_obs, got.norm_reward) == (True, True)
    assert (got.clip_obs, got.clip_reward, got.gamma, got.epsilon) == (5.0, 3.0, 0.9, 1e-6)
    assert np.array_equal(got.obs_rms.mean, np.arange(129) / 10) and np.array_equal(got.obs_rms.var, np.full(129, 2.5))
    assert np.array_equal(got.obs_rms.count, np.full(129, 3.0) if masked else [5.0])  # 0-d saved as (1,)
    assert (got.ret_rms.mean, got.ret_rms.var, got.ret_rms.count) == (0.5, 4.0, 9.0)
    assert np.array_equal(got.saved_returns, [1.25]) and got.saved_returns is not got.returns
    venv.obs_rms.mean[:] = 0  # copies, not the arrays read
    got.obs_rms.mean[0] = 7.0
    assert load_normalizer(run, DummyVecEnv([_BoxEnv])).obs_rms.mean[0] == 0.0


def test_a_normaliser_without_observation_statistics(tmp_path):
    run, _, _ = _stepped_run(tmp_path, norm_obs=False)
    arrays, settings = read_normalizer_arrays(run)
    assert set(arrays) == {"returns", "ret_rms/mean", "ret_rms/var", "ret_rms/count"} and settings["norm_obs"] is False
    got = load_normalizer(run, DummyVecEnv([_BoxEnv]))
    assert got.norm_obs is False and got.ret_rms.var == 4.0


def _norm_path(run):
    return re.escape(str(checkpoint_dir(run) / "normalizer.safetensors"))


def test_normaliser_settings_and_shapes_that_are_refused(tmp_path):
    run, _, _ = _stepped_run(tmp_path)
    settings = read_state(run)["normalizer"]
    state = re.escape(str(checkpoint_dir(run) / "state.json"))
    settings_msg = f"^{state}: 'normalizer' must give its class, flags and settings \\(finite, > 0\\)$"
    for bad, message in [
        ({"class": "other"}, settings_msg),
        ({"class": "masked"}, f"^{_norm_path(run)}: obs_rms/count has shape \\(1,\\), expected \\(129,\\)$"),
        ({"clip_obs": True}, settings_msg),
        ({"clip_reward": "1"}, settings_msg),
        ({"gamma": None}, settings_msg),
        ({"epsilon": [1]}, settings_msg),
    ]:
        _resign(run, normalizer={**settings, **bad})
        with pytest.raises(CheckpointError, match=message):
            load_normalizer(run, DummyVecEnv([_BoxEnv]))
    _resign(run, normalizer="plain")
    with pytest.raises(CheckpointError, match=settings_msg):  # read_state checks the settings first
        read_normalizer_arrays(run)
    _resign(run, normalizer={**settings, "clip_obs": 2})  # a whole number is a number
    assert load_normalizer(run, DummyVecEnv([_BoxEnv])).clip_obs == 2


def test_normaliser_arrays_that_do_not_fit_the_env(tmp_path, monkeypatch):
    from safetensors.numpy import load_file, save_file

    run, _, _ = _stepped_run(tmp_path)
    path = checkpoint_dir(run) / "normalizer.safetensors"
    arrays = load_file(str(path))
    for changes, message in [
        ({"obs_rms/mean": np.zeros(3)}, "obs_rms has shape \\(3,\\), the env \\(129,\\)"),
        ({"obs_rms/var": np.zeros(3)}, "obs_rms has shape \\(129,\\), the env \\(129,\\)"),
        ({"ret_rms/var": np.zeros(2)}, "ret_rms must hold one mean, variance and count"),
        ({"ret_rms/mean": np.zeros(2)}, "ret_rms must hold one mean, variance and count"),
        ({"ret_rms/count": np.zeros(2)}, "ret_rms must hold one mean, variance and count"),
        ({"returns": np.zeros(2)}, "returns of \\(2,\\) envs, the run has \\(1,\\)"),
        ({"obs_rms/count": None}, "normaliser statistics missing or of an unknown kind"),
    ]:
        new = {k: v for k, v in {**arrays, **changes}.items() if v is not None}
        save_file(new, str(path))
        files = json.loads((checkpoint_dir(run) / "state.json").read_text())["files"]
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        _resign(run, files={**files, "normalizer.safetensors": digest})
        with pytest.raises(CheckpointError, match=f"^{_norm_path(run)}: {message}$"):
            load_normalizer(run, DummyVecEnv([_BoxEnv]))
    save_file({k: v for k, v in arrays.items() if not k.startswith("ret_rms/")}, str(path))
    _resign(run, files={**files, "normalizer.safetensors": hashlib.sha256(path.read_bytes()).hexdigest()})
    got = load_normalizer(run, DummyVecEnv([_BoxEnv]))  # no return statistics saved: SB3's own kept
    assert (got.ret_rms.mean, got.ret_rms.var) == (0.0, 1.0) and got.obs_rms.var[0] == 2.5


def test_a_run_without_a_normaliser(tmp_path):
    cfg = _cfg()
    model = build_model(cfg, DummyVecEnv([_BoxEnv]))
    run = tmp_path / "run"
    run.mkdir()
    save_checkpoint(run, model, iteration=1, phase=0)
    assert read_normalizer_arrays(run) is None
    state = re.escape(str(checkpoint_dir(run) / "state.json"))
    with pytest.raises(CheckpointError, match=f"^{state}: the run has no normaliser$"):
        load_normalizer(run, DummyVecEnv([_BoxEnv]))


def test_read_resume_gives_the_arrays_and_info_or_none(tmp_path):
    run, _, _ = _stepped_run(tmp_path, resume=({"rng": np.arange(3.0)}, {"episodes": [1, 2]}))
    state = read_state(run)
    arrays, info = read_resume(run, state)
    assert np.array_equal(arrays["rng"], [0.0, 1.0, 2.0]) and list(arrays) == ["rng"] and info == {"episodes": [1, 2]}
    assert read_resume(run, {k: v for k, v in state.items() if k != "resume"}) is None
    assert read_resume(run, {"iteration": 1}) is None  # release 0.3: none
    with pytest.raises(CheckpointError, match=f"^{re.escape(str(checkpoint_dir(run) / 'state.json'))}: 'resume' must"):
        read_resume(run, {**state, "resume": [1]})


def _legacy_run(tmp_path, normalizer: bytes | None):
    """A release-0.3 checkpoint: ``model.zip`` (not loaded here), ``vecnormalize.pkl``, state without format."""
    ck = tmp_path / "old" / "checkpoint"
    ck.mkdir(parents=True)
    (ck / "model.zip").write_bytes(b"zip")
    files = {"model.zip": hashlib.sha256(b"zip").hexdigest()}
    if normalizer is not None:
        (ck / "vecnormalize.pkl").write_bytes(normalizer)
        files["vecnormalize.pkl"] = hashlib.sha256(normalizer).hexdigest()
    (ck / "state.json").write_text(json.dumps({"iteration": 4, "timesteps": 40, "phase": 0, "files": files}))
    return tmp_path / "old", ck


def test_a_release_0_3_checkpoint_is_refused_without_allow_pickle(tmp_path):
    run, ck = _legacy_run(tmp_path, None)
    message = (
        f"{ck / 'model.zip'}: a checkpoint of release 0.3 or older, whose model.zip and vecnormalize.pkl are "
        "pickles (loading them runs any code they carry); pass --allow-pickle to load it if you trust it"
    )
    for load in (lambda: read_state(run), lambda: load_normalizer(run, None), lambda: load_model(run, None)):
        with pytest.raises(CheckpointError) as exc:
            load()
        assert str(exc.value) == message
    assert read_state(run, allow_pickle=True)["iteration"] == 4
    assert "UNPICKLES" in ALLOW_PICKLE_HELP and "release 0.3 or older" in ALLOW_PICKLE_HELP


def test_a_release_0_3_normaliser_is_unpickled_only_with_allow_pickle(tmp_path):
    venv = _venv()
    venv.obs_rms.mean[:] = 3.0
    data = pickle.dumps(venv.__getstate__() and venv)
    run, ck = _legacy_run(tmp_path, data)
    got = load_normalizer(run, DummyVecEnv([_BoxEnv]), allow_pickle=True)
    assert isinstance(got, VecNormalize) and got.obs_rms.mean[0] == 3.0 and got.venv.num_envs == 1
    run, ck = _legacy_run(tmp_path / "b", pickle.dumps({"not": "a normaliser"}))
    path = re.escape(str(ck / "vecnormalize.pkl"))
    with pytest.raises(CheckpointError, match=f"^{path}: truncated or corrupt normaliser \\(AttributeError: "):
        load_normalizer(run, None, allow_pickle=True)
    run, ck = _legacy_run(tmp_path / "c", None)
    with pytest.raises(CheckpointError, match=f"^{path.replace('/b/', '/c/')} is missing from the checkpoint$"):
        load_normalizer(run, None, allow_pickle=True)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"extra": 1}, "unknown key 'extra'"),
        ({"iteration": -1}, "'iteration' must be a whole number, got -1"),
        ({"files": {"model.zip": "0" * 64}}, "corrupt"),
        ({"files": {"other.bin": "0"}}, "unknown checkpoint file 'other.bin'"),
        ({"files": {"model.zip": 1}}, "'files' must be an object of SHA-256 hashes"),
    ],
)
def test_a_release_0_3_state_is_checked_too(tmp_path, changes, message):
    run, ck = _legacy_run(tmp_path, None)
    state = json.loads((ck / "state.json").read_text())
    (ck / "state.json").write_text(json.dumps({**state, **changes}))
    with pytest.raises(CheckpointError, match=re.escape(message)):
        read_state(run, allow_pickle=True)


def test_a_release_0_3_state_without_files_or_sampler_keys(tmp_path):
    run, ck = _legacy_run(tmp_path, None)
    (ck / "state.json").write_text(json.dumps({"iteration": 1, "timesteps": 0, "phase": -1, "sampler": {}}))
    assert read_state(run, allow_pickle=True)["phase"] == -1
    (ck / "model.zip").unlink()
    with pytest.raises(CheckpointError, match=f"^{re.escape(str(ck / 'model.zip'))} is missing from the checkpoint$"):
        read_state(run, allow_pickle=True)
