"""CommonRoad import and env speed: seconds per imported file, the bank of an imported set (disk and
memory), and env steps/s on the imported ZAM set against a generated T-junction set, interleaved.

    python benchmarks/bench_commonroad.py [--files DIR_OR_TAR] [--t-junction DIR] [--repeats R]
        [--steps N] [--n-envs E]

``--files``: the CommonRoad files (a directory of XML or the ``.tar.xz`` of ``../shared/data/commonroad``,
the default). ``--t-junction``: a generated set (default: the paper's 544 T-junction scenarios,
generated into a temporary directory). Each repeat imports every file once (``generate.commonroad.
import_set``, its worker pool included) and then runs, in turn, ``--steps`` batched env steps of
``--n-envs`` envs (the training engine, random actions, resets included) on each set; the figures are
medians over the repeats, printed with the machine's core count. Compare the two sets by the ratio
within one run: machines differ by 3x.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DEFAULT_FILES = Path(__file__).resolve().parents[2] / "shared" / "data" / "commonroad" / "ZAM_Tjunction-1.tar.xz"


def array_bytes(obj) -> int:
    """Bytes of the NumPy arrays an object holds as attributes (the bank's memory)."""
    return sum(v.nbytes for v in vars(obj).values() if isinstance(v, np.ndarray))


def steps_per_second(root: Path, n_envs: int, steps: int, seed: int = 0) -> float:
    from env.task.config import EnvConfig
    from train.envs import make_vec_env

    venv = make_vec_env(root, n_envs, "none", EnvConfig(), split="train")
    venv.seed(seed)
    venv.reset()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps // n_envs, n_envs, 2)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        venv.step(a)
    dt = time.perf_counter() - t0
    venv.close()
    return actions.shape[0] * n_envs / dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--files", type=Path, default=DEFAULT_FILES, help="CommonRoad XML directory or .tar.xz")
    ap.add_argument("--t-junction", type=Path, help="a generated T-junction set (default: the paper's 544)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=32 * 400, help="env steps per set and repeat")
    ap.add_argument("--n-envs", type=int, default=32)
    args = ap.parse_args()
    if not args.files.exists():
        ap.error(f"--files: {args.files} does not exist (the ZAM set lies in ../shared/data/commonroad)")

    from env.adapters.adapter import effective_config
    from env.targets.trajectories import shared_bank
    from env.task.config import EnvConfig
    from generate.commonroad import import_set
    from generate.sampling import default_settings
    from generate.scenario import load_scenario_set
    from generate.writer import generate_set

    tmp = Path(tempfile.mkdtemp(prefix="bench-commonroad-"))
    src = args.files
    if src.is_file():
        with tarfile.open(src) as tar:
            tar.extractall(tmp / "xml", filter="data")
        src = tmp / "xml"
    n_files = sum(1 for _ in src.rglob("*.xml"))
    t_root = args.t_junction
    if t_root is None:
        t_root = tmp / "t-junction"
        generate_set(default_settings("t-junction"), t_root)

    per_file, zam_rates, t_rates = [], [], []
    zam = None
    for r in range(args.repeats):
        out = tmp / f"zam-{r}"
        t0 = time.perf_counter()
        zam = import_set([src], out, n_train=380, seed=0)
        per_file.append((time.perf_counter() - t0) / n_files)
        zam_rates.append(steps_per_second(zam, args.n_envs, args.steps, seed=r))
        t_rates.append(steps_per_second(t_root, args.n_envs, args.steps, seed=r))

    # the bank of the imported set: every row read from the tracks, written to its cache
    sset = load_scenario_set(zam)
    bank = shared_bank(sset, effective_config(EnvConfig(), sset))  # the set's 14.7 s episodes
    bank.fill(range(len(sset.scenarios)), save=True)
    disk = bank.path.stat().st_size if bank.path is not None and bank.path.exists() else 0
    set_bytes = sum(p.stat().st_size for p in Path(zam).rglob("*") if p.is_file() and ".cache" not in p.parts)

    zr, tr = statistics.median(zam_rates), statistics.median(t_rates)
    print(f"cores={os.cpu_count()} files={n_files} repeats={args.repeats} n_envs={args.n_envs} steps={args.steps}")
    print(
        f"import: {statistics.median(per_file) * 1e3:.1f} ms per file (median; repeats "
        f"{min(per_file) * 1e3:.1f}-{max(per_file) * 1e3:.1f}); the set on disk {set_bytes / 2**20:.1f} MiB"
    )
    print(f"bank of the imported set: {disk / 2**20:.1f} MiB on disk, {array_bytes(bank) / 2**20:.1f} MiB in memory")
    print(f"env steps/s, {args.n_envs} batched envs: ZAM {zr:,.0f}, generated T {tr:,.0f}, ratio ZAM/T {zr / tr:.2f}")
    print(
        f"  (per repeat: ZAM {', '.join(f'{v:,.0f}' for v in zam_rates)}; T {', '.join(f'{v:,.0f}' for v in t_rates)})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
