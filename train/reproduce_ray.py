"""The Ray side of ``junction reproduce``: start or join Ray, submit the tasks, report progress.

Only work that is missing is submitted: a run holding ``COMPLETE`` gets no training task, and a
policy whose report matches its iteration and scenario set gets no evaluation task. Each
training task asks for ``--cpus-per-run`` CPUs and uses as many torch threads; evaluations and
the TTC / random baselines ask for one CPU and go to Ray before any further training (:class:`Queue`).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from sumo_net.errors import JunctionError
from train.reproduce_tasks import EVAL_FILE, evaluate, train_run


class ClusterError(JunctionError, RuntimeError):
    """``--address`` names no reachable Ray cluster."""


#: the signals that stopped :func:`execute` (SIGTERM); Ray's waits may re-raise a handler's
#: exception as a plain KeyboardInterrupt, so the cause is kept here
STOPPED_BY: list[int] = []


def _on_sigterm(signum, frame) -> None:
    """SIGTERM stops the table as Ctrl-C does (:func:`stop_gracefully`)."""
    STOPPED_BY.append(signum)
    raise KeyboardInterrupt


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
        # Ray runs its workers at nice 15 by default (ray-project/ray#24928): next to any other busy
        # process they starve (4 % of a core measured here against two `junction train` jobs), so a
        # reproduce would crawl where `junction train` does not. The cluster we start runs them at
        # the driver's priority; set RAY_worker_niceness yourself to choose another.
        os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(num_cpus=args.cpus or os.cpu_count() or 1, **kw)
    return ray


def execute(args, runs: list, sets: dict, work: dict) -> tuple[dict, dict]:
    """Train and evaluate what ``work`` (:func:`train.reproduce.missing_work`) lists as missing;
    ({name: eval report}, {name: error}) when all tasks have ended."""
    from train.reproduce_tasks import pack_set

    reports, failures = dict(work["reports"]), {}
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
    previous = None
    try:
        STOPPED_BY.clear()
        previous = signal.signal(signal.SIGTERM, _on_sigterm)  # after ray.init, which sets its own
        blobs = {layout: ray.put(pack_set(root)) for layout, (root, _) in sets.items()}
        k, retries = args.cpus_per_run, args.retries
        allow_pickle = bool(getattr(args, "allow_pickle", False))
        train_task = ray.remote(train_run).options(num_cpus=k, max_retries=retries)
        eval_task = ray.remote(evaluate).options(num_cpus=1, max_retries=retries)

        def run_eval(run) -> Task:
            root, digest = sets[run.layout]
            args_ = (str(run.run_dir), str(root), digest, blobs[run.layout], str(run.run_dir / EVAL_FILE))
            args_ += (None, None, None, allow_pickle)
            return Task("eval", run.name, 1, lambda: eval_task.remote(*args_))

        def baseline_eval(layout, name, out, env_config, policy_hash) -> Task:
            root, digest = sets[layout]
            args_ = (name, str(root), digest, blobs[layout], str(out), None, env_config, policy_hash)
            return Task("eval", f"{layout}_{name}", 1, lambda: eval_task.remote(*args_))

        def run_train(run) -> Task:
            root, digest = sets[run.layout]
            args_ = (str(run.run_dir), str(root), digest, blobs[run.layout], k, allow_pickle)
            return Task("train", run.name, k, lambda: train_task.remote(*args_))

        training = {run.name for run in todo_train}
        queue = Queue(
            evals=[run_eval(r) for r in todo_eval if r.name not in training] + [baseline_eval(*b) for b in baselines],
            trainings=[run_train(r) for r in todo_train],
            after_training={r.name: run_eval(r) for r in todo_eval if r.name in training},
            cpus=lambda: ray.cluster_resources().get("CPU", 0.0),  # read at every hand-out: nodes may join
        )
        slots = max(1, int(queue.cpus() // k))
        try:
            _wait_all(ray, queue, reports, failures, runs, slots, args.progress_every)
        except KeyboardInterrupt:
            stop_gracefully(ray, queue, runs)
            raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        ray.shutdown()
    return reports, failures


#: seconds a stopping driver waits for its trainings to save their checkpoints
STOP_GRACE = 180.0


def stop_gracefully(ray, queue: Queue, runs: list, grace: float = STOP_GRACE) -> None:
    """Ctrl-C or SIGTERM: ask every task Ray is running to stop, and wait for the trainings to save.

    ``ray.cancel`` without ``force`` runs the task's SIGINT handler: a training's
    (:class:`train.callbacks.TrainingMonitor`) ends the rollout at once and saves a checkpoint of
    its last whole iteration, so a stop loses no finished iteration. Queued tasks are dropped; an
    evaluation stops and runs again next time. A second Ctrl-C quits at once (the checkpoints of
    every ``checkpoint_every`` iterations are still there); so does a second SIGTERM."""
    from train.checkpoint import CheckpointError, check_files, checkpoint_dir

    trainings = {ref: task for ref, task in queue.pending.items() if task.kind == "train"}
    for ref in queue.pending:
        ray.cancel(ref, force=False)
    queue.evals.clear()
    queue.trainings.clear()
    if not trainings:
        return
    print(
        f"junction reproduce: stopping; {len(trainings)} training run(s) save a checkpoint of their last "
        f"whole iteration (up to {grace:.0f} s; Ctrl-C or SIGTERM again to quit at once)",
        file=sys.stderr,
        flush=True,
    )
    left, deadline = list(trainings), time.monotonic() + grace
    while left and time.monotonic() < deadline:
        _, left = ray.wait(left, num_returns=len(left), timeout=1.0)
    by_name = {run.name: run for run in runs}
    for ref, task in trainings.items():
        run_dir = by_name[task.name].run_dir
        try:
            saved = f"checkpoint at iteration {check_files(checkpoint_dir(run_dir))['iteration']}"
        except (CheckpointError, OSError) as exc:
            started = (checkpoint_dir(run_dir) / "state.json").exists()
            saved = f"no checkpoint readable ({exc})" if started else "not started; nothing to save"
        late = " (still stopping when the wait ended)" if ref in left else ""
        print(f"  {task.name}: {saved}{late}", file=sys.stderr, flush=True)


@dataclass(frozen=True)
class Task:
    """One Ray task not yet handed to Ray: ``start()`` submits it and returns its ObjectRef."""

    kind: str  # "train" or "eval"
    name: str
    cpus: float
    start: Callable[[], object]


class Queue:
    """The order in which tasks go to Ray: an evaluation (1 CPU, minutes) before another training
    (hours), so that a run's success rate is in the table when its training ends, not when every
    training has (with all tasks submitted at once, Ray ran the queued trainings first). Tasks are
    handed to Ray while their CPUs fit the cluster's (Ray's "limit pending tasks" pattern, with
    ray.wait); Ray places them on nodes. ``cpus()`` is the cluster's CPU count, read at every
    hand-out, so that nodes joining later are used."""

    def __init__(
        self, evals: list[Task], trainings: list[Task], after_training: dict[str, Task], cpus: Callable[[], float]
    ):
        self.evals, self.trainings, self.after_training = list(evals), list(trainings), dict(after_training)
        self.cpus, self.used, self.pending = cpus, 0.0, {}

    def submit(self) -> None:
        """Hand Ray what fits, evaluations first; a training never takes a CPU an evaluation waits for.
        One task always goes when none is pending (a task wider than the cluster then waits in Ray)."""
        total = float(self.cpus())
        for todo in (self.evals, self.trainings):
            while todo and (self.used + todo[0].cpus <= total + 1e-9 or not self.pending):
                task = todo.pop(0)
                self.pending[task.start()] = task
                self.used += task.cpus
            if todo:
                return

    def done(self, ref, ok: bool) -> Task:
        """The ended task; a training that succeeded queues its run's evaluation."""
        task = self.pending.pop(ref)
        self.used -= task.cpus
        later = self.after_training.pop(task.name, None) if task.kind == "train" else None
        if ok and later is not None:
            self.evals.append(later)
        return task

    def evaluating(self) -> set[str]:
        """Names whose evaluation is running or queued."""
        return {t.name for t in (*self.pending.values(), *self.evals) if t.kind == "eval"}

    def __bool__(self) -> bool:
        return bool(self.pending or self.evals or self.trainings)


def _wait_all(ray, queue: Queue, reports: dict, failures: dict, runs: list, slots: int, every: float) -> None:
    from train.reproduce_status import status_lines

    last = 0.0
    queue.submit()
    while queue:
        # short waits: Python runs a Ctrl-C's KeyboardInterrupt only between them
        ready, _ = ray.wait(list(queue.pending), num_returns=1, timeout=min(1.0, max(0.1, every)))
        for ref in ready:
            try:
                result, ok = ray.get(ref), True
            except Exception as exc:  # a task's exception or a worker that died more often than --retries
                result, ok = exc, False
            task = queue.done(ref, ok)
            if not ok:
                failures[task.name] = (
                    str(result).strip().splitlines()[-1] if str(result).strip() else type(result).__name__
                )
            elif task.kind == "eval":
                reports[task.name] = result
                print(
                    f"evaluated {task.name}: success {result['success_rate']:.2%} of {result['episodes']}", flush=True
                )
            else:
                print(f"trained {task.name}", flush=True)
        queue.submit()
        now = time.monotonic()
        if now - last >= every or not queue:
            print(time.strftime("%H:%M:%S") + " progress:", flush=True)
            print("\n".join(status_lines(runs, queue.evaluating(), slots, failures)), flush=True)
            last = now
    sys.stdout.flush()
