"""The order in which ``junction reproduce`` hands tasks to Ray (pure unit test: the tasks are
fakes that record when they were started; the real Ray path is in test_reproduce.py)."""

from __future__ import annotations

from train.reproduce_ray import Queue, Task


def _tasks(kind: str, names: str, cpus: float, started: list) -> list[Task]:
    return [Task(kind, n, cpus, lambda n=n: started.append(f"{kind} {n}") or f"ref {kind} {n}") for n in names]


def test_an_evaluation_takes_the_next_free_cpu_before_any_further_training():
    started: list[str] = []
    trainings = _tasks("train", "ABC", 1, started)
    evals = {t.name: t for t in _tasks("eval", "ABC", 1, started)}
    baseline = _tasks("eval", "T", 1, started)
    queue = Queue(evals=baseline, trainings=trainings, after_training=evals, cpus=lambda: 2)
    queue.submit()
    assert started == ["eval T", "train A"]  # the baseline first; both CPUs busy, B waits
    queue.done("ref eval T", ok=True)
    queue.submit()
    assert started[-1] == "train B" and queue.evaluating() == set()
    queue.done("ref train A", ok=True)  # A's evaluation queues ahead of training C
    assert queue.evaluating() == {"A"}
    queue.submit()
    assert started[-1] == "eval A" and len(started) == 4
    queue.done("ref train B", ok=False)  # a failed training is not evaluated
    queue.submit()
    assert started[-1] == "train C"
    for ref in ("ref eval A", "ref train C"):
        queue.done(ref, ok=True)
        queue.submit()
    assert started[-1] == "eval C" and "eval B" not in started
    queue.done("ref eval C", ok=True)
    assert not queue and queue.used == 0


def test_a_task_wider_than_the_cluster_still_goes_to_ray_alone():
    started: list[str] = []
    queue = Queue(evals=[], trainings=_tasks("train", "AB", 4, started), after_training={}, cpus=lambda: 2)
    queue.submit()
    assert started == ["train A"]  # Ray holds it until a node has 4 CPUs; B waits for it
    queue.done("ref train A", ok=True)
    queue.submit()
    assert started == ["train A", "train B"]


def test_cpus_joining_later_are_used():
    started: list[str] = []
    cpus = [1.0]
    queue = Queue(evals=[], trainings=_tasks("train", "ABC", 1, started), after_training={}, cpus=lambda: cpus[0])
    queue.submit()
    assert started == ["train A"]
    cpus[0] = 3.0  # two more nodes joined the cluster
    queue.submit()
    assert started == ["train A", "train B", "train C"]
