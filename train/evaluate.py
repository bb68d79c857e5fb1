"""``junction eval``: every scenario of a split once, deterministic policy, no future states.

Writes a small JSON report with the success rate, the breakdown by outcome and, for curriculum 2,
statistics of ``pred`` (the agent's confidence score), and the per-episode rows as JSONL beside it
(``X.json`` and ``X.episodes.jsonl``: :mod:`train.report_io`).
"""

from __future__ import annotations

import argparse
import collections
import json
import multiprocessing as mp
import shlex
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from env.task.termination import OUTCOMES
from sumo_net.errors import JunctionError, UsageError
from train.checkpoint import ALLOW_PICKLE_HELP
from train.report_io import rows_path, write_report

REPORT_OUTCOMES = OUTCOMES[1:]


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="success rate on a scenario split (a run, or --policy ttc|random)")
    p.add_argument("run_dir", nargs="?", type=Path, help="run directory of `junction train`")
    p.add_argument("--policy", choices=("ttc", "random"), help="a baseline instead of a run")
    p.add_argument("--scenarios", type=Path, required=True)
    p.add_argument(
        "--split",
        default="test",
        choices=("train", "test", "fit", "val"),
        help="test (default); val and fit are the two parts of the train split used for tuning",
    )
    p.add_argument(
        "--limit", type=int, help="only the first N >= 1 scenarios of the split (the report says complete: false)"
    )
    p.add_argument("--workers", type=int, default=1, help="parallel processes")
    p.add_argument("--seed", type=int, default=0, help="seed of the random policy")
    p.add_argument(
        "--out",
        type=Path,
        help="report JSON (default: eval-RUN-SPLIT.json or eval-POLICY-SPLIT.json in the working directory, "
        "RUN the run's or agent's directory name; never inside a run or agent directory unless --out says so); "
        "the per-episode rows go beside it, in X.episodes.jsonl",
    )
    p.add_argument("--record", type=Path, help="save every episode to this directory")
    p.add_argument(
        "--zero-shot",
        action="store_true",
        help="evaluate a run or agent on a set of another layout than the one it was trained on (the report "
        "names both)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="env.traffic=MODE",
        help="the target traffic to evaluate in: env.traffic=replay (the run's own, default) or env.traffic=reactive "
        "(targets answer the ego); the rest of the task is the run's",
    )
    p.add_argument("--allow-pickle", action="store_true", help=ALLOW_PICKLE_HELP)
    p.set_defaults(func=run_eval)


def evaluate_chunk(
    spec: str,
    scenarios: str,
    ids: list[str],
    seed: int = 0,
    record: str | None = None,
    env_config=None,
    allow_pickle: bool = False,
    traffic: str | None = None,
) -> list[dict]:
    """Run the scenarios ``ids`` once each with ``spec``'s policy; one result dict each.
    ``env_config`` (an ``EnvConfig``) is the task of the ``ttc`` and ``random`` baselines;
    ``allow_pickle``: see :class:`train.run_policy.RunPolicy`; ``traffic``: ``EnvConfig.traffic`` to
    evaluate in instead of the task's own."""
    import dataclasses

    import torch

    from train.policies import load_policy

    torch.set_num_threads(1)
    layout = None
    if spec == "ttc":  # its settings may be tuned for the layout
        from generate.scenario import load_scenario_set

        layout = load_scenario_set(scenarios).layout.kind
    policy, curriculum, config = load_policy(spec, seed, env_config, layout=layout, allow_pickle=allow_pickle)
    if traffic is not None:
        config = dataclasses.replace(config, traffic=traffic)
    return evaluate_policy(policy, curriculum, config, scenarios, ids, record)


def evaluate_policy(policy, curriculum: str, config, scenarios: str, ids: list[str], record: str | None = None):
    """Run the scenarios ``ids`` once each with ``policy`` (``predict(obs) -> (actions, _)`` on raw
    observations, as :func:`train.policies.load_policy` gives) on ``config``'s task; one result dict each."""
    from env.adapters.junction_env import JunctionEnv

    env = JunctionEnv(scenarios, split=None, curriculum=curriculum, evaluation=True, config=config)
    recorder = None
    if record:
        from env.playback.recording import EpisodeRecorder

        recorder = EpisodeRecorder(env, Path(record))
    results = []
    try:
        for sid in ids:
            obs, _ = (recorder or env).reset(options={"scenario": sid})
            total, steps, preds = 0.0, 0, []
            while True:
                action, _ = policy.predict(obs, deterministic=True)
                obs, reward, terminated, truncated, info = (recorder or env).step(np.asarray(action)[0])
                total += reward
                steps += 1
                if "pred" in info:
                    preds.append(info["pred"])
                if terminated or truncated:
                    break
            results.append(
                {
                    "scenario": sid,
                    "outcome": info.get("outcome", "time_out"),
                    "reward": round(total, 3),
                    "length": steps,
                    "mean_pred": float(np.mean(preds)) if preds else None,
                }
            )
    finally:
        env.close()
    return results


def summarize(results: list[dict]) -> dict:
    counts = collections.Counter(r["outcome"] for r in results)
    n = len(results)
    report = {
        "episodes": n,
        "success_rate": counts["goal"] / n if n else float("nan"),
        "outcomes": {o: counts.get(o, 0) for o in REPORT_OUTCOMES},
        "rates": {o: counts.get(o, 0) / n for o in REPORT_OUTCOMES} if n else {},
        "mean_reward": float(np.mean([r["reward"] for r in results])) if n else float("nan"),
        "mean_length": float(np.mean([r["length"] for r in results])) if n else float("nan"),
    }
    goals = sorted({r["goal"] for r in results if "goal" in r})
    if goals:  # a policy may master some goal directions and never try the others
        report["by_goal"] = {}
        for g in goals:
            sub = collections.Counter(r["outcome"] for r in results if r.get("goal") == g)
            m = sum(sub.values())
            report["by_goal"][g] = {
                "episodes": m,
                "success_rate": sub["goal"] / m,
                "outcomes": {o: sub.get(o, 0) for o in REPORT_OUTCOMES},
            }
    preds = [r["mean_pred"] for r in results if r["mean_pred"] is not None]
    if preds:
        report["pred"] = {
            "mean": float(np.mean(preds)),
            "std": float(np.std(preds)),
            "by_outcome": {
                o: float(np.mean([r["mean_pred"] for r in results if r["outcome"] == o]))
                for o in REPORT_OUTCOMES
                if counts.get(o)
            },
        }
    return report


def build_report(
    policy: str, scenarios, sset, split: str, split_size: int, results: list[dict], limit: int | None, command: str
) -> dict:
    """A ``junction eval`` report of ``results`` (each row gets its scenario's goal direction)."""
    direction = {s.id: s.goal.direction for s in sset.scenarios}
    for r in results:
        r["goal"] = direction[r["scenario"]]
    return {
        "policy": policy,
        "scenarios": str(scenarios),
        "layout": sset.layout.kind,
        "split": split,
        # a --limit run covers part of the split: plots label it partial
        "split_size": split_size,
        "complete": len(results) == split_size,
        "limit": limit,
        "command": command,
        **summarize(results),
        "results": results,
    }


def default_report(run_dir: Path | None, policy: str | None, split: str) -> Path:
    """The report of an eval without ``--out``: in the working directory, named after the run (or agent)
    directory and the split, ``eval-RUN-SPLIT.json`` (a baseline: ``eval-POLICY-SPLIT.json``). Never inside
    the run or agent directory: a file there would make an agent directory invalid for every later eval."""
    name = Path(run_dir).resolve().name if run_dir is not None else policy
    return Path(f"eval-{name}-{split}.json")


def _holds_a_run(cwd: Path, run_dir: Path | None) -> bool:
    """``cwd`` is, or lies inside, the evaluated directory, a run directory or an agent directory."""
    from train.export import is_agent_dir

    cwd = cwd.resolve()
    if run_dir is not None and cwd.is_relative_to(Path(run_dir).resolve()):
        return True
    return is_agent_dir(cwd) or ((cwd / "config.json").is_file() and (cwd / "checkpoint").is_dir())


def _check_request(args: argparse.Namespace, split: list[str]) -> Path:
    """Refuse, before any episode runs, what would give an empty or unwritable report; returns the
    report path."""
    from generate.paths import check_output_dir, check_output_file

    if args.limit is not None and args.limit < 1:
        raise UsageError(f"--limit must be >= 1, got {args.limit}")
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if not split:
        raise UsageError(
            f"split {args.split!r} of {args.scenarios} has no scenarios (was it generated with --test-fraction 0 or 1?)"
        )
    out = args.out or default_report(args.run_dir, args.policy, args.split)
    if args.out is None and _holds_a_run(Path.cwd(), args.run_dir):
        raise UsageError(
            f"the working directory {Path.cwd()} is a run or agent directory; eval writes there only when --out "
            f"says so (give --out, or run it from another directory)"
        )
    check_output_file(out, what="--out")
    check_output_file(rows_path(out), what="--out's episode rows")
    if args.record:
        check_output_dir(args.record, what="--record")
    return out


def eval_traffic(overrides: list[str]) -> str | None:
    """The traffic mode ``junction eval --set`` asks for (None: the task's own); only ``env.traffic``
    can be set, since the rest of the task is the run's."""
    from env.task.config import TRAFFIC

    traffic = None
    for item in overrides:
        key, sep, value = item.partition("=")
        if key.strip() != "env.traffic" or not sep:
            raise UsageError(
                f"eval --set {item!r}: only env.traffic=replay|reactive can be set (the task is the run's)"
            )
        if value.strip() not in TRAFFIC:
            raise UsageError(f"eval --set {item!r}: env.traffic must be one of {', '.join(TRAFFIC)}")
        traffic = value.strip()
    return traffic


def _trained_layout(path: Path) -> str | None:
    """The layout in a run's (or agent's) ``run.json``; None without the file."""
    if not path.exists():
        return None
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        layout = info.get("layout")
    except (OSError, UnicodeDecodeError, ValueError, AttributeError) as exc:
        raise UsageError(f"{path}: unreadable run.json ({type(exc).__name__}: {exc})") from None
    if layout is not None and not isinstance(layout, str):
        raise UsageError(f"{path}: 'layout' must be a layout name, got {layout!r}")
    return layout


def run_eval(args: argparse.Namespace) -> int:
    from generate.scenario import load_scenario_set

    if (args.run_dir is None) == (args.policy is None):
        raise UsageError("give either RUN_DIR or --policy ttc|random")
    spec = args.policy or str(args.run_dir)
    allow_pickle = bool(getattr(args, "allow_pickle", False))
    traffic = eval_traffic(getattr(args, "overrides", []))
    snapshot = None
    try:
        sset = load_scenario_set(args.scenarios)
        if args.run_dir is not None:
            import tempfile

            from train.policies import load_policy, snapshot_run

            snapshot = tempfile.TemporaryDirectory(prefix="eval-run-")
            spec = str(snapshot_run(args.run_dir, Path(snapshot.name) / "run"))
            try:  # fail early, with a clear message naming the run's own file, on a bad run dir
                run_policy = load_policy(spec, allow_pickle=allow_pickle)[0]
            except JunctionError as exc:
                raise type(exc)(str(exc).replace(spec, str(args.run_dir))) from None
            trained = _trained_layout(args.run_dir / "run.json")
            if trained and trained != sset.layout.kind and not getattr(args, "zero_shot", False):
                raise UsageError(
                    f"{args.run_dir} was trained on {trained} scenarios, {args.scenarios} is {sset.layout.kind} "
                    "(--zero-shot evaluates it there anyway)"
                )
        split = [s.id for s in sset.split(args.split)]
        out = _check_request(args, split)
    except BaseException as exc:
        if snapshot is not None:
            snapshot.cleanup()
        if isinstance(exc, FileNotFoundError):  # train.policies: a run directory without its model files
            raise UsageError(str(exc)) from None
        raise
    ids = split[: args.limit]
    workers = max(1, min(args.workers, len(ids)))
    chunks = [ids[i::workers] for i in range(workers)]
    record = str(args.record) if args.record else None
    if workers == 1:
        results = evaluate_chunk(
            spec, str(args.scenarios), ids, args.seed, record, allow_pickle=allow_pickle, traffic=traffic
        )
    else:
        ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            futures = [
                pool.submit(
                    evaluate_chunk, spec, str(args.scenarios), c, args.seed + i, record, None, allow_pickle, traffic
                )
                for i, c in enumerate(chunks)
            ]
            results = [r for f in futures for r in f.result()]
        order = {sid: i for i, sid in enumerate(ids)}
        results.sort(key=lambda r: order[r["scenario"]])
    if snapshot is not None:
        snapshot.cleanup()
    policy = str(args.run_dir) if args.run_dir else spec
    command = shlex.join(["junction", *sys.argv[1:]])
    report = build_report(policy, args.scenarios, sset, args.split, len(split), results, args.limit, command)
    if args.run_dir is not None:
        report["curriculum"] = run_policy.curriculum
        if trained and trained != sset.layout.kind:
            report["trained_on"] = trained  # --zero-shot
        report["iteration"] = run_policy.state["iteration"]
        report["traffic"] = traffic or run_policy.config.env.traffic
    else:
        report["curriculum"] = args.policy
        report["traffic"] = traffic or "replay"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_report(out, report)  # the summary and X.episodes.jsonl
    o = report["outcomes"]
    print(
        f"{report['policy']} on {args.scenarios} [{args.split}]: success {report['success_rate']:.2%} of "
        f"{len(results)} ("
        + ", ".join(f"{k} {v}" for k, v in o.items())
        + ")"
        + (f", {report['traffic']} traffic" if report["traffic"] != "replay" else "")
        + f"; report {out}"
    )
    for g, sub in report.get("by_goal", {}).items():
        failures = ", ".join(f"{k} {v}" for k, v in sub["outcomes"].items() if k != "goal" and v)
        detail = f" ({failures})" if failures else ""
        print(f"  goal {g}: success {sub['success_rate']:.2%} of {sub['episodes']}{detail}")
    if "pred" in report:
        print(f"  pred (confidence): mean {report['pred']['mean']:.3f}, std {report['pred']['std']:.3f}")
    return 0
