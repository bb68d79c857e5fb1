"""Figures of a mutmut run per module, and its survivors with their diffs (benchmarks/mutation.sh).

    python benchmarks/mutation_summary.py [--survivors FILE] [GLOB ...]

GLOB: mutant-name patterns (``train.table.*``); default every mutant. Kill rate = (killed + timeouts) /
(every mutant tried); a mutant that no selected test reaches ("no tests") counts as a survivor.
Run from the repository root, after ``mutmut run``, in the environment that has mutmut.
"""

from __future__ import annotations

import argparse
import collections
import fnmatch
import re
import subprocess
import sys

DEAD = ("killed", "timeout")
ALIVE = ("survived", "no tests", "suspicious")
LINE = re.compile(r"^\s*(\S+): (.+?)\s*$")


def results() -> dict[str, str]:
    out = subprocess.run(["mutmut", "results", "--all", "true"], capture_output=True, text=True, check=True).stdout
    return {m.group(1): m.group(2) for m in map(LINE.match, out.splitlines()) if m}


def module(name: str) -> str:
    """``env.task.reward.x_reward_terms__mutmut_3`` -> ``env.task.reward``."""
    return re.split(r"\.x[_ǁ]", name, maxsplit=1)[0]


def table(status: dict[str, str]) -> list[str]:
    by_mod: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for name, s in status.items():
        by_mod[module(name)][s] += 1
    rows = [
        "| module | mutants | killed | timeouts | survived | no tests | other | not run | kill rate |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    total: collections.Counter = collections.Counter()
    for mod, c in [*sorted(by_mod.items()), ("all", None)]:
        c = total if c is None else c
        if mod != "all":
            total.update(c)
        tried = sum(v for k, v in c.items() if k != "not checked")
        dead = sum(c[k] for k in DEAD)
        other = tried - dead - sum(c[k] for k in ALIVE)
        rate = f"{100 * dead / tried:.1f} %" if tried else ""
        rows.append(
            f"| {mod} | {sum(c.values())} | {c['killed']} | {c['timeout']} | {c['survived']} | {c['no tests']} "
            f"| {other} | {c['not checked']} | {rate} |"
        )
    return rows


def diff(name: str) -> str:
    out = subprocess.run(["mutmut", "show", name], capture_output=True, text=True, check=False).stdout
    return "\n".join(x for x in out.splitlines() if x[:1] in "+-" and not x.startswith(("+++", "---")))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("globs", nargs="*", help="mutant-name patterns (default: all)")
    ap.add_argument("--survivors", help="write every survivor's diff to this file")
    args = ap.parse_args(argv)
    status = results()
    if args.globs:
        status = {k: v for k, v in status.items() if any(fnmatch.fnmatchcase(k, g) for g in args.globs)}
    print("\n".join(table(status)))
    if args.survivors:
        alive = sorted(k for k, v in status.items() if v in ALIVE)
        with open(args.survivors, "w", encoding="utf-8") as f:
            for name in alive:
                f.write(f"## {name} ({status[name]})\n{diff(name)}\n\n")
        print(f"{len(alive)} survivors written to {args.survivors}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
