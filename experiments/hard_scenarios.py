"""Are held-out failures spread over the scenarios, or concentrated on a few that most agents fail?

Reads the reports (``junction eval ... --out R.json``, with its rows in ``R.episodes.jsonl``) of
several agents on the same scenarios, counts per scenario how many agents failed it, compares that
with what independent failures at the same overall rate would give (binomial), and describes each
group by a constant-speed arrival gap: the smallest |t_target - t_ego| over the targets, where t is
the distance left on the vehicle's first edge divided by its start speed (the time it would reach
the junction at its start speed; a description, not a prediction).

    python experiments/hard_scenarios.py /work/data/data/t-junction-s1-380 \\
        results/ablation/xeval/*_c1_*s1set.json --ttc results/ablation/xeval/ttc-s1set-train.json

A diagnosis on held-out scenarios (never the test split), never a choice.
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from generate.scenario import load_scenario_set
from train.report_io import read_report


def _outcomes(path: str) -> dict[str, str]:
    return {r["scenario"]: r["outcome"] for r in read_report(path)["results"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", help="the scenario set the reports were evaluated on")
    ap.add_argument("reports", nargs="+", help="`junction eval` reports (.json), one per agent")
    ap.add_argument("--ttc", help="the TTC driver's report on the same scenarios")
    args = ap.parse_args(argv)
    import sumolib

    runs = [_outcomes(p) for p in args.reports]
    ids = sorted(runs[0])
    if any(sorted(r) != ids for r in runs):
        ap.error("the reports cover different scenarios")
    sset = load_scenario_set(args.scenarios)
    length = {
        e.getID(): e.getLength() for e in sumolib.net.readNet(str(Path(args.scenarios) / "net.net.xml")).getEdges()
    }
    fails = {sid: sum(r[sid] != "goal" for r in runs) for sid in ids}
    k, n = len(runs), len(ids)
    p = sum(fails.values()) / (k * n)
    print(f"{k} agents x {n} scenarios: {sum(fails.values())} failures (rate {100 * p:.2f} %)")
    print("failed by j agents: scenarios seen / expected if failures were independent")
    seen = collections.Counter(fails.values())
    for j in range(1, k + 1):
        print(f"  {j}: {seen.get(j, 0):4d} / {n * math.comb(k, j) * p**j * (1 - p) ** (k - j):6.1f}")
    by_id = {sc.id: sc for sc in sset.scenarios}

    def gap(sid: str) -> float:
        sc = by_id[sid]
        ego_lane_edge = sc.ego.lane.rsplit("_", 1)[0]
        t_ego = (length[ego_lane_edge] - sc.ego.s) / max(sc.ego.speed, 0.1)
        return min(abs((length[t.edges[0]] - t.depart_pos) / max(t.depart_speed, 0.1) - t_ego) for t in sc.targets)

    ttc = _outcomes(args.ttc) if args.ttc else None
    half = (k + 1) // 2
    for name, sel in (
        ("failed by none", [s for s in ids if fails[s] == 0]),
        (f"failed by 1-{half - 1}", [s for s in ids if 0 < fails[s] < half]),
        (f"failed by {half} or more", [s for s in ids if fails[s] >= half]),
    ):
        if not sel:
            continue
        g = np.array([gap(s) for s in sel])
        dirs = dict(collections.Counter(by_id[s].goal.direction for s in sel))
        q1, q2, q3 = np.percentile(g, [25, 50, 75])
        line = f"{name}: {len(sel)} scenarios {dirs}; arrival gap median {q2:.2f} s (IQR {q1:.2f}-{q3:.2f})"
        if ttc is not None:
            line += f"; TTC fails {sum(ttc[s] != 'goal' for s in sel)}"
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
