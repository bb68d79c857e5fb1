"""Small helpers that decide results and had no test in issue 36's mutation selection: the TTC driver's
settings per layout, the angle wrap of ``env.physics.coordinates`` and ``EnvConfig``'s dict round trip."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from env.physics.coordinates import wrap_from
from env.task.config import EnvConfig, RewardConfig
from train import ttc


def test_ttc_config_takes_a_layout_s_tuned_settings_else_the_defaults(monkeypatch):
    assert ttc.ttc_config() == ttc.ttc_config(None) == ttc.ttc_config("four-way") == ttc.TTCConfig()
    field = dataclasses.fields(ttc.TTCConfig)[0]
    tuned = {field.name: getattr(ttc.TTCConfig(), field.name) + 1}
    monkeypatch.setitem(ttc.LAYOUT_SETTINGS, "t-junction", tuned)
    assert ttc.ttc_config("t-junction") == ttc.TTCConfig(**tuned) != ttc.TTCConfig()
    assert ttc.ttc_config("four-way") == ttc.TTCConfig()
    monkeypatch.setitem(ttc.LAYOUT_SETTINGS, "", tuned)  # no layout: the settings stored under ""
    assert ttc.ttc_config(None) == ttc.TTCConfig(**tuned)


def test_wrap_from_maps_into_lo_to_lo_plus_two_pi():
    lo = -np.pi / 2
    a = np.array([lo, lo + 2 * np.pi, lo - 0.25, 7.0, -7.0, 0.0])
    want = np.array([lo, lo, lo + 2 * np.pi - 0.25, 7.0 - 2 * np.pi, -7.0 + 2 * np.pi, 0.0])
    assert wrap_from(a, lo) == pytest.approx(want, abs=1e-12)
    assert wrap_from(3.0, 0.0) == 3.0 and wrap_from(-1.0, 0.0) == pytest.approx(2 * np.pi - 1.0)


def test_env_config_round_trips_through_a_dict_and_names_unknown_keys():
    cfg = EnvConfig(time_out=12.5, ego_v_min=-2.0, reward=RewardConfig())
    d = cfg.to_dict()
    assert d["time_out"] == 12.5 and d["ego_v_min"] == -2.0 and isinstance(d["reward"], dict)
    assert d == dataclasses.asdict(cfg) and EnvConfig.from_dict(d) == cfg
    assert EnvConfig.from_dict({}) == EnvConfig()
    with pytest.raises(ValueError, match=r"unknown.*env\.bogus"):
        EnvConfig.from_dict({"bogus": 1}, prefix="env.")
    with pytest.raises(ValueError, match=r"run\.json"):
        EnvConfig.from_dict({"bogus": 1}, where="run.json")
