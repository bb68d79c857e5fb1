"""Why agents time out on the ZAM T-junction: how the recorded episodes of each outcome drive.

For the episodes of ``junction eval RUN --scenarios scenarios/zam-tjunction --record DIR --out R.json``
(the rows in ``R.episodes.jsonl``), per outcome: the median of the ego's top speed, of the step at
which it first stands (|v| < 1 m/s), of its share of steps standing and reversing, and of its largest
lateral excursion from the through road (y: the stem is the ego's left turn, y > 3 m once it turns);
and for time-outs, the share of steps after step 60 with a target ahead of the ego within 20 m.

    python experiments/zam_timeouts.py DIR R.episodes.jsonl [DIR2 R2.episodes.jsonl ...]

``--by-goal SET R.episodes.jsonl [R2.episodes.jsonl ...]`` instead counts the goals reached per goal
lanelet of the set's manifest (no recordings needed): the ZAM goals are the stem's exit lanelet or the
junction's turn lanelet.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

TURNED_Y = 3.0  # [m] the ego has left the through road's lane into the turn
AHEAD_M = 20.0  # [m]


def episode_facts(npz: Path) -> dict:
    with np.load(npz, allow_pickle=False) as f:
        ego, pose = f["ego_state"], f["ego_pose"]
        targets, present = f["target_state"], f["target_present"]
    v = ego[:, 3]
    rel = targets[:, :, :2] - ego[:, None, :2]
    heading = pose[:, 2]
    forward = rel[..., 0] * np.cos(heading)[:, None] + rel[..., 1] * np.sin(heading)[:, None]
    ahead = present & (forward > 0) & (np.linalg.norm(rel, axis=2) < AHEAD_M)
    standing = np.abs(v) < 1.0
    return {
        "top_speed": float(v.max()),
        "first_stand": float(np.argmax(standing)) if standing.any() else float("nan"),
        "standing": float(standing.mean()),
        "reversing": float((v < -0.1).mean()),
        "max_y": float(ego[:, 1].max()),
        "ahead_after_60": float(ahead[60:].any(axis=1).mean()) if len(v) > 60 else float("nan"),
    }


def _median(values: list[float]) -> float:
    finite = [v for v in values if not np.isnan(v)]
    return float(np.median(finite)) if finite else float("nan")


def summarise(pairs: list[tuple[Path, Path]]) -> dict[str, dict]:
    by_outcome: dict[str, list[dict]] = defaultdict(list)
    for record_dir, rows_file in pairs:
        for line in rows_file.read_text(encoding="utf-8").splitlines():
            row = json.loads(line)
            (npz,) = sorted(record_dir.glob(f"{row['scenario']}-*.npz"))
            by_outcome[row["outcome"]].append(episode_facts(npz))
    out = {}
    for outcome, facts in sorted(by_outcome.items()):
        med = {k: _median([f[k] for f in facts]) for k in facts[0]}
        med["episodes"] = len(facts)
        med["never_turned"] = sum(f["max_y"] < TURNED_Y for f in facts)
        out[outcome] = med
    return out


def by_goal(scenarios: Path, rows_files: list[Path]) -> None:
    manifest = json.loads((scenarios / "manifest.json").read_text(encoding="utf-8"))
    lane = {s["id"]: s["goal"]["lane"] for s in manifest["scenarios"]}
    for rows_file in rows_files:
        won: dict[str, list[int]] = defaultdict(lambda: [0, 0])
        for line in rows_file.read_text(encoding="utf-8").splitlines():
            row = json.loads(line)
            counts = won[lane[row["scenario"]]]
            counts[0] += row["outcome"] == "goal"
            counts[1] += 1
        cells = ", ".join(f"goal lanelet {k}: {a} of {n}" for k, (a, n) in sorted(won.items()))
        print(f"{rows_file}: {cells}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("pairs", nargs="+", help="DIR ROWS.jsonl pairs (with --by-goal: ROWS.jsonl files)")
    ap.add_argument("--by-goal", type=Path, metavar="SET", help="goals reached per goal lanelet of SET")
    args = ap.parse_args(argv)
    if args.by_goal:
        by_goal(args.by_goal, [Path(p) for p in args.pairs])
        return 0
    if len(args.pairs) % 2:
        ap.error("give DIR ROWS.jsonl pairs")
    pairs = [(Path(a), Path(b)) for a, b in zip(args.pairs[::2], args.pairs[1::2], strict=True)]
    print("outcome      n  top v  1st stand  standing  reversing  max y  never turned  target ahead (60+)")
    for outcome, m in summarise(pairs).items():
        print(
            f"{outcome:10s} {m['episodes']:4d} {m['top_speed']:6.1f} {m['first_stand']:10.0f} "
            f"{m['standing']:9.0%} {m['reversing']:10.0%} {m['max_y']:6.1f} {m['never_turned']:13d} "
            f"{m['ahead_after_60']:18.0%}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
