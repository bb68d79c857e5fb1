"""``junction generate`` and ``junction info``."""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

from generate.sampling import PAPER_COUNTS, default_settings
from generate.scenario import VType, load_scenario_set
from generate.writer import generate_set
from sumo_net.errors import UsageError


def _targets(text: str) -> tuple[int, int]:
    try:
        lo, sep, hi = text.partition("-")
        lo_i = int(lo)
        hi_i = int(hi) if sep else lo_i  # "3" means 3-3, but "3-" is malformed
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected MIN-MAX (e.g. 1-5), got {text!r}") from None
    return lo_i, hi_i


def _speeds(text: str) -> tuple[float, float]:
    try:
        lo, sep, hi = text.partition("-")
        lo_f = float(lo)
        hi_f = float(hi) if sep else lo_f
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected MIN-MAX in m/s (e.g. 5-10; 0: at rest), got {text!r}") from None
    return lo_f, hi_f


def add_parsers(sub: argparse._SubParsersAction) -> None:
    g = sub.add_parser("generate", help="sample a scenario set (paper section V-A)")
    g.add_argument("--layout", choices=sorted(PAPER_COUNTS), default="four-way")
    g.add_argument("--count", type=int, help="number of scenarios (default: the paper's 2000 / 544)")
    g.add_argument("--seed", type=int, default=0, help="seed of the sampler, >= 0")
    g.add_argument("--out", type=Path, help="output directory (default: scenarios/LAYOUT)")
    g.add_argument("--test-fraction", type=float, help="share in the test split (default: the paper's)")
    g.add_argument(
        "--targets", type=_targets, help="MIN-MAX targets per scenario, at most 5 (default: one per other arm)"
    )
    g.add_argument(
        "--ego-speed",
        type=_speeds,
        metavar="MIN-MAX",
        help="the ego's start speed [m/s], uniform (default: 0 = at rest for the four-way, as the paper; "
        "5-10 for the T-junction, whose egos start moving)",
    )
    g.add_argument(
        "--target-motion",
        choices=("sumo", "constant"),
        default="sumo",
        help="sumo (default): targets are SUMO drivers (accelerate to the limit, follow, yield); constant: each "
        "keeps its start speed along its route, blind to other traffic, as CommonRoad's hand-crafted obstacles",
    )
    g.add_argument(
        "--force",
        action="store_true",
        help="replace an existing scenario set (a directory with manifest.json); a file or any other "
        "non-empty directory is always refused",
    )
    g.set_defaults(func=run_generate)
    c = sub.add_parser(
        "import-commonroad",
        help="CommonRoad 2020a scenarios (e.g. ZAM_Tjunction, the paper's T-junction) as a scenario set",
        description="Read CommonRoad 2020a XML files (files or directories of them; all of one map) with "
        "commonroad-io and write a scenario set that every other command uses like a generated one. "
        "CommonRoad publishes its scenarios at https://commonroad.in.tum.de/scenarios.",
    )
    c.add_argument("sources", nargs="+", type=Path, metavar="FILE_OR_DIR")
    c.add_argument("--out", type=Path, required=True, help="output directory of the set")
    c.add_argument("--train", type=int, help="scenarios in the train split (default: 70 %%; the paper: 380 of 544)")
    c.add_argument("--seed", type=int, default=0, help="seed of the split's permutation (default 0)")
    c.add_argument("--name", help="the layout's name (default: from the map, e.g. zam-tjunction)")
    c.add_argument("--force", action="store_true", help="replace an existing scenario set")
    c.set_defaults(func=run_import)
    i = sub.add_parser("info", help="summarise a scenario set")
    i.add_argument("dir", type=Path)
    i.set_defaults(func=run_info)


def run_import(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from generate.commonroad import import_set

    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    out = import_set(
        args.sources,
        args.out,
        n_train=args.train,
        seed=args.seed,
        kind=args.name,
        force=args.force,
        progress=lambda it, total: tqdm(it, total=total, desc="import", unit="file"),
    )
    sset = load_scenario_set(out)
    n_train = len(sset.split("train"))
    print(
        f"wrote {len(sset.scenarios)} {sset.layout.kind} scenarios ({n_train} train, "
        f"{len(sset.scenarios) - n_train} test, split seed {args.seed}) to {out}"
    )
    return 0


def run_generate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    try:
        settings = default_settings(
            args.layout,
            count=args.count,
            seed=args.seed,
            test_fraction=args.test_fraction,
            targets=args.targets,
            ego_speed=args.ego_speed,
            vtype=VType(constant_speed=True) if args.target_motion == "constant" else None,
        )
    except ValueError as exc:  # the sampler's checks of --count, --seed, --test-fraction, --targets, --ego-speed
        raise UsageError(str(exc)) from None
    out = args.out or Path("scenarios") / args.layout
    generate_set(settings, out, force=args.force, progress=lambda it: tqdm(it, desc=f"{args.layout}", unit="scenario"))
    n_train = settings.count - settings.n_test
    print(f"wrote {settings.count} scenarios ({n_train} train / {settings.n_test} test) to {out}")
    return 0


def run_info(args: argparse.Namespace) -> int:
    sset = load_scenario_set(args.dir)
    print(f"{args.dir}: {sset.layout.kind}, {len(sset.scenarios)} scenarios, seed {sset.settings.get('seed')}")
    for split in ("train", "test"):
        scs = sset.split(split)
        if not scs:
            print(f"  {split}: 0")
            continue
        goals = collections.Counter(s.goal.direction for s in scs)
        ntargets = collections.Counter(len(s.targets) for s in scs)
        speeds = [t.depart_speed for s in scs for t in s.targets]
        print(f"  {split}: {len(scs)} scenarios")
        print("    goal directions: " + ", ".join(f"{k} {v}" for k, v in sorted(goals.items())))
        print("    targets per scenario: " + ", ".join(f"{k}: {v}" for k, v in sorted(ntargets.items())))
        if speeds:
            print(f"    target speeds: {min(speeds):.2f} .. {max(speeds):.2f} m/s")
        v0 = [s.ego.speed for s in scs]
        print(f"    ego start speeds: {min(v0):.2f} .. {max(v0):.2f} m/s" if max(v0) > 0 else "    egos start at rest")
        ego = [s.ego.s for s in scs]
        print(f"    ego start (arc length on its lane): {min(ego):.1f} .. {max(ego):.1f} m")
    return 0
