"""The reference path's curvature input against the junction's true turn radii (real netconvert)."""

from __future__ import annotations

import numpy as np
import pytest

from env.physics.road import road_geometry
from sumo_net.build import build_net
from sumo_net.geometry import GeometryError, read_net
from sumo_net.layout import Layout


@pytest.mark.parametrize("kind", ["four-way", "t-junction"])
def test_curvature_input_follows_the_true_turn_radius(kind):
    """The junction's internal lanes are smooth (netconvert's --junctions.internal-link-detail 20):
    along every turn the path heading changes by less than 0.11 rad per 0.25 m (it jumped by up to
    0.49 rad with netconvert's default of 5), and the curvature input, averaged over the internal
    lane(s), equals the turn angle over their length (the mean radius: 9.7 m right, 13.7 m left) within 5 %,
    with its peak within 1.5x of that mean (the default's 4 straight pieces spiked to 0.25 1/m)."""
    net_file = str(build_net(Layout(kind=kind)))
    net = read_net(net_file)
    turns = 0
    for a in (e for e in net.getEdges() if e.getID().endswith("_in")):
        for b in (e for e in net.getEdges() if e.getID().endswith("_out") and e.getID()[0] != a.getID()[0]):
            try:
                road = road_geometry(net_file, f"{a.getID()}_0", f"{b.getID()}_0", (0.0, 1.0), 0.25)
            except GeometryError:
                continue
            heading = np.unwrap(road.heading)
            turn = heading[-1] - heading[0]
            assert np.abs(np.diff(heading)).max() < 0.11
            if abs(turn) < 0.1:
                assert np.abs(road.curvature).max() < 1e-9
                continue
            turns += 1
            internal = [lane for lane in road.lanes if lane.startswith(":")]
            length = sum(net.getLane(lane).getLength() for lane in internal)
            s0 = net.getLane(road.lanes[0]).getLength()
            s = np.arange(len(road.curvature)) * road.ds
            inside = (s >= s0) & (s <= s0 + length)
            mean_curv = turn / length
            assert 8.0 < 1.0 / abs(mean_curv) < 14.0
            assert road.curvature[inside].mean() == pytest.approx(mean_curv, rel=0.05)
            assert np.abs(road.curvature).max() < 1.5 * abs(mean_curv)
            assert np.all(np.sign(road.curvature[np.abs(road.curvature) > 1e-3]) == np.sign(turn))
    assert turns == (8 if kind == "four-way" else 4)
