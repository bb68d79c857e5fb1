"""Paired forks of a curriculum-1 run across one phase change (issue 12, the phase-change dips).

A run resumed from its checkpoint repeats itself exactly (checked: a fork of the table's four-way
curriculum 1 seed 1 from iteration 365 wrote the same train success as the table run for 40
iterations). So a change of setting can be measured on the phase change alone, paired, at the cost
of ~25 iterations per arm instead of a whole run: snapshot the run's checkpoint a few iterations
before a change, resume a copy of it unchanged (the arm ``hard``) and one copy per variant (e.g.
``--set c1_ramp=8``), stop both some iterations after the change, and compare their dips.

    # wait for the live run's checkpoints at 110, 230, ... and copy each (the run is not disturbed)
    python experiments/fork_phase_change.py snap reproduce/runs/t-junction_c1_seed1 \\
        --at 110,230,350,470 --out /work/data/forks
    # resume a copy unchanged and one with the ramp, each to iteration 135 (its budget unchanged)
    python experiments/fork_phase_change.py fork /work/data/forks/t-junction_c1_seed1_at110 --stop 135
    python experiments/fork_phase_change.py fork /work/data/forks/t-junction_c1_seed1_at110 \\
        --arm ramp8 --set c1_ramp=8 --stop 135
    python experiments/fork_phase_change.py report /work/data/forks

The dip is :func:`phase_dips.dip` (the mean train success of the 3 iterations before the change
minus the least of the 10 after it, points); ``from start`` counts its 3 iterations before the
first row where the arms differ, where a ramp begins. Forks train at ``nice 10`` with 1 torch thread.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import signal
import subprocess
import time
from pathlib import Path

from phase_dips import dip  # a sibling script: python puts experiments/ on the path

from train.checkpoint import CheckpointError, checkpoint_dir, read_state
from train.config import TrainConfig
from train.overrides import apply_overrides, parse_overrides

RUN_FILES = ("config.json", "run.json", "progress.csv")


def _rows(run: Path) -> list[dict]:
    path = run / "progress.csv"
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def snap(run: Path, targets: list[int], out: Path, poll: float) -> int:
    """Copy ``run``'s checkpoint (and its config, run.json, progress.csv) when it reaches each target."""
    out.mkdir(parents=True, exist_ok=True)
    todo = sorted(targets)
    while todo:
        try:
            it = read_state(run)["iteration"]
        except CheckpointError:
            it = -1  # no checkpoint yet, or a swap in progress
        if it in todo:
            dest = out / f"{run.name}_at{it}"
            tmp = dest.with_name(dest.name + ".tmp")
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            shutil.copytree(checkpoint_dir(run), tmp / "checkpoint")
            for name in RUN_FILES:
                shutil.copy2(run / name, tmp / name)
            try:
                if read_state(tmp)["iteration"] != it:
                    raise CheckpointError("the checkpoint moved on while it was copied")
            except CheckpointError as exc:  # copied mid-swap: try again at the next poll
                print(f"retrying {dest}: {exc}", flush=True)
                shutil.rmtree(tmp)
                continue
            shutil.rmtree(dest, ignore_errors=True)
            tmp.rename(dest)
            print(f"snapshot {dest} (iteration {it})", flush=True)
            todo.remove(it)
        skipped = [t for t in todo if t < it]
        for t in skipped:
            print(f"missed iteration {t} of {run} (its checkpoint is at {it})", flush=True)
            todo.remove(t)
        if (run / "COMPLETE").exists() and todo:
            print(f"{run} finished before iterations {todo}", flush=True)
            return 1
        if todo:
            time.sleep(poll)
    return 0


def fork(snapshot: Path, arm: str, sets: list[str], stop: int, poll: float) -> int:
    """Resume a copy of ``snapshot`` with ``sets`` applied (same budget) until ``stop`` iterations."""
    dest = snapshot.with_name(f"{snapshot.name}-{arm}")
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(snapshot, dest)
    cfg = TrainConfig.load(dest / "config.json")
    if sets:
        cfg = apply_overrides(cfg, parse_overrides(sets))
    cfg.save(dest / "config.json")
    (dest / "fork.json").write_text(json.dumps({"snapshot": str(snapshot), "arm": arm, "set": sets}) + "\n")
    cmd = [
        "nice",
        "-n",
        "10",
        shutil.which("junction") or "junction",
        "train",
        "--resume",
        str(dest),
        "--threads",
        "1",
        "--no-progress",
    ]
    with (dest.with_suffix(".log")).open("w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        while proc.poll() is None:
            if len(_rows(dest)) >= stop:
                proc.send_signal(signal.SIGTERM)  # a graceful stop: the iteration ends, a checkpoint is saved
                proc.wait()
                break
            time.sleep(poll)
    print(f"{dest}: stopped at {len(_rows(dest))} iterations (exit {proc.returncode})", flush=True)
    return 0 if len(_rows(dest)) >= stop else 1


def report(root: Path, markdown: bool = False) -> int:
    """For every snapshot under ``root``: each arm's dip at the phase change after the snapshot
    (``markdown``: as rows of a table, run | change | arm | dip | from start | before | after)."""
    snapshots = [p for p in root.iterdir() if p.is_dir() and p.name.split("_at")[-1].isdigit()]
    for snapshot in sorted(snapshots):
        arms = sorted(p for p in root.glob(f"{snapshot.name}-*") if p.is_dir())
        if not arms:
            continue
        start = read_state(snapshot)["iteration"]
        table = {a.name[len(snapshot.name) + 1 :]: _rows(a) for a in arms}
        rates = {
            k: [float(r["success_rate"]) if r["success_rate"] not in ("", "nan") else None for r in v]
            for k, v in table.items()
        }
        phases = next(iter(table.values()))
        change = next((i for i in range(start, len(phases)) if phases[i]["phase"] != phases[i - 1]["phase"]), None)
        if change is None:
            if not markdown:
                print(f"{snapshot.name}: no phase change in the forks yet")
            continue
        n = min(len(r) for r in rates.values())
        differ = next((i for i in range(start, n) if len({str(r[i]) for r in rates.values()}) > 1), change)
        if not markdown:
            print(f"{snapshot.name}: phase change at iteration {change + 1}, arms differ from {differ + 1}")
        for name, rate in rates.items():
            after = [x for x in rate[change : change + 10] if x is not None]
            if len(rate) < change + 10 or not after:
                print(f"  {name:>10}: too few iterations after the change ({len(rate)})")
                continue
            before = [x for x in rate[differ - 3 : differ] if x is not None]
            whole = 100 * (sum(before) / len(before) - min(after))
            ten = [x for x in rate[differ - 10 : differ] if x is not None]
            if markdown:
                cells = (f"{dip(rate, change):.1f}", f"{whole:.1f}", f"{100 * sum(ten) / len(ten):.1f}")
                run = snapshot.name.rsplit("_at", 1)[0]
                mean_after = 100 * sum(after) / len(after)
                label = f"{run}, change at {change + 1} (fork from {start})"
                print(f"| {label} | {name} | " + " | ".join(cells) + f" | {mean_after:.1f} |")
                continue
            print(
                f"  {name:>10}: dip {dip(rate, change):5.1f}  from start {whole:5.1f}  "
                f"mean of the 10 before the arms differ {100 * sum(ten) / len(ten):5.1f} %, "
                f"of the 10 after the change {100 * sum(after) / len(after):5.1f} %"
            )
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("snap", help="copy a live run's checkpoint at given iterations")
    s.add_argument("run", type=Path)
    s.add_argument("--at", required=True, help="comma-separated checkpoint iterations")
    s.add_argument("--out", type=Path, required=True)
    f = sub.add_parser("fork", help="resume a copy of a snapshot, with overrides, to --stop iterations")
    f.add_argument("snapshot", type=Path)
    f.add_argument("--arm", default="hard")
    f.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    f.add_argument("--stop", type=int, required=True, help="stop once progress.csv has this many rows")
    r = sub.add_parser("report", help="the dips of every arm of every snapshot under a directory")
    r.add_argument("root", type=Path)
    r.add_argument("--markdown", action="store_true", help="print rows of a markdown table")
    for p in (s, f):
        p.add_argument("--poll", type=float, default=5.0, help="seconds between looks")
    args = ap.parse_args(argv)
    if args.cmd == "snap":
        return snap(args.run, [int(x) for x in args.at.split(",")], args.out, args.poll)
    if args.cmd == "fork":
        return fork(args.snapshot, args.arm, args.set, args.stop, args.poll)
    return report(args.root, args.markdown)


if __name__ == "__main__":
    raise SystemExit(main())
