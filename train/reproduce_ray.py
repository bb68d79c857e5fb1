"""The Ray side of ``junction reproduce``: start or join Ray, submit the tasks, report progress.

Only work that is missing is submitted: a run holding ``COMPLETE`` gets no training task, and a
policy whose report matches its iteration and scenario set gets no evaluation task. Each
training task asks for ``--cpus-per-run`` CPUs and uses as many torch threads; evaluations and
the TTC / random baselines ask for one CPU.
"""

from __future__ import annotations

import os
import sys
import time

from sumo_net.errors import JunctionError
from train.reproduce_tasks import EVAL_FILE, evaluate, train_run


class ClusterError(JunctionError, RuntimeError):
    """``--address`` names no reachable Ray cluster."""


def _check_reachable(address: str, timeout: float = 10.0) -> None:
    """Fail fast on a HOST:PORT where nothing listens (``ray.init`` would retry for many minutes)."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return  # "auto" or a form Ray resolves itself
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ClusterError(
            f"cannot join the Ray cluster at {address}: {exc} (is `ray start --head` running there?)"
        ) from None


def init_ray(args):
    import ray

    kw = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if args.address:
        _check_reachable(args.address)
        try:
            ray.init(address=args.address, **kw)
        except (ConnectionError, RuntimeError) as exc:
            detail = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
            hint = (
                " (a cluster with token authentication: set RAY_AUTH_MODE=token and the cluster's token, see README)"
                if "auth" in str(exc).lower() or "auth" in str(exc.__cause__).lower()
                else ""
            )
            raise ClusterError(f"cannot join the Ray cluster at {args.address}: {detail}{hint}") from None
    else:
        ray.init(num_cpus=args.cpus or os.cpu_count() or 1, **kw)
    return ray


def execute(args, runs: list, sets: dict, work: dict) -> tuple[dict, dict]:
    """Train and evaluate what ``work`` (:func:`train.reproduce.missing_work`) lists as missing;
    ({name: eval report}, {name: error}) when all tasks have ended."""
    from train.reproduce_tasks import pack_set

    reports, failures, pending = dict(work["reports"]), {}, {}
    todo_train, todo_eval, baselines = work["train"], work["eval"], work["baselines"]
    if not (todo_train or todo_eval or baselines):
        print(f"all {len(runs)} runs trained and evaluated; nothing to do")
        return reports, failures
    print(
        f"{len(todo_train)} run(s) to train, {len(todo_eval)} to evaluate, {len(baselines)} baseline "
        f"evaluation(s); starting Ray ...",
        flush=True,
    )
    ray = init_ray(args)
    try:
        blobs = {layout: ray.put(pack_set(root)) for layout, (root, _) in sets.items()}
        k, retries = args.cpus_per_run, args.retries
        train_task = ray.remote(train_run).options(num_cpus=k, max_retries=retries)
        eval_task = ray.remote(evaluate).options(num_cpus=1, max_retries=retries)
        trained = {}
        for run in todo_train:
            root, digest = sets[run.layout]
            trained[run.name] = train_task.remote(str(run.run_dir), str(root), digest, blobs[run.layout], k)
            pending[trained[run.name]] = ("train", run.name)
        for run in todo_eval:
            root, digest = sets[run.layout]
            ref = eval_task.remote(
                str(run.run_dir),
                str(root),
                digest,
                blobs[run.layout],
                str(run.run_dir / EVAL_FILE),
                trained.get(run.name),
            )
            pending[ref] = ("eval", run.name)
        for layout, name, out, env_config, policy_hash in baselines:
            root, digest = sets[layout]
            ref = eval_task.remote(name, str(root), digest, blobs[layout], str(out), None, env_config, policy_hash)
            pending[ref] = ("eval", f"{layout}_{name}")
        slots = max(1, int(ray.cluster_resources().get("CPU", 1) // k))
        _wait_all(ray, pending, reports, failures, runs, slots, args.progress_every)
    finally:
        ray.shutdown()
    return reports, failures


def _wait_all(ray, pending: dict, reports: dict, failures: dict, runs: list, slots: int, every: float) -> None:
    from train.reproduce_status import status_lines

    last = 0.0
    while pending:
        # short waits: Python runs a Ctrl-C's KeyboardInterrupt only between them
        ready, _ = ray.wait(list(pending), num_returns=1, timeout=min(1.0, max(0.1, every)))
        for ref in ready:
            kind, name = pending.pop(ref)
            try:
                result = ray.get(ref)
            except Exception as exc:  # a task's exception or a worker that died more often than --retries
                failures[name] = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
                continue
            if kind == "eval":
                reports[name] = result
                print(f"evaluated {name}: success {result['success_rate']:.2%} of {result['episodes']}", flush=True)
            else:
                print(f"trained {name}", flush=True)
        now = time.monotonic()
        if now - last >= every or not pending:
            evaluating = {n for kind, n in pending.values() if kind == "eval"}
            print(time.strftime("%H:%M:%S") + " progress:", flush=True)
            print("\n".join(status_lines(runs, evaluating, slots)), flush=True)
            last = now
    sys.stdout.flush()
