"""The masked normaliser's arithmetic by hand (``train.normalize``): ``clip((obs - mean) / sqrt(var + eps))``
plus noise, both clip ends; the running update of an entry observed once, and the untouched statistics of
an entry never observed, bit for bit; float64 whatever the input dtype. Issue 36's mutation run found these
values unasserted."""

from __future__ import annotations

import numpy as np

from env.task.observation import LAYOUT
from train.normalize import MaskedRunningMeanStd, normalize_observation

START = LAYOUT.slices["targets_now"].start  # ego, path, goal, road entries: always observed


def test_normalize_observation_by_hand():
    n = LAYOUT.size
    obs, mean, var = np.zeros(n), np.zeros(n), np.ones(n)
    obs[0], mean[0], var[0] = 5.0, 1.0, 3.0  # (5 - 1) / sqrt(3 + 1) = 2
    obs[1], mean[1] = 100.0, -1.0  # (100 + 1) / sqrt(2) > clip: 3
    obs[2], mean[2] = -100.0, 1.0  # below -clip: -3
    obs[START : START + 4] = [7.0, 0.0, 0.0, 0.0]  # a live target slot: observed
    mean[START] = 6.0
    mean[START + 4 : START + 8] = 5.0  # an empty slot: exactly 0, whatever its statistics
    z = normalize_observation(obs, mean, var, clip=3.0, epsilon=1.0)
    assert z.dtype == np.float32
    assert (z[0], z[1], z[2]) == (2.0, 3.0, -3.0)
    assert z[START] == np.float32(1.0 / np.sqrt(2.0)) and z[START + 1] == 0.0
    assert not z[START + 4 : START + 8].any()
    noise = np.full(n, 0.5)
    zn = normalize_observation(obs, mean, var, clip=3.0, epsilon=1.0, noise=noise)
    assert (zn[0], zn[1], zn[2]) == (2.5, 3.5, -2.5) and not zn[START + 4 : START + 8].any()  # noise after clip


def test_an_entry_observed_once_is_updated_and_one_never_observed_keeps_its_statistics_exactly():
    rms = MaskedRunningMeanStd(shape=(LAYOUT.size,))
    rms.mean[:], rms.var[:], rms.count[:] = 0.0, 0.1, 3.0
    batch = np.zeros((2, LAYOUT.size))
    batch[0, START] = 4.0  # target slot 0 observed in one row of two
    batch[:, 0] = [1.0, 3.0]  # an always-observed entry: mean 2, var 1 in the batch
    rms.update(batch)
    # slot 0, x: n = 1, batch mean 4, var 0: mean 0 + 4 * 1/4 = 1, var (0.1 * 3 + 0 + 16 * 3 * 1 / 4) / 4
    assert rms.count[START] == 4.0 and rms.mean[START] == 1.0 and rms.var[START] == (0.3 + 12.0) / 4
    # entry 0: n = 2: mean 2 * 2/5, var (0.3 + 1 * 2 + 4 * 3 * 2 / 5) / 5
    assert rms.count[0] == 5.0 and rms.mean[0] == 0.8 and rms.var[0] == (0.1 * 3 + 2.0 + 4 * 3 * 2 / 5) / 5
    never = START + 4  # slot 1: zeros in both rows
    assert (rms.mean[never], rms.var[never], rms.count[never]) == (0.0, 0.1, 3.0)  # not 0.1 * 3 / 3


def test_the_update_is_float64_for_a_float32_batch():
    rng = np.random.default_rng(0)
    batch = rng.normal(3.0, 2.0, (4, LAYOUT.size)).astype(np.float32)
    a, b = MaskedRunningMeanStd(shape=(LAYOUT.size,)), MaskedRunningMeanStd(shape=(LAYOUT.size,))
    a.update(batch)
    b.update(batch.astype(np.float64))
    assert a.mean.dtype == a.var.dtype == np.float64
    assert np.array_equal(a.mean, b.mean) and np.array_equal(a.var, b.var)
