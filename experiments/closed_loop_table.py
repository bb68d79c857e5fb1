"""The closed-loop table from ``experiments/closed_loop.sh``'s reports: success in replay and in reactive
traffic per policy, with the paired changes (scenarios won only in one mode) and reactive time-outs.

    python experiments/closed_loop_table.py DIR
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def rows(path: Path) -> dict[str, str]:
    episodes = path.with_suffix("").with_suffix(".episodes.jsonl")
    return {r["scenario"]: r["outcome"] for r in map(json.loads, episodes.read_text().splitlines())}


def main(root: Path) -> int:
    print("| layout | policy | episodes | replay success [%] | reactive success [%] | won only in replay | "
          "won only in reactive | reactive collisions / time-outs |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for replay in sorted(root.glob("*-replay.json")):
        reactive = replay.with_name(replay.name.replace("-replay.json", "-reactive.json"))
        if not reactive.exists():
            continue
        layout, policy = json.loads(replay.read_text())["layout"], replay.name[: -len("-replay.json")]
        policy = policy[len(layout) + 1 :]
        a, b = rows(replay), rows(reactive)
        if a.keys() != b.keys():
            raise SystemExit(f"{replay} and {reactive} cover different scenarios")
        n = len(a)
        won_a = sum(a[s] == "goal" and b[s] != "goal" for s in a)
        won_b = sum(b[s] == "goal" and a[s] != "goal" for s in a)
        sa, sb = 100 * sum(o == "goal" for o in a.values()) / n, 100 * sum(o == "goal" for o in b.values()) / n
        col, tout = sum(o == "collision" for o in b.values()), sum(o == "time_out" for o in b.values())
        print(f"| {layout} | {policy} | {n} | {sa:.0f} | {sb:.0f} | {won_a} | {won_b} | {col} / {tout} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(Path(sys.argv[1])))
