"""``junction select``: the run's best snapshot on a held-out split, CommonRoad-RL's ``best_model``.

CommonRoad-RL's ``train_model.py`` (the framework the paper customised) evaluates the agent every
``--eval-freq`` 10000 steps, deterministically, and keeps the best one as ``best_model.zip``, which its
``evaluate_model.py`` loads by default; the paper does not say which agent it tested. Its evaluation
environment is its *test* set. Ours may only be a split the test never sees: ``val`` (carved from the
train split; train on ``fit`` then) or another set's scenarios.

A run trained with ``--set snapshot_every=N`` keeps ``RUN/snapshots/itNNNN`` (copies of its checkpoint,
:func:`train.checkpoint.save_snapshot`). This command evaluates each snapshot from ``--from-iteration``
on (default: the start of the run's last fifth, curriculum 1's final phase with the default shares;
earlier curriculum-1 snapshots still rely on future states that the test does not give), through
``junction eval``'s own code, one report each under ``--out`` (kept: a second call reuses them, so a
killed selection continues). The best success rate wins, ties going to the later iteration.
``select.json`` lists every candidate and the choice; ``--export DEST`` writes the chosen snapshot as
an agent directory (:mod:`train.export`).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from sumo_net.errors import UsageError
from train.checkpoint import ALLOW_PICKLE_HELP

SELECT_SPLITS = ("val", "train", "fit")  # never test: choosing on it is tuning on it


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "select", help="evaluate a run's snapshots on a held-out split and pick the best (CommonRoad-RL's best_model)"
    )
    p.add_argument("run_dir", type=Path, help="run directory of `junction train --set snapshot_every=N`")
    p.add_argument("--scenarios", type=Path, required=True)
    p.add_argument(
        "--split",
        default="val",
        choices=SELECT_SPLITS,
        help="val (default: the run must have trained on fit), or train of another scenario set; never test",
    )
    p.add_argument("--from-iteration", type=int, help="first snapshot considered (default: the run's last fifth)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes per evaluation")
    p.add_argument("--out", type=Path, help="directory of the reports (default: RUN_DIR/select-SPLIT)")
    p.add_argument("--export", type=Path, help="write the chosen snapshot here as an agent directory")
    p.add_argument("--allow-pickle", action="store_true", help=ALLOW_PICKLE_HELP)
    p.set_defaults(func=run_select)


def snapshots(run_dir: Path) -> dict[int, Path]:
    """``{iteration: directory}`` of the run's complete snapshots."""
    from train.checkpoint import SNAPSHOTS

    found = {}
    for d in sorted((Path(run_dir) / SNAPSHOTS).glob("it[0-9]*")):
        if d.is_dir() and d.name[2:].isdigit() and (d / "checkpoint" / "state.json").exists():
            found[int(d.name[2:])] = d
    return found


def default_from(cfg) -> int:
    """The first iteration of a run's (``TrainConfig``) last phase share: its last fifth, curriculum 1's
    last phase with the default shares."""
    return math.ceil((1.0 - cfg.c1_phase_shares[-1]) * cfg.iterations)


def choose(candidates: list[dict]) -> dict:
    """The candidate with the highest ``success_rate``; ties go to the later ``iteration``."""
    return max(candidates, key=lambda c: (c["success_rate"], c["iteration"]))


def _check(args: argparse.Namespace) -> tuple[dict[int, Path], int, Path]:
    from generate.paths import check_output_dir
    from train.config import TrainConfig

    if not (args.run_dir / "config.json").exists():
        raise UsageError(f"{args.run_dir} is not a run directory (config.json missing)")
    cfg = TrainConfig.load(args.run_dir / "config.json")
    snaps = snapshots(args.run_dir)
    if not snaps:
        raise UsageError(
            f"{args.run_dir} has no snapshots in {args.run_dir / 'snapshots'} (train with --set snapshot_every=N)"
        )
    start = default_from(cfg) if args.from_iteration is None else args.from_iteration
    if start < 0:
        raise UsageError(f"--from-iteration must be >= 0, got {start}")
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    chosen = {i: d for i, d in snaps.items() if i >= start}
    if not chosen:
        raise UsageError(f"{args.run_dir}: no snapshot at or after iteration {start} (last: {max(snaps)})")
    if args.split == "val" and cfg.split != "fit":
        raise UsageError(
            f"{args.run_dir} trained on the whole train split, val included: selecting on val would "
            "choose on scenarios it trained on (train with --split fit, or select on another set)"
        )
    if args.export is not None:
        from train.export import is_agent_dir

        check_output_dir(args.export, what="--export")
        if args.export.exists() and any(args.export.iterdir()) and not is_agent_dir(args.export):
            raise UsageError(f"--export {args.export}: a non-empty directory, not an agent (it would be replaced)")
    out = args.out or args.run_dir / f"select-{args.split}"
    check_output_dir(out, what="--out")
    return chosen, start, out


def _reusable(report: Path, args: argparse.Namespace, iteration: int) -> dict | None:
    """The summary of an earlier evaluation of this snapshot on the same scenarios and split, whole;
    None (evaluate again) for a missing, damaged, partial or other request's report."""
    from train.report_io import ReportError, read_summary

    if not report.exists():
        return None
    try:
        summary = read_summary(report)
    except ReportError:
        return None
    wanted = {"scenarios": str(args.scenarios), "split": args.split, "complete": True, "iteration": iteration}
    return summary if all(summary.get(k) == v for k, v in wanted.items()) else None


def run_select(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from sumo_net.atomic import atomic_write
    from train.evaluate import run_eval
    from train.report_io import read_summary

    snaps, start, out = _check(args)
    out.mkdir(parents=True, exist_ok=True)
    candidates = []
    for it, snap in tqdm(sorted(snaps.items()), desc="snapshots", unit="snap", dynamic_ncols=True):
        report = out / f"it{it:04d}.json"
        summary = _reusable(report, args, it)
        if summary is None:
            ns = argparse.Namespace(
                run_dir=snap, policy=None, scenarios=args.scenarios, split=args.split, limit=None,
                workers=args.workers, seed=0, out=report, record=None, allow_pickle=args.allow_pickle,
            )  # fmt: skip
            run_eval(ns)
            summary = read_summary(report)
        by_goal = {g: sub["success_rate"] for g, sub in summary.get("by_goal", {}).items()}
        candidates.append(
            {"iteration": it, "success_rate": summary["success_rate"], "by_goal": by_goal, "report": report.name}
        )
    best = choose(candidates)
    result = {
        "run": str(args.run_dir),
        "scenarios": str(args.scenarios),
        "split": args.split,
        "from_iteration": start,
        "episodes": summary["episodes"],
        "chosen": best["iteration"],
        "candidates": candidates,
    }
    if args.export:
        from train.export import export_agent

        export_agent(snaps[best["iteration"]], args.export, allow_pickle=args.allow_pickle)
        result["exported"] = str(args.export)
    atomic_write(out / "select.json", json.dumps(result, indent=1) + "\n")
    last = candidates[-1]
    print(
        f"{args.run_dir} on {args.scenarios} [{args.split}], {len(candidates)} snapshots from iteration {start}: "
        f"best iteration {best['iteration']} ({best['success_rate']:.2%}); last {last['iteration']} "
        f"({last['success_rate']:.2%}); {out / 'select.json'}" + (f"; agent {args.export}" if args.export else "")
    )
    return 0
