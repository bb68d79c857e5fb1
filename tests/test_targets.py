"""Target sources (:mod:`env.targets`) and the trajectory bank's disk cache (real SUMO).

The bank and live SUMO give the same windows bit for bit over whole episodes; the cache is
loaded instead of running SUMO, rebuilt for another key, and a corrupt file is an error that
names it.
"""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest

import env.targets.trajectories as trajectories
from env.targets import BankSource, LiveSource, make_source
from env.targets.trajectories import BankCacheError, TrajectoryBank, bank_key, cache_file, frames_needed
from env.task.config import EnvConfig
from generate.scenario import load_scenario_set, scenario_set_hash


@pytest.fixture
def set_copy(fourway_set, tmp_path):
    """A private copy of the four-way set without the bank cache that other tests may have written
    into the shared fixture set (the cache lives in the set's directory)."""
    out = tmp_path / "set"
    shutil.copytree(fourway_set, out, ignore=shutil.ignore_patterns(".cache"))
    return out


@pytest.mark.parametrize("set_name", ["fourway_set", "tjunction_set"])
def test_bank_and_live_sources_give_the_same_windows_over_whole_episodes(request, set_name, tmp_path, closing):
    src = request.getfixturevalue(set_name)
    sset = load_scenario_set(shutil.copytree(src, tmp_path / "set", ignore=shutil.ignore_patterns(".cache")))
    cfg = EnvConfig()
    rows = np.array([0, 7, 3, len(sset.scenarios) - 1])  # out of order: a bank row must not depend on the last
    bank = make_source("bank", sset, cfg)
    bank.prepare(rows)  # filled first: libsumo runs one simulation at a time, and the live one stays open
    live = closing(make_source("live", sset, cfg))
    assert isinstance(bank, BankSource) and isinstance(live, LiveSource)
    steps = frames_needed(cfg) - cfg.lookahead  # every step an episode can observe (the time-out is at 150)
    for i in rows.tolist():
        one = np.array([i])
        bank.start(one)
        live.start(one)
        np.testing.assert_array_equal(bank.sizes(one), live.sizes(one))
        seen_present = False
        for k in range(steps):
            b_states, b_present = bank.windows(one, np.array([k]))
            l_states, l_present = live.windows(one, np.array([k]))
            np.testing.assert_array_equal(b_states, l_states, err_msg=f"scenario {i} step {k}")
            np.testing.assert_array_equal(b_present, l_present, err_msg=f"scenario {i} step {k}")
            seen_present |= bool(l_present.any())
        assert seen_present
        _, beyond = bank.windows(one, np.array([steps]))  # past the stored frames: absent
        assert not beyond[0, -1].any()
    # the batched read: every row at its own step, one call
    st, pr = bank.windows(rows, np.array([0, 5, 50, 149]))
    for e, (i, k) in enumerate(zip(rows.tolist(), [0, 5, 50, 149], strict=True)):
        s1, p1 = bank.windows(np.array([i]), np.array([k]))
        np.testing.assert_array_equal(st[e], s1[0])
        np.testing.assert_array_equal(pr[e], p1[0])
    bank.close()


def test_live_source_steps_forwards_only(fourway_set, closing):
    sset = load_scenario_set(fourway_set)
    live = closing(LiveSource(sset, EnvConfig()))
    live.start(np.array([2]))
    live.windows(np.array([2]), np.array([1]))
    with pytest.raises(ValueError, match="live SUMO is at step 1 of scenario 2"):
        live.windows(np.array([2]), np.array([5]))
    with pytest.raises(ValueError, match="one episode at a time"):
        live.start(np.array([0, 1]))
    with pytest.raises(ValueError, match="targets must be 'bank' or 'live'"):
        make_source("recorded", sset, EnvConfig())


def test_second_construction_loads_the_cache_without_sumo(set_copy, monkeypatch):
    sset = load_scenario_set(set_copy)
    cfg = EnvConfig()
    first = TrajectoryBank(sset, cfg)
    assert not first.filled.any()
    assert first.fill(range(len(sset.scenarios))) == len(sset.scenarios)
    path = cache_file(set_copy, first.key)
    assert first.path == path and path.is_file() and path.parent.name == ".cache"
    assert path.name == f"bank-{path.stem.split('-')[1]}.npz" and len(path.stem.split("-")[1]) == 12

    def no_sumo(*args, **kwargs):
        raise AssertionError("SUMO was started although the cache holds every row")

    monkeypatch.setattr(trajectories, "SumoTraffic", no_sumo)
    second = TrajectoryBank(load_scenario_set(set_copy), cfg)
    assert second.filled.all()
    assert second.fill(range(len(sset.scenarios))) == 0
    np.testing.assert_array_equal(second.sizes, first.sizes)
    for i in range(len(sset.scenarios)):
        for a, b in zip(second.dense(i), first.dense(i), strict=True):
            np.testing.assert_array_equal(a, b)
    # the cache is not part of the set: its content hash is unchanged
    assert scenario_set_hash(set_copy) == first.key["scenario_set_hash"]


def test_lazy_rows_are_saved_at_close_and_merged(set_copy):
    sset = load_scenario_set(set_copy)
    cfg = EnvConfig()
    src = BankSource(sset, cfg, cache=True)
    src.start(np.array([4]))
    assert src.bank.filled.sum() == 1 and not src.bank.path.exists()  # one lazy row: not written yet
    src.close()
    other = TrajectoryBank(load_scenario_set(set_copy), cfg)  # another process, say
    assert other.filled.tolist() == [i == 4 for i in range(len(sset.scenarios))]
    other.fill([1])
    again = TrajectoryBank(load_scenario_set(set_copy), cfg)
    assert np.flatnonzero(again.filled).tolist() == [1, 4]
    fresh = TrajectoryBank(load_scenario_set(set_copy), cfg, cache=False)
    fresh.fill([4, 1])  # the other order: the rows stored elsewhere, the same values read back
    steps = np.arange(0, 400, 7)
    for row in (1, 4):
        rows = np.full(len(steps), row)
        for a, b in zip(again.windows(rows, steps), fresh.windows(rows, steps), strict=True):
            np.testing.assert_array_equal(a, b)


def test_the_bank_keeps_only_the_frames_and_states_of_present_targets(set_copy):
    sset = load_scenario_set(set_copy)
    cfg = EnvConfig()
    bank = TrajectoryBank(sset, cfg, cache=False)
    bank.fill(range(len(sset.scenarios)))
    present_states = 0
    for i in range(len(sset.scenarios)):
        states, present = bank.dense(i)
        assert states.shape == (frames_needed(cfg), cfg.max_targets, 4) and present.any()
        assert not states[~present].any()  # absent: zeros, as the dense bank held them
        last = int(np.flatnonzero(present.any(axis=1))[-1])
        assert bank._length[i] == last + 1  # cut at the last exit
        present_states += int(present.sum())
        # past the last exit every window is empty
        s, p = bank.windows(np.array([i]), np.array([last + 1]))
        assert not p.any() and not s.any()
    assert bank._n_values == present_states + 1  # only present states (and the one zero state)
    dense_bytes = len(sset.scenarios) * frames_needed(cfg) * cfg.max_targets * (4 * 8 + 1)
    assert bank.nbytes < dense_bytes / 5


def test_a_changed_config_key_rebuilds(set_copy, monkeypatch):
    sset = load_scenario_set(set_copy)
    base = TrajectoryBank(sset, EnvConfig())
    base.fill([0, 1])
    shorter = TrajectoryBank(sset, EnvConfig(time_out=5.0))
    assert shorter.path != base.path and not shorter.filled.any()
    assert shorter.fill([0]) == 1
    states, present = shorter.dense(0)
    assert len(states) == frames_needed(EnvConfig(time_out=5.0))
    # the same scenario, fewer frames: the frames it has are the long bank's
    long_states, long_present = base.dense(0)
    np.testing.assert_array_equal(states, long_states[: len(states)])
    np.testing.assert_array_equal(present, long_present[: len(states)])
    monkeypatch.setattr(trajectories, "sumo_version", lambda: "0.0-other")
    other_sumo = TrajectoryBank(sset, EnvConfig())
    assert other_sumo.path != base.path and not other_sumo.filled.any()
    assert bank_key("x", EnvConfig())["format"] == trajectories.FORMAT_VERSION


def test_a_corrupt_cache_file_is_an_error_naming_it(set_copy):
    sset = load_scenario_set(set_copy)
    bank = TrajectoryBank(sset, EnvConfig())
    bank.fill([0])
    bank.path.write_bytes(b"PK\x03\x04 not a zip file")
    with pytest.raises(BankCacheError, match=rf"{bank.path.name}: unreadable trajectory-bank cache .*delete it"):
        TrajectoryBank(sset, EnvConfig())
    bank.path.unlink()  # deleted: rebuilt
    assert TrajectoryBank(sset, EnvConfig()).fill([0]) == 1


def test_a_cache_file_of_another_key_is_ignored(set_copy):
    sset = load_scenario_set(set_copy)
    bank = TrajectoryBank(sset, EnvConfig())
    bank.fill([0])
    with np.load(bank.path) as data:
        arrays = {k: data[k] for k in data.files}
    key = json.loads(str(arrays["key"]))
    arrays["key"] = np.array(json.dumps({**key, "sumo": "another"}, sort_keys=True))
    with open(bank.path, "wb") as f:
        np.savez(f, **arrays)
    assert not TrajectoryBank(sset, EnvConfig()).filled.any()


def test_an_unwritable_set_keeps_the_bank_in_memory_with_one_warning(set_copy):
    sset = load_scenario_set(set_copy)
    (set_copy / ".cache").write_text("a file where the cache directory would be")  # unwritable, even for root
    bank = TrajectoryBank(sset, EnvConfig())
    with pytest.warns(RuntimeWarning, match=r"cannot write its cache .*keeping it in memory only"):
        bank.fill([0])
    assert bank.path is None and bank.filled[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bank.fill([1])  # no second warning


def test_generate_force_replaces_a_set_with_its_cache(tmp_path, sumo_cache):
    from generate.sampling import default_settings
    from generate.writer import generate_set

    out = generate_set(default_settings("four-way", count=6, seed=1), tmp_path / "set")
    bank = TrajectoryBank(load_scenario_set(out), EnvConfig())
    bank.fill([0])
    assert bank.path.is_file()
    generate_set(default_settings("four-way", count=6, seed=2), out, force=True)  # the cache does not stop it
    assert not (out / ".cache").exists()  # replaced as a whole: no stale bank left
    fresh = TrajectoryBank(load_scenario_set(out), EnvConfig())
    assert fresh.key != bank.key and not fresh.filled.any()
