"""Wall time of ``junction generate`` for the paper's default sets, median over repeats.

    python benchmarks/bench_generate.py [--layout four-way t-junction] [--repeats 5] [--count N]

Each repeat runs the installed CLI (``python -m train.cli generate ... --force``) in a fresh
process into a temporary directory, so the figure includes Python's start-up and the imports, as a
user sees it. Layouts are interleaved within a repeat so that load from elsewhere falls on both
alike. Prints the machine's core count, every repeat, and the median per layout. The paper's
sets are 2000 four-way and 544 T-junction scenarios (``--count`` overrides both).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_COUNT = {"four-way": 2000, "t-junction": 544}


def run_once(layout: str, count: int, out: Path) -> float:
    """Seconds for one ``junction generate`` into ``out`` (replaced), failing loudly on an error."""
    cmd = [sys.executable, "-m", "train.cli", "generate", "--layout", layout, "--count", str(count)]
    cmd += ["--out", str(out), "--force"]
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"junction generate --layout {layout} failed (rc {proc.returncode}):\n{proc.stderr}")
    return elapsed


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--layout", nargs="+", default=["four-way", "t-junction"], choices=sorted(DEFAULT_COUNT))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--count", type=int, default=None, help="scenarios per set (default: the paper's)")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    print(f"cores={os.cpu_count()} repeats={args.repeats}")
    times: dict[str, list[float]] = {layout: [] for layout in args.layout}
    with tempfile.TemporaryDirectory(prefix="bench_generate_") as tmp:
        for r in range(args.repeats):
            for layout in args.layout:
                count = args.count or DEFAULT_COUNT[layout]
                t = run_once(layout, count, Path(tmp) / layout)
                times[layout].append(t)
                print(f"  repeat {r + 1}: {layout} x {count}: {t:.2f} s", flush=True)
    for layout, ts in times.items():
        count = args.count or DEFAULT_COUNT[layout]
        print(f"{layout} x {count}: median {statistics.median(ts):.2f} s (min {min(ts):.2f}, max {max(ts):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
