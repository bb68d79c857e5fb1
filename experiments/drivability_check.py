"""Collision outcomes of recorded episodes against CommonRoad's drivability checker.

For every row of every recorded episode (``junction eval --record DIR``) the ego rectangle
(VEHICLE1 length x width about the recorded centre pose ``ego_pose``) and each present target's
rectangle (``target_state`` centre and heading, ``target_length`` x ``target_width``) are handed
to ``commonroad_dc.pycrcc.RectOBB(...).collide`` and, as a second route, to commonroad-io
``Rectangle`` shapes converted by ``commonroad_dc``'s ``create_collision_object``. The
checker's episode outcome is a collision at its first overlapping row. An episode agrees when
it was recorded as ``collision`` exactly when the checker finds an overlap, and the checker's
first overlapping row is the episode's last row (the env ends an episode at its first
collision). The project's own test (``env.physics.kernels.overlap_one``) is re-run on every
pair too, and each disagreement is reported with the pair's signed distance (> 0: gap, exact,
by shapely; < 0: penetration depth, the separating-axis minimum).

With only pycrcc (``.ci/run`` installs commonroad-drivability-checker 2025.4.0 with ``--no-deps``
beside commonroad-io 2026.1) it runs in the project's venv and checks the RectOBB route, with the
KS placement computed here:

    python experiments/drivability_check.py EPISODES_DIR [EPISODES_DIR ...] [--report report.md]

The second route and the checker's own KS placement need a venv with commonroad-drivability-checker
(2025.4.0), commonroad-io < 2026 (2026.1 has no ``commonroad.geometry.shape``, which the checker's
converters import), gymnasium and numba (for the project's modules), and the project on PYTHONPATH:

    python3 -m venv /tmp/dc-venv
    /tmp/dc-venv/bin/pip install commonroad-drivability-checker==2025.4.0 commonroad-io==2024.3 \\
        "gymnasium>=1.0,<1.3" numba
    PYTHONPATH=. /tmp/dc-venv/bin/python experiments/drivability_check.py \\
        EPISODES_DIR [EPISODES_DIR ...] [--report report.md] [--json rows.json]

Exit status 0 when every episode agrees, 2 otherwise. ``--placement rear-axle`` centres the
checker's ego rectangle on the KS reference point instead (a deliberately wrong placement: the
comparison should then disagree on many episodes, which shows that it can).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path

import commonroad_dc.pycrcc as pycrcc
import numpy as np
import shapely

try:  # the second route and the checker's KS placement need commonroad-io < 2026 (see above)
    from commonroad.common.solution import VehicleType
    from commonroad.geometry.shape import Rectangle
    from commonroad_dc.collision.collision_detection.pycrcc_collision_dispatch import create_collision_object
    from commonroad_dc.feasibility.vehicle_dynamics import VehicleDynamics

    IO_ROUTE = True
except ImportError:  # pycrcc alone (commonroad-drivability-checker --no-deps beside commonroad-io 2026.1)
    IO_ROUTE = False

from env.physics.dynamics import VEHICLE1
from env.physics.kernels import overlap_one
from env.playback.recording import load_episode


def rect_corners(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = length / 2, width / 2
    return np.array([[x + c * a - s * b, y + s * a + c * b] for a, b in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))])


def signed_distance(a: tuple, b: tuple) -> float:
    """Gap between rectangles a, b = (x, y, yaw, length, width) [m]; minus the penetration depth if they overlap."""
    pa, pb = shapely.Polygon(rect_corners(*a)), shapely.Polygon(rect_corners(*b))
    if not pa.intersects(pb):
        return float(pa.distance(pb))
    d = np.array([b[0] - a[0], b[1] - a[1]])

    def radius(r: tuple, u: np.ndarray) -> float:  # half extent of rectangle r projected on axis u
        c, s = math.cos(r[2]), math.sin(r[2])
        return r[3] / 2 * abs(u @ (c, s)) + r[4] / 2 * abs(u @ (-s, c))

    axes = [np.array([math.cos(t), math.sin(t)]) for t in (a[2], a[2] + math.pi / 2, b[2], b[2] + math.pi / 2)]
    depth = min(radius(a, u) + radius(b, u) - abs(u @ d) for u in axes)
    return -float(depth)


@dataclass
class Result:
    file: str
    scenario: str
    policy_set: str
    outcome: str
    last_row: int
    targets: int
    dc_first: int | None = None  # first row where the checker sees an overlap (RectOBB route)
    dc_first_io: int | None = None  # the same through commonroad-io Rectangle + create_collision_object
    ours_first: int | None = None  # first row where the project's overlap_one sees one (re-run here)
    pair_mismatch_rows: list = field(default_factory=list)  # rows where RectOBB and overlap_one differ on a pair
    min_gap: float = math.inf  # smallest gap over all non-overlapping pairs of all rows [m]
    min_gap_row: int | None = None
    last_row_distance: float | None = None  # signed distance of the closest pair at the last row [m]
    pose_error: float = 0.0  # max |ego_pose - KS state -> CommonRoad position (rear axle + b)| [m]
    agree: bool = True
    cause: str = ""


def pose_error(ep, dyn) -> float:
    """max |recorded ego_pose - the KS state's CommonRoad pose| over the rows: the checker's own conversion
    (``dyn._array_to_state``) when commonroad-io < 2026 is there, else CommonRoad's rule (rear axle + b)."""
    worst = 0.0
    for k in range(ep.steps + 1):
        if dyn is not None:
            st = dyn._array_to_state(ep.ego_state[k], k)
            pose = np.r_[st.position, st.orientation]
        else:
            x, y, _, _, h = ep.ego_state[k]
            pose = np.array([x + VEHICLE1.b * math.cos(h), y + VEHICLE1.b * math.sin(h), h])
        worst = max(worst, float(np.max(np.abs(pose - ep.ego_pose[k]))))
    return worst


def check_episode(path: Path, dyn, placement: str = "centre") -> Result:
    ep = load_episode(path)
    length, width = VEHICLE1.length, VEHICLE1.width
    assert ep.ego_size == (length, width), (path, ep.ego_size)
    res = Result(path.name, ep.scenario, path.parent.name, ep.outcome, ep.steps, len(ep.target_ids))
    # placement: the checker's own KS state -> CommonRoad state conversion (position = rear axle + b * heading)
    res.pose_error = pose_error(ep, dyn)
    for k in range(ep.steps + 1):
        cx, cy, yaw = (float(v) for v in ep.ego_pose[k])
        if placement == "rear-axle":  # sensitivity check: the rectangle centred on the KS reference point instead
            cx, cy = float(ep.ego_state[k, 0]), float(ep.ego_state[k, 1])
        ego = pycrcc.RectOBB(length / 2, width / 2, yaw, cx, cy)
        ego_io = create_collision_object(Rectangle(length, width, np.array([cx, cy]), yaw)) if IO_ROUTE else None
        hit = hit_io = hit_ours = False
        closest = math.inf
        for j in np.flatnonzero(ep.target_present[k]):
            x, y, _, h = (float(v) for v in ep.target_state[k, j])
            tl, tw = float(ep.target_length[j]), float(ep.target_width[j])
            dc = ego.collide(pycrcc.RectOBB(tl / 2, tw / 2, h, x, y))
            dc_io = ego_io.collide(create_collision_object(Rectangle(tl, tw, np.array([x, y]), h))) if IO_ROUTE else dc
            ours = bool(overlap_one(cx, cy, yaw, length, width, x, y, h, tl, tw))
            hit, hit_io, hit_ours = hit or dc, hit_io or dc_io, hit_ours or ours
            if dc != ours and k not in res.pair_mismatch_rows:
                res.pair_mismatch_rows.append(k)
            if math.hypot(x - cx, y - cy) < 0.5 * (math.hypot(length, width) + math.hypot(tl, tw)) + 2.0:
                sd = signed_distance((cx, cy, yaw, length, width), (x, y, h, tl, tw))
                closest = min(closest, sd)
                if 0 < sd < res.min_gap:
                    res.min_gap, res.min_gap_row = sd, k
        if hit and res.dc_first is None:
            res.dc_first = k
        if hit_io and res.dc_first_io is None:
            res.dc_first_io = k
        if hit_ours and res.ours_first is None:
            res.ours_first = k
        if k == ep.steps:
            res.last_row_distance = closest if math.isfinite(closest) else None
    collided = ep.outcome == "collision"
    if collided != (res.dc_first is not None):
        res.agree = False
        res.cause = (
            "recorded collision, checker sees no overlap" if collided else f"checker overlap at row {res.dc_first}"
        )
    elif collided and res.dc_first != ep.steps:
        res.agree = False
        res.cause = f"checker's first overlap at row {res.dc_first}, episode ended at {ep.steps}"
    if res.dc_first_io != res.dc_first:
        res.cause += f"; RectOBB and commonroad-io routes differ ({res.dc_first} vs {res.dc_first_io})"
    return res


def fmt(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.3g}"


def report(results: list[Result], placement: str = "centre") -> str:
    n = len(results)
    agree = sum(r.agree for r in results)
    lines = [
        "## Result",
        "",
        f"commonroad-drivability-checker {metadata.version('commonroad-drivability-checker')}, "
        f"commonroad-io {metadata.version('commonroad-io')}; ego VEHICLE1 {VEHICLE1.length} x {VEHICLE1.width} m "
        + (
            "about its centre (rear axle + b)."
            if placement == "centre"
            else "**about the rear axle** (sensitivity run)."
        ),
        "",
        "| episodes | outcome | n | checker: collision | first overlap = last row | agree |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for ps in sorted({r.policy_set for r in results}):
        sub = [r for r in results if r.policy_set == ps]
        for oc in sorted({r.outcome for r in sub}):
            s = [r for r in sub if r.outcome == oc]
            dcc = sum(r.dc_first is not None for r in s)
            last = sum(r.dc_first == r.last_row for r in s)
            lines.append(f"| {ps} | {oc} | {len(s)} | {dcc} | {last} | {sum(r.agree for r in s)} |")
    lines += [
        "",
        f"**{n} episodes, {agree} agree, {n - agree} disagree: {100 * agree / n:.2f} % agreement.**",
        "",
    ]
    pair_rows = sum(len(r.pair_mismatch_rows) for r in results)
    io_diff = sum(r.dc_first_io != r.dc_first for r in results)
    ours_diff = sum(r.ours_first != r.dc_first for r in results)
    coll = [r for r in results if r.outcome == "collision" and r.last_row_distance is not None]
    free = [r for r in results if r.outcome != "collision"]
    lines += [
        f"- rows where the project's `overlap_one` and `RectOBB.collide` differ on some pair: {pair_rows}; "
        f"episodes whose first overlapping row differs between them: {ours_diff}",
        (
            f"- episodes where the commonroad-io `Rectangle` route differs from `RectOBB`: {io_diff}"
            if IO_ROUTE
            else "- the commonroad-io `Rectangle` route was not run (it needs commonroad-io < 2026)"
        ),
        f"- ego placement: max |ego_pose - {'the checker' if IO_ROUTE else 'CommonRoad'}'s KS pose of the state| = "
        f"{max(r.pose_error for r in results):.2e} (m / rad)",
    ]
    if coll:
        depths = sorted(-r.last_row_distance for r in coll)
        lines.append(
            f"- collisions: penetration depth at the last row min {depths[0]:.3g} m, median "
            f"{depths[len(depths) // 2]:.3g} m, max {depths[-1]:.3g} m"
        )
    if free:
        gaps = [r.min_gap for r in free if math.isfinite(r.min_gap)]
        if gaps:
            lines.append(f"- non-collision episodes: smallest gap to a target at any row {min(gaps):.3g} m")
    near = sorted(
        (r for r in results if r.outcome == "collision" and r.last_row_distance is not None),
        key=lambda r: -r.last_row_distance,
    )[:3]
    near_free = sorted((r for r in free if math.isfinite(r.min_gap)), key=lambda r: r.min_gap)[:3]
    if near or near_free:
        lines.append(
            "- closest calls: "
            + "; ".join(
                [
                    f"{r.scenario} ({r.policy_set}) collision at row {r.last_row}, depth {-r.last_row_distance:.3g} m"
                    for r in near
                ]
                + [
                    f"{r.scenario} ({r.policy_set}) {r.outcome}, gap {r.min_gap:.3g} m at row {r.min_gap_row}"
                    for r in near_free
                ]
            )
        )
    bad = [r for r in results if not r.agree]
    lines += ["", "### Disagreements", ""]
    if not bad:
        lines.append("None.")
    else:
        lines += ["| set | scenario | outcome | last row | checker first | ours first | distance at row [m] | cause |"]
        lines += ["| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in bad:
            lines.append(
                f"| {r.policy_set} | {r.scenario} | {r.outcome} | {r.last_row} | {r.dc_first} | {r.ours_first} | "
                f"{fmt(r.last_row_distance)} | {r.cause} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("dirs", nargs="+", type=Path, help="directories of recorded episodes (*.npz)")
    p.add_argument("--report", type=Path, help="write the markdown result here (default: stdout)")
    p.add_argument("--json", type=Path, help="write one row per episode here")
    p.add_argument(
        "--placement",
        choices=("centre", "rear-axle"),
        default="centre",
        help="where the checker's ego rectangle is centred (rear-axle: a deliberately wrong placement, to see "
        "that the comparison notices one)",
    )
    args = p.parse_args(argv)
    dyn = None
    if IO_ROUTE:
        dyn = VehicleDynamics.KS(VehicleType.FORD_ESCORT)  # parameters_vehicle1, as VEHICLE1
        assert (dyn.parameters.l, dyn.parameters.w, dyn.parameters.b) == (VEHICLE1.length, VEHICLE1.width, VEHICLE1.b)
    results = [check_episode(f, dyn, args.placement) for d in args.dirs for f in sorted(d.glob("*.npz"))]
    if not results:
        print("no episodes found", file=sys.stderr)
        return 1
    text = report(results, args.placement)
    if args.report:
        args.report.write_text(text, encoding="utf-8")
    else:
        print(text, end="")
    if args.json:
        rows = [
            {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(r).items()}
            for r in results
        ]
        args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return 0 if all(r.agree for r in results) else 2


if __name__ == "__main__":
    sys.exit(main())
