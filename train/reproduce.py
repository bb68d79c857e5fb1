"""``junction reproduce``: the paper's whole table (methods x layouts x seeds) in one command, on Ray.

Why Ray core tasks and not Ray Tune: a run directory already is a resumable trial (config.json,
checkpoint/, progress.csv, COMPLETE), and ``junction train --resume`` already continues it. Tune
would keep a second copy of that state (its experiment checkpoint and trial dirs, restored with
``Tuner.restore``) that can disagree with ours, and its search/scheduler machinery is unused in a
fixed grid. A core task per run is idempotent instead: it resumes the run from its own checkpoint
and returns at once for a finished run, so a Ray retry (``max_retries``), a rerun after Ctrl-C or
``kill -9`` of the driver, or a reboot all take the same path. Evaluations are tasks that depend
on their run's training task. Ray does the scheduling: ``--cpus-per-run K`` is each training
task's ``num_cpus`` and its torch thread count.

Where it runs: ``ray.init(num_cpus=...)`` on this machine by default; ``--address`` joins a
cluster. Scenario sets travel with the tasks as Ray objects (a tar, unpacked once per node into
the node's cache and checked against the set's hash); the output directory must be one shared
path (the same on every node, e.g. NFS), because the runs write their directories there.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import shlex
import sys
from pathlib import Path

from env.task.curriculum import EVEN_KAPPA
from sumo_net import jsonio
from sumo_net.errors import JunctionError, UsageError
from train.config import (
    ADDED_SETTINGS,
    IMPORTED_LAYOUTS,
    PAPER_ITERATIONS,
    TrainConfig,
    added_settings_in,
    fill_added_settings,
)
from train.reproduce_status import Run
from train.table import METHODS

RECORD = "reproduce.json"


class ReproduceError(JunctionError, ValueError):
    """An output directory made by another command (other scenario sets, another config) or a damaged
    file in it; names the file."""


#: Run-config keys that reproduce sets from its own flags, not from ``--set``.
RESERVED = {"curriculum": "--methods", "seed": "--seeds", "iterations": "--iterations"}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="the paper's table: train, evaluate and tabulate every run, on Ray")
    p.add_argument("--layouts", default="four-way,t-junction", help="comma-separated (default: both)")
    p.add_argument("--methods", default=",".join(METHODS), help="comma-separated of none,c1,c2 (default: all)")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated (default: 0,1,2)")
    p.add_argument("--iterations", type=int, help="PPO iterations per run (default: the paper's 650 / 600)")
    p.add_argument("--out", type=Path, default=Path("reproduce"), help="output directory (default: reproduce)")
    p.add_argument(
        "--scenarios-root",
        type=Path,
        default=Path("scenarios"),
        help="scenario sets are ROOT/LAYOUT, generated with the paper's settings if missing",
    )
    p.add_argument("--scenarios", action="append", default=[], metavar="LAYOUT=DIR", help="use this set for LAYOUT")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override the run config, e.g. env.time_out=30 or ppo.batch_size=2048 (repeatable)",
    )
    p.add_argument("--address", help="join this Ray cluster ('auto': the one `ray start` made here)")
    p.add_argument("--cpus", type=int, help="CPUs of the local Ray (default: all cores; ignored with --address)")
    p.add_argument("--cpus-per-run", type=int, default=1, help="CPUs and torch threads per training run (default 1)")
    p.add_argument("--retries", type=int, default=3, help="Ray retries of a task whose worker died (default 3)")
    p.add_argument("--no-baselines", action="store_true", help="skip the TTC and random evaluations (no table rows)")
    p.add_argument("--export", type=Path, metavar="DIR", help="also write every run as a pickle-free agent to DIR")
    p.add_argument(
        "--table-only",
        action="store_true",
        help="train and evaluate nothing: tabulate the finished, evaluated runs and the baselines already "
        "computed, and list the rest as not in the table yet",
    )
    p.add_argument("--progress-every", type=float, default=30.0, help="seconds between progress reports")
    from train.checkpoint import ALLOW_PICKLE_HELP

    p.add_argument("--allow-pickle", action="store_true", help="resume, evaluate and export: " + ALLOW_PICKLE_HELP)
    p.set_defaults(func=run_reproduce)


def _csv(text: str, kind=str) -> list:
    return [kind(x.strip()) for x in text.split(",") if x.strip()]


def config_hash(cfg: TrainConfig) -> str:
    data = cfg.to_dict()
    # the whole batch (None) hashes as what tables stored before None meant it: the default 16384, which
    # was the whole batch wherever the batch had at most 16384 samples; above that, the whole batch is a
    # training no older table made, and hashes as its size
    n = cfg.ppo.samples_per_iteration
    if cfg.ppo.batch_size is None:
        data["ppo"]["batch_size"] = 16384 if n <= 16384 else n
    _drop_unset_added(data)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def _drop_unset_added(data: dict) -> None:
    """Remove from a config dict (or a part of one, such as ``{"env": ...}``) every setting of
    ``ADDED_SETTINGS`` still at its old value, so that hashes made before it existed hold."""
    for group, key, old in added_settings_in(data):
        if key in group and group[key] == old:
            del group[key]


def read_json(path: Path) -> dict:
    """A JSON object from ``path``; a missing or damaged file is an error naming it."""
    return jsonio.read_json(path, ReproduceError)


def _write_json(path: Path, data: dict) -> None:
    from train.table import write_if_changed

    write_if_changed(path, json.dumps(data, indent=2) + "\n")  # unchanged: bytes and mtime kept


def resolve_sets(args, layouts: list[str]) -> dict[str, tuple[Path, str]]:
    """{layout: (set dir, hash)}; default sets are generated with the paper's settings when missing."""
    from generate.sampling import default_settings, stale_default_set
    from generate.scenario import MANIFEST, load_scenario_set, scenario_set_hash
    from generate.writer import generate_set

    given = {}
    for text in args.scenarios:
        layout, sep, path = text.partition("=")
        if not sep or layout not in PAPER_ITERATIONS:
            raise UsageError(
                f"--scenarios expects LAYOUT=DIR with LAYOUT one of {sorted(PAPER_ITERATIONS)}, got {text!r}"
            )
        given[layout] = Path(path)
    sets = {}
    for layout in layouts:
        root = given.get(layout, args.scenarios_root / layout)
        if layout not in given and not (root / MANIFEST).exists() and layout in IMPORTED_LAYOUTS:
            raise UsageError(f"no {layout} scenario set in {root}: {IMPORTED_LAYOUTS[layout].format(root=root)}")
        if layout not in given and not (root / MANIFEST).exists():
            print(f"generating the paper's {layout} scenario set in {root} ...", file=sys.stderr, flush=True)
            generate_set(default_settings(layout), root, force=True)
        sset = load_scenario_set(root)
        if sset.layout.kind != layout:
            raise UsageError(f"{root} is a {sset.layout.kind} scenario set, not {layout}")
        if layout not in given and layout not in IMPORTED_LAYOUTS and (why := stale_default_set(root, layout)):
            raise UsageError(why.replace("as --scenarios", f"as --scenarios {layout}=DIR"))
        sets[layout] = (root.resolve(), scenario_set_hash(root))
    return sets


#: Settings that only one method reads, with that method and the value the setting held before its
#: default changed. A run of another method, and a table without that method, keep the old value, so
#: their stored configs and hashes still match: a changed default retrains only the method that reads it.
READ_BY_ONE_METHOD = {
    ("c1_ramp",): ("c1", ADDED_SETTINGS[("c1_ramp",)]),
    ("c2", "kappa"): ("c2", EVEN_KAPPA),
}


def _replaced(cfg, path: tuple[str, ...], value):
    """A copy of the frozen dataclass ``cfg`` with the field at the dotted ``path`` set to ``value``."""
    head, *rest = path
    return dataclasses.replace(cfg, **{head: _replaced(getattr(cfg, head), tuple(rest), value) if rest else value})


def _unread_at_old_values(cfg: TrainConfig, methods: list[str]) -> TrainConfig:
    """``cfg`` with each setting of :data:`READ_BY_ONE_METHOD` at its old value unless one of
    ``methods`` reads it: a run or table of the other methods then keeps the config and hash it had
    before that setting's default changed."""
    for path, (method, old) in READ_BY_ONE_METHOD.items():
        if method not in methods:
            cfg = _replaced(cfg, path, old)
    return cfg


def plan(args) -> tuple[list[Run], dict, TrainConfig]:
    """Every run of the grid, its resolved config and directory; checks against earlier records."""
    from train.overrides import apply_overrides, parse_overrides

    layouts, methods, seeds = _csv(args.layouts), _csv(args.methods), _csv(args.seeds, int)
    for name, values, allowed in (("layout", layouts, PAPER_ITERATIONS), ("method", methods, METHODS)):
        bad = [v for v in values if v not in allowed]
        if bad or not values:
            raise UsageError(f"unknown {name}(s) {bad or values}; choose from {', '.join(allowed)}")
    if not seeds:
        raise UsageError("--seeds is empty")
    if args.iterations is not None and args.iterations < 1:
        raise UsageError(f"--iterations must be >= 1, got {args.iterations}")
    if args.cpus_per_run < 1:
        raise UsageError(f"--cpus-per-run must be >= 1, got {args.cpus_per_run}")
    given = parse_overrides(args.overrides)
    for key in given:
        if key in RESERVED:
            raise UsageError(f"--set {key}: set by {RESERVED[key]}, not --set")
    base = _unread_at_old_values(apply_overrides(TrainConfig(), given), methods)
    runs = []
    # seed-major: Ray starts tasks in this order, so a table cut short holds every method and layout
    # for the first seeds rather than every seed of the first method
    for seed in seeds:
        for layout in layouts:
            iterations = args.iterations or PAPER_ITERATIONS[layout]
            for method in methods:
                cfg = dataclasses.replace(base, curriculum=method, seed=seed, iterations=iterations)
                cfg = _unread_at_old_values(cfg, [method])
                runs.append(Run(layout, method, seed, cfg, args.out / "runs" / f"{layout}_{method}_seed{seed}"))
    return runs, {"layouts": layouts, "methods": methods, "seeds": seeds}, base


def check_record(out: Path, sets: dict[str, tuple[Path, str]], base: TrainConfig, overrides: dict) -> dict:
    """Refuse an output directory made with other scenario sets or another base config; update its record."""
    path = out / RECORD
    record = read_json(path) if path.exists() else {"scenario_hashes": {}}
    if "config_hash" in record and record["config_hash"] != config_hash(base):
        was = " ".join(f"--set {k}={v}" for k, v in record.get("overrides", {}).items()) or "no --set"
        stored = record.get("config")
        diff = _differences(fill_added_settings(stored), base.to_dict()) if isinstance(stored, dict) else []
        if diff:
            detail = "; it differs in " + ", ".join(f"{k} (stored {a}, now {b})" for k, a, b in diff)
            detail += "; to continue it, " + " ".join(f"--set {k}={_set_text(json.loads(a))}" for k, a, _ in diff)
            detail += " (or use another --out)"
        else:
            detail = "; use another --out"
        raise ReproduceError(f"{path}: this directory was made with another run config ({was}){detail}")
    for layout, (root, digest) in sets.items():
        old = record["scenario_hashes"].get(layout)
        if old is not None and old != digest:
            raise ReproduceError(
                f"{path}: its {layout} runs trained on scenario set sha256 {old[:12]}, {root} is "
                f"{digest[:12]}; use another --out"
            )
    record["scenario_hashes"].update({k: d for k, (_, d) in sets.items()})
    record.update(config_hash=config_hash(base), overrides=overrides, config=base.to_dict())
    out.mkdir(parents=True, exist_ok=True)
    _write_json(path, record)
    return record


def _shown(path: Path) -> str:
    """``path`` (absolute) relative to the working directory where it lies below it, so that a table
    committed from one clone names ``scenarios/four-way``, not the clone's own location; else as is."""
    try:
        return path.relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return str(path)


def _set_text(value) -> str:
    """A stored JSON value as ``--set`` reads it (``true``, ``none``, ``2,5,10``)."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return ",".join(_set_text(v) for v in value)
    return str(value)


def _differences(stored: dict, now: dict, prefix: str = "") -> list[tuple[str, str, str]]:
    """``[("ppo.batch_size", "16384", "null")]``: the dotted fields whose values differ, with the
    stored and the current value in their JSON forms."""
    out = []
    for key in sorted(set(stored) | set(now)):
        a, b = stored.get(key), now.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{key}.")
        elif json.dumps(a) != json.dumps(b):
            out.append((f"{prefix}{key}", json.dumps(a), json.dumps(b)))
    return out


def prepare_run(run: Run, root: Path, digest: str) -> None:
    """Write a new run's config.json and run.json, or check an existing run's against them."""
    run.run_dir.mkdir(parents=True, exist_ok=True)
    cfg_file, info_file = run.run_dir / "config.json", run.run_dir / "run.json"
    if cfg_file.exists():
        if TrainConfig.load(cfg_file) != run.config:
            raise ReproduceError(f"{cfg_file}: differs from this command's config for the run; use another --out")
        info = read_json(info_file)
        if info.get("scenario_hash") != digest:
            raise ReproduceError(f"{info_file}: trained on another scenario set; use another --out")
        return
    _write_json(
        info_file,
        {"scenarios": str(root), "layout": run.layout, "scenario_hash": digest, "config_hash": config_hash(run.config)},
    )
    _write_json(cfg_file, run.config.to_dict())


def baseline_settings(name: str, base: TrainConfig, layout: str | None = None) -> tuple[dict, str]:
    """What a baseline's report depends on besides the scenarios: the runs' task (``base.env``, which
    the baseline drives on) and its own settings; and their hash, so that a changed TTC or task
    re-evaluates instead of reusing an old report."""
    import dataclasses as dc

    from train.ttc import ttc_config

    own = dc.asdict(ttc_config(layout)) if name == "ttc" else {"seed": 0}
    settings = {"env": base.env.to_dict()}
    _drop_unset_added(settings)  # as in config_hash: unset later settings keep old hashes
    settings[name] = own
    return settings, hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()


def _eval_done(out: Path, digest: str, iteration: int | None, policy_hash: str | None = None) -> dict | None:
    if not out.exists():
        return None
    report = read_json(out)
    report.pop("results", None)  # an old single-file report: the table reads the summary only
    same = report.get("scenario_hash") == digest and report.get("iteration") == iteration
    return report if same and report.get("policy_hash") == policy_hash else None


def missing_work(args, runs: list[Run], sets: dict, base: TrainConfig) -> dict:
    """What is left: runs to train, runs to evaluate, baselines to evaluate, and the reusable reports."""
    from train.callbacks import checkpoint_dir
    from train.reproduce_tasks import EVAL_FILE

    work = {
        "reports": {},
        "train": [r for r in runs if not (r.run_dir / "COMPLETE").exists()],
        "eval": [],
        "baselines": [],
    }
    for run in runs:
        state = checkpoint_dir(run.run_dir) / "state.json"
        done = None
        if run not in work["train"]:
            # a finished run's checkpoint may be deleted once its agent is exported (README): its
            # report then stands for it
            iteration = read_json(state)["iteration"] if state.exists() else run.config.iterations
            done = _eval_done(run.run_dir / EVAL_FILE, sets[run.layout][1], iteration)
            if done is None and not state.exists():
                raise ReproduceError(
                    f"{run.run_dir}: finished (COMPLETE) but has neither its checkpoint nor a current "
                    f"{EVAL_FILE} to evaluate or tabulate; restore the checkpoint (e.g. `git checkout -- "
                    f"{checkpoint_dir(run.run_dir)}`) or delete the run directory to train it again"
                )
        if done is None:
            work["eval"].append(run)
        else:
            work["reports"][run.name] = done
    for layout, (_, digest) in sets.items():
        for name in () if args.no_baselines else ("ttc", "random"):
            out = args.out / "baselines" / f"{layout}-{name}-test.json"
            settings, digest_p = baseline_settings(name, base, layout)
            done = _eval_done(out, digest, None, digest_p)
            if done is None:
                work["baselines"].append((layout, name, out, settings["env"], digest_p))
            else:
                work["reports"][f"{layout}_{name}"] = done
    return work


def run_reproduce(args: argparse.Namespace) -> int:
    from train.overrides import parse_overrides

    runs, grid, base = plan(args)
    try:
        sets = resolve_sets(args, grid["layouts"])
        check_record(args.out, sets, base, parse_overrides(args.overrides))
        for run in runs:
            prepare_run(run, *sets[run.layout])
        work = missing_work(args, runs, sets, base)  # a damaged report or checkpoint state fails here, by name
    except OSError as exc:  # the output directory cannot be made or written, a file in it cannot be read
        raise JunctionError(f"cannot set up {args.out}: {exc}") from None
    if not args.table_only:  # the log of commands that train or evaluate; --table-only's is in table.json
        with (args.out / "command.txt").open("a") as f:
            f.write(shlex.join(["junction", *sys.argv[1:]]) + "\n")
    if args.table_only:
        reports = work["reports"]
        pending = [r.name for r in runs if r.name not in reports]
        write_outputs(args, [r for r in runs if r.name in reports], grid, sets, reports, pending=pending)
        return 0
    from train.reproduce_ray import STOPPED_BY, execute

    try:
        reports, failures = execute(args, runs, sets, work)  # a ClusterError: one line, by the dispatcher
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (STOPPED_BY)
        terminated = bool(STOPPED_BY)
        print(
            f"junction reproduce: {'terminated' if terminated else 'interrupted'}; rerun the same command to "
            f"continue (runs resume from their checkpoints in {args.out / 'runs'})",
            file=sys.stderr,
        )
        return 143 if terminated else 130
    if failures:
        for name, err in failures.items():
            print(f"junction reproduce: error: {name} failed: {err}", file=sys.stderr)
        print(
            f"junction reproduce: {len(failures)} task(s) failed; rerun the same command to continue", file=sys.stderr
        )
        return 1
    write_outputs(args, runs, grid, sets, reports)
    return 0


def write_outputs(args, runs: list[Run], grid: dict, sets: dict, reports: dict, pending: list[str] = ()) -> None:
    """The table, its figures and (``--export``) the agents of ``runs``; ``pending``: the grid's
    runs not in the table yet (``--table-only``), named in it."""
    from train.table import build_table, plot_layout, write_table

    layouts = {}
    for layout in grid["layouts"]:
        by_method = {
            m: [
                {"seed": r.seed, "run_dir": str(r.run_dir), "report": reports[r.name]}
                for r in runs
                if r.layout == layout and r.method == m
            ]
            for m in grid["methods"]
        }
        by_method = {m: v for m, v in by_method.items() if v}  # --table-only: methods with a finished run
        layouts[layout] = {
            "runs": by_method,
            "baselines": {b: reports[f"{layout}_{b}"] for b in ("ttc", "random") if f"{layout}_{b}" in reports},
        }
    record = read_json(args.out / RECORD)
    meta = {
        **grid,
        "command": shlex.join(["junction", *sys.argv[1:]]),
        "overrides": record["overrides"],
        "iterations": {r.layout: r.config.iterations for r in runs},
        "scenarios": {lay: {"path": _shown(p), "sha256": d} for lay, (p, d) in sets.items()},
        "config_hash": record["config_hash"],
        "config": record["config"],
        "pending": list(pending),
    }
    table = build_table(layouts, meta)
    write_table(table, args.out)
    figures = []
    for layout in grid["layouts"]:
        figures += plot_layout(layout, table["layouts"][layout], layouts[layout]["runs"], args.out / "figures")
    print(
        f"wrote {args.out / 'table.md'}, {args.out / 'table.json'} and {len(figures)} figures in {args.out / 'figures'}"
    )
    if args.export:
        from train.export import export_or_keep

        kept = sum(
            not export_or_keep(
                r.run_dir,
                args.export / r.name,
                layout=r.layout,
                iterations=r.config.iterations,
                allow_pickle=args.allow_pickle,
            )
            for r in runs
        )
        kept_note = f" ({kept} kept: no checkpoint)" if kept else ""
        print(f"exported {len(runs) - kept} agents to {args.export}{kept_note}")
