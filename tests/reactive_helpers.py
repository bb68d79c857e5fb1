"""Hand-made scenario sets for the reactive-traffic tests (``tests/test_reactive.py``)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from generate.scenario import Ego, Goal, Scenario, Target, VType, manifest_dict, write_routes
from sumo_net.layout import LAYOUTS


def write_set(base: Path, out: Path, scenarios: list[Scenario]) -> Path:
    """A scenario set at ``out`` with ``base``'s net (a generated four-way set) and ``scenarios``."""
    out.mkdir(parents=True)
    shutil.copyfile(base / "net.net.xml", out / "net.net.xml")
    (out / "routes").mkdir()
    settings = json.loads((base / "manifest.json").read_text())["settings"]
    for sc in scenarios:
        write_routes(sc, out / sc.routes_file)
    manifest = manifest_dict(LAYOUTS["four-way"], settings, scenarios)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return out


def scenario(sid: str, ego: Ego, goal_lane: str, direction: str, targets: list[Target]) -> Scenario:
    return Scenario(
        id=sid,
        split="train",
        ego=ego,
        goal=Goal(lane=goal_lane, direction=direction, s_min=0.0, s_max=30.0),
        targets=tuple(targets),
        vtypes=(VType(),),
        routes_file=f"routes/{sid}.rou.xml",
    )


def target(tid: str, edges: tuple[str, str], pos: float, speed: float) -> Target:
    return Target(id=tid, vtype="target", edges=edges, depart=0.0, depart_lane=0, depart_pos=pos, depart_speed=speed)
