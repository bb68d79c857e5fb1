r"""The README's headline table, from a ``junction reproduce`` table.json.

One row per layout and method: best of the seeds, mean ± sd, min, each goal direction's mean over
seeds [%], the convergence of each seed [M steps], and the paper's best and convergence.

    python experiments/readme_table.py reproduce/table.json [--layouts four-way,zam-tjunction] \
        [--names "zam-tjunction=the paper's T-junction"]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

METHOD_NAMES = {"ttc": "TTC", "random": "random", "none": "PPO", "c1": "curriculum 1", "c2": "curriculum 2"}
DIRECTIONS = ("left", "straight", "right")


def _pct(x: float | None) -> str:
    return "" if x is None else f"{100 * x:.2f}"


def rows(table: dict, layouts: list[str], names: dict[str, str]) -> list[str]:
    out = [
        "| | best of 3 | mean ± sd | min | left | straight | right | convergence, M steps (seeds 0, 1, 2) "
        "| the paper: best of 3, convergence |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    best_of_layout = {}
    for layout in layouts:
        methods = table["layouts"][layout]
        learned = [m for m in ("none", "c1", "c2") if m in methods]
        best_of_layout[layout] = max(methods[m]["success"]["best"] for m in learned) if learned else None
    for layout in layouts:
        methods = table["layouts"][layout]
        for method in ("ttc", "none", "c1", "c2"):
            if method not in methods:
                continue
            row = methods[method]
            s = row["success"]
            best = _pct(s["best"])
            if method != "ttc" and s["best"] == best_of_layout[layout]:
                best = f"**{best}**"
            learned = method != "ttc"
            spread = f"{100 * s['mean']:.2f} ± {100 * s['sd']:.2f}" if learned and s["n"] > 1 else ""
            low = _pct(s["min"]) if learned and s["n"] > 1 else ""
            dirs = [f"{100 * row['by_goal'][d]:.1f}" if d in row["by_goal"] else "" for d in DIRECTIONS]
            conv = ", ".join(f"{r['convergence_timesteps'] / 1e6:.2f}" for r in row.get("seeds", []))
            paper = "" if row.get("paper") is None else f"{row['paper']:.2f}"
            if row.get("paper_convergence"):
                paper += f", {row['paper_convergence']}"
            name = f"{names.get(layout, layout)} {METHOD_NAMES[method]}"
            out.append(f"| {name} | {best} | {spread} | {low} | {' | '.join(dirs)} | {conv} | {paper} |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("table", type=Path)
    ap.add_argument("--layouts", default=None, help="comma-separated, in this order (default: the table's)")
    ap.add_argument("--names", action="append", default=[], help="LAYOUT=NAME shown in the rows")
    args = ap.parse_args(argv)
    table = json.loads(args.table.read_text(encoding="utf-8"))
    layouts = args.layouts.split(",") if args.layouts else list(table["layouts"])
    names = dict(n.split("=", 1) for n in args.names)
    print("\n".join(rows(table, layouts, names)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
