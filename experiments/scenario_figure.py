"""A figure of one scenario: the map, the ego's start and route, its goal region, the targets and their tracks.

    python experiments/scenario_figure.py scenarios/zam-tjunction ZAM_Tjunction-1_1_T-1 docs/zam-tjunction.png

Works for imported (CommonRoad) and generated sets: lanelets are outlined where the set has a lanelet
map; targets are drawn at the start with their whole recorded (or SUMO-computed) tracks.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def rectangle(x, y, h, length, width) -> np.ndarray:
    c, s = np.cos(h), np.sin(h)
    dx = np.array([1, 1, -1, -1]) * length / 2
    dy = np.array([1, -1, -1, 1]) * width / 2
    return np.column_stack([x + c * dx - s * dy, y + s * dx + c * dy])


def main(argv: list[str] | None = None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon as Patch

    from env.adapters.junction_env import JunctionEnv
    from env.physics.dynamics import VEHICLE1
    from env.playback.render import _area_path, scenario_geometry, set_view
    from generate.scenario import target_ids

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", type=Path)
    ap.add_argument("scenario")
    ap.add_argument("out", type=Path)
    args = ap.parse_args(argv)

    env = JunctionEnv(args.scenarios, split=None)
    sset = env.scenario_set
    sc = sset.by_id(args.scenario)
    env.reset(options={"scenario": sc.id, "any_split": True})
    eng = env._engine
    bank = eng.source.bank
    row = eng.index[sc.id]
    states, present = bank.dense(row)
    sizes = bank.sizes[row]
    ids = target_ids(sset, sc)
    path_xy, goal_xy = scenario_geometry(sset, sc, env.config.path_resolution)

    fig, ax = plt.subplots(figsize=(7.5, 6.5))
    from matplotlib.patches import PathPatch

    ax.add_patch(PathPatch(_area_path(eng.core.area), facecolor="#d9d9d9", edgecolor="#555555", lw=0.8))
    lmap = sset.lanelet_map
    if lmap is not None:
        for ll in lmap.lanelets.values():
            for bound in (ll.left, ll.right):
                ax.plot(*bound.T, color="white", lw=0.6, ls=(0, (6, 4)))
    ax.add_patch(Patch(goal_xy, closed=True, facecolor="#3cb44b", alpha=0.45, edgecolor="#1e7a2b", label="goal region"))
    ax.plot(*path_xy.T, color="#f2a900", lw=1.5, ls="--", label="reference path")
    x, y, _, v, yaw = env.ego_state
    cx, cy = x + VEHICLE1.b * np.cos(yaw), y + VEHICLE1.b * np.sin(yaw)
    ax.add_patch(Patch(rectangle(cx, cy, yaw, VEHICLE1.length, VEHICLE1.width), facecolor="#e6194b", label="ego"))
    ax.annotate(f"ego {v:.1f} m/s", (cx, cy), xytext=(0, -16), textcoords="offset points", ha="center", fontsize=8)
    for m, oid in enumerate(ids):
        k = np.flatnonzero(present[:, m])
        if not k.size:
            continue
        ax.plot(states[k, m, 0], states[k, m, 1], color="#4363d8", lw=0.8, alpha=0.6)
        x0, y0, v0, h0 = states[k[0], m]
        ax.add_patch(
            Patch(
                rectangle(x0, y0, h0, *sizes[m]),
                facecolor="#4363d8",
                label="targets (start, track)" if m == 0 else None,
            )
        )
        ax.annotate(
            f"{oid}: {v0:.1f} m/s", (x0, y0), xytext=(0, 9), textcoords="offset points", ha="center", fontsize=7
        )
    centre = set_view(sset)[1]
    ax.set_xlim(centre[0] - 65, centre[0] + 55)
    ax.set_ylim(centre[1] - 40, centre[1] + 65)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{sc.id} ({sset.layout.kind}): {len(ids)} targets, episode {env.config.time_out:g} s", fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    env.close()
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
