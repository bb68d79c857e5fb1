"""The work ``junction reproduce`` sends to Ray: train one run, evaluate one policy, ship a scenario set.

These are plain functions (wrapped with ``ray.remote`` by the driver, so importing this module
imports no Ray). Each is idempotent: a retried or repeated call finishes what is missing and
reuses what is done, because the state lives in the run directory, never in the task:

* ``train_run`` resumes from the run's checkpoint through :func:`train.run.train` (``resume=True``)
  and returns at once for a run that holds ``COMPLETE``; an exclusive ``flock`` on ``RUN/.lock``
  keeps two processes (a retry and an orphan of a killed driver) from training one run at once;
* ``evaluate`` reuses a report whose policy iteration and scenario-set hash match.
"""

from __future__ import annotations

import fcntl
import io
import os
import shutil
import tarfile
import tempfile
from contextlib import contextmanager
from pathlib import Path

from generate.scenario import MANIFEST, scenario_set_hash
from sumo_net.errors import JunctionError
from sumo_net.jsonio import read_json

EVAL_FILE = "eval-test.json"


def pack_set(root: Path) -> bytes:
    """A scenario set as an uncompressed tar (shipped to the nodes as a Ray object)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        tar.add(root, arcname="set")
    return buf.getvalue()


def _cache_root() -> Path:
    base = os.environ.get("SUMO_JUNCTION_CACHE") or Path.home() / ".cache" / "sumo-junction-rl"
    return Path(base) / "reproduce-sets"


def materialise_set(path: str, digest: str, blob: bytes | None) -> Path:
    """The scenario set with hash ``digest`` on this node: ``path`` if it is there and matches, else
    this node's cached copy, unpacked from ``blob`` on first use (atomic rename)."""
    if Path(path, MANIFEST).exists() and scenario_set_hash(Path(path)) == digest:
        return Path(path)
    dest = _cache_root() / digest
    if (dest / MANIFEST).exists():
        return dest
    if blob is None:
        raise FileNotFoundError(f"scenario set {path} (sha256 {digest[:12]}) is not on this node and was not shipped")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{digest}.partial-", dir=dest.parent))
    try:
        with tarfile.open(fileobj=io.BytesIO(blob), mode="r") as tar:
            tar.extractall(tmp, filter="data")
        if scenario_set_hash(tmp / "set") != digest:
            raise ValueError(f"scenario set {path}: the shipped copy does not match sha256 {digest[:12]}")
        try:
            os.replace(tmp / "set", dest)
        except OSError:  # another task on this node unpacked it first
            if not (dest / MANIFEST).exists():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return dest


@contextmanager
def run_lock(run_dir: Path):
    """Exclusive lock on ``RUN/.lock`` (released by the kernel when the holder dies); the file holds
    the holder's pid."""
    with (Path(run_dir) / ".lock").open("a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        f.truncate(0)
        f.write(f"{os.getpid()}\n")
        f.flush()
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def is_locked(run_dir: Path) -> bool:
    """Whether some process holds the run's lock (it is training)."""
    lock = Path(run_dir) / ".lock"
    if not lock.exists():
        return False
    with lock.open("a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(f, fcntl.LOCK_UN)
    return False


def train_run(
    run_dir: str, set_path: str, digest: str, blob: bytes | None, threads: int, allow_pickle: bool = False
) -> str:
    """Train (or finish training) the run in ``run_dir``, whose ``config.json`` the driver wrote
    (``allow_pickle``: resume a checkpoint of release 0.3 or older)."""
    from train.callbacks import checkpoint_dir
    from train.config import TrainConfig
    from train.run import train

    run = Path(run_dir)
    with run_lock(run):
        if (run / "COMPLETE").exists():
            return run_dir
        scenarios = materialise_set(set_path, digest, blob)
        cfg = TrainConfig.load(run / "config.json")
        resume = (checkpoint_dir(run) / "state.json").exists()
        rc = train(run, cfg, scenarios, resume=resume, progress=False, threads=threads, allow_pickle=allow_pickle)
        if rc != 0 or not (run / "COMPLETE").exists():
            raise RuntimeError(f"training {run} stopped with exit status {rc}")
    return run_dir


def _policy_iteration(spec: str) -> int | None:
    from train.callbacks import checkpoint_dir

    state = checkpoint_dir(Path(spec)) / "state.json"
    return read_json(state, JunctionError)["iteration"] if state.exists() else None


def evaluate(
    spec: str,
    set_path: str,
    digest: str,
    blob: bytes | None,
    out: str,
    _after=None,
    env_config: dict | None = None,
    policy_hash: str | None = None,
    allow_pickle: bool = False,
) -> dict:
    """Evaluate ``spec`` (a run directory, ``ttc`` or ``random``) on the test split, once per
    scenario; write the report (the shape of ``junction eval``'s: a summary and its rows) to ``out``
    and return the summary.
    A report at ``out`` for the same policy iteration and scenario set is reused; a baseline's
    (``ttc``, ``random``) also needs the same ``policy_hash`` (its settings and ``env_config``, the
    runs' task, which it drives on)."""
    from generate.scenario import load_scenario_set
    from train.evaluate import evaluate_chunk, summarize
    from train.report_io import read_summary, write_report

    out_path = Path(out)
    iteration = None if spec in ("ttc", "random") else _policy_iteration(spec)
    if out_path.exists():
        old = read_summary(out_path)
        if (
            old.get("scenario_hash") == digest
            and old.get("iteration") == iteration
            and old.get("policy_hash") == policy_hash
        ):
            return old
    scenarios = materialise_set(set_path, digest, blob)
    sset = load_scenario_set(scenarios)
    ids = [s.id for s in sset.split("test")]
    from env.task.config import EnvConfig

    results = evaluate_chunk(
        spec,
        str(scenarios),
        ids,
        seed=0,
        env_config=EnvConfig.from_dict(env_config) if env_config is not None else None,
        allow_pickle=allow_pickle,
    )
    direction = {s.id: s.goal.direction for s in sset.scenarios}
    for r in results:
        r["goal"] = direction[r["scenario"]]
    if spec in ("ttc", "random"):
        curriculum = spec
        traffic = (env_config or {}).get("traffic", "replay")
    else:
        run_config = read_json(Path(spec, "config.json"), JunctionError)
        curriculum = run_config["curriculum"]
        traffic = run_config.get("env", {}).get("traffic", "replay")
    report = {
        "policy": spec,
        "scenarios": set_path,
        "layout": sset.layout.kind,
        "split": "test",
        "scenario_hash": digest,
        **summarize(results),
        "results": results,
        "curriculum": curriculum,
        "traffic": traffic,
        "iteration": iteration,
        "policy_hash": policy_hash,
    }
    out_path.parent.mkdir(parents=True, exist_ok=True)
    write_report(out_path, report)  # the summary and its .episodes.jsonl
    return read_summary(out_path)
