"""Constant-speed targets in generated sets (``junction generate --target-motion constant``), in real SUMO."""

from __future__ import annotations

import numpy as np

from generate.sampling import default_settings
from generate.scenario import VType, load_scenario_set
from generate.writer import generate_set


def test_constant_speed_targets_keep_their_depart_speed(tmp_path):
    from env.targets.trajectories import TrajectoryBank
    from env.task.config import EnvConfig

    const = generate_set(
        default_settings("four-way", count=12, seed=3, vtype=VType(constant_speed=True)), tmp_path / "c"
    )
    sumo = generate_set(default_settings("four-way", count=12, seed=3), tmp_path / "s")
    sc_c, sc_s = load_scenario_set(const), load_scenario_set(sumo)
    assert sc_c.scenarios[0].vtypes[0].constant_speed and not sc_s.scenarios[0].vtypes[0].constant_speed
    # the same scenarios otherwise: positions, routes and depart speeds
    assert [s.targets for s in sc_c.scenarios] == [s.targets for s in sc_s.scenarios]
    cfg = EnvConfig(time_out=20.0)
    banks = [TrajectoryBank(s, cfg, cache=False) for s in (sc_c, sc_s)]
    for b in banks:
        b.fill(range(12))
    accelerating = 0
    for i, sc in enumerate(sc_c.scenarios):
        for m, t in enumerate(sc.targets):
            for b, exact in zip(banks, (True, False), strict=True):
                states, present = b.dense(i)
                v = states[present[:, m], m, 2]
                if exact:
                    np.testing.assert_allclose(v, t.depart_speed, rtol=0, atol=1e-9)
                else:
                    accelerating += bool(v.max() > t.depart_speed + 1.0)
    assert accelerating > 0  # SUMO drivers speed up towards the limit: the option changes the traffic


def test_default_settings_keep_their_manifest():
    assert "constant_speed" not in default_settings("four-way").to_dict()["vtype"]
    assert default_settings("four-way", vtype=VType(constant_speed=True)).to_dict()["vtype"]["constant_speed"]
