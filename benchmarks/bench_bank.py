"""The trajectory bank of two commits, interleaved in one run: size on disk and in memory, load
time, and the cost of reading look-ahead windows.

    python benchmarks/bench_bank.py --before a76aebf [--after worktree] [--repeats R]
        [--scenarios DIR] [--nice N]

The default set is the paper's four-way set (2000 scenarios, ``junction generate --layout
four-way``), generated into a temporary directory unless ``--scenarios`` names one. Each commit
first fills its own bank once (commits of another bank format write another cache file), then
every repeat runs one measuring process per commit (``--measure``, this file, with the commit on
``PYTHONPATH``), alternating, so outside load falls on both alike. A measuring process times
``TrajectoryBank(set, EnvConfig())`` from the disk cache (the file in the page cache after the
first repeat), the bytes ``numpy`` allocated for it (``tracemalloc``), and ``windows`` for E = 32
and 512 environments at random scenarios and steps of the episode. Only public interfaces are
used, so the same file measures both commits. Prints medians over repeats and the core count.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def measure(root: Path, fill: bool) -> dict:
    """One process's figures for the bank of ``root`` (filled first if ``fill``)."""
    import tracemalloc

    import numpy as np

    from env.targets.trajectories import TrajectoryBank, frames_needed
    from env.task.config import EnvConfig
    from generate.scenario import load_scenario_set

    cfg = EnvConfig()
    sset = load_scenario_set(root)
    if fill:
        t = time.perf_counter()
        TrajectoryBank(sset, cfg).fill(range(len(sset.scenarios)))
        return {"fill_s": time.perf_counter() - t}
    tracemalloc.start()
    t = time.perf_counter()
    bank = TrajectoryBank(sset, cfg)
    load_s = time.perf_counter() - t
    memory = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    assert bank.filled.all(), "the bank is not filled"
    out = {"load_s": load_s, "memory_bytes": memory, "file_bytes": bank.path.stat().st_size, "windows_s": {}}
    rng = np.random.default_rng(0)
    for e in (32, 512):
        rows = rng.integers(0, len(sset.scenarios), (200, e))
        steps = rng.integers(0, min(300, frames_needed(cfg)), (200, e))  # the episode's part with targets
        bank.windows(rows[0], steps[0])
        t = time.perf_counter()
        for r, k in zip(rows, steps, strict=True):
            bank.windows(r, k)
        out["windows_s"][str(e)] = (time.perf_counter() - t) / len(rows)
    return out


def worktree(commit: str) -> Path:
    sha = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", commit], check=True, capture_output=True, text=True
    ).stdout.strip()
    path = Path(tempfile.gettempdir()) / f"bench-compare-{sha[:10]}"
    if not path.exists():
        subprocess.run(
            ["git", "-C", str(REPO), "worktree", "add", "--detach", str(path), sha], check=True, capture_output=True
        )
    return path


def run(tree: Path, root: Path, nice: int, fill: bool = False) -> dict:
    cmd = ["nice", "-n", str(nice), sys.executable, str(Path(__file__).resolve()), "--measure", str(root)]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    res = subprocess.run([*cmd, *(["--fill"] if fill else [])], check=True, capture_output=True, text=True, env=env)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", default="a76aebf")
    ap.add_argument("--after", default="worktree", help="a commit, or 'worktree': this checkout as it is")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scenarios", type=Path, help="scenario set (default: a fresh 2000-scenario four-way set)")
    ap.add_argument("--nice", type=int, default=5, help="nice level of every measuring process")
    ap.add_argument("--measure", type=Path, help=argparse.SUPPRESS)  # internal: one measuring process
    ap.add_argument("--fill", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.measure is not None:
        print(json.dumps(measure(args.measure, args.fill)))
        return 0

    root = args.scenarios
    if root is None:
        sys.path.insert(0, str(REPO))
        from generate.sampling import default_settings
        from generate.writer import generate_set

        root = generate_set(default_settings("four-way"), Path(tempfile.mkdtemp()) / "four-way")
    trees = {"before": worktree(args.before), "after": REPO if args.after == "worktree" else worktree(args.after)}
    for name, tree in trees.items():
        print(f"{name}: filled in {run(tree, root, args.nice, fill=True)['fill_s']:.1f} s", file=sys.stderr)
    runs: dict[str, list[dict]] = {k: [] for k in trees}
    for r in range(args.repeats):
        for name, tree in trees.items():
            runs[name].append(run(tree, root, args.nice))
            print(f"repeat {r + 1}/{args.repeats} {name}: {runs[name][-1]}", file=sys.stderr, flush=True)
    print(
        f"cores={os.cpu_count()} load={os.getloadavg()[0]:.1f} repeats={args.repeats} nice={args.nice} "
        f"before={args.before} after={args.after} set={root}"
    )
    med = {
        k: {
            "file MB": statistics.median(x["file_bytes"] for x in v) / 1e6,
            "memory MB": statistics.median(x["memory_bytes"] for x in v) / 1e6,
            "load s": statistics.median(x["load_s"] for x in v),
            "windows E=32 us": statistics.median(x["windows_s"]["32"] for x in v) * 1e6,
            "windows E=512 us": statistics.median(x["windows_s"]["512"] for x in v) * 1e6,
        }
        for k, v in runs.items()
    }
    print(f"{'(medians)':<18} {'before':>10} {'after':>10} {'after/before':>13}")
    for row in med["before"]:
        b, a = med["before"][row], med["after"][row]
        print(f"{row:<18} {b:>10.3f} {a:>10.3f} {a / b:>12.3f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
