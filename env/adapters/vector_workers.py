"""Several :class:`env.adapters.vector.BatchedJunctionVecEnv` workers in subprocesses behind one VecEnv.

Each worker steps K environments batched; one message per worker and step crosses a pipe
(SB3's SubprocVecEnv sends one per environment). Worker ``w`` holds envs ``w*K .. w*K+K-1``, and
env ``i`` is seeded with ``seed + i`` exactly as in one batched env, so the results do not depend
on the number of workers.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from multiprocessing.connection import Connection

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


class WorkerError(RuntimeError):
    """An exception in a worker process, with the worker's traceback."""


def _worker(conn: Connection, kwargs: dict) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    try:
        _serve(conn, kwargs)
    except Exception:  # report it to the parent instead of dying with a bare EOF
        import traceback

        conn.send(("error", traceback.format_exc()))


def _serve(conn: Connection, kwargs: dict) -> None:
    from env.adapters.vector import BatchedJunctionVecEnv

    venv = BatchedJunctionVecEnv(**kwargs)
    conn.send((venv.observation_space, venv.action_space))
    while True:
        cmd, arg = conn.recv()
        if cmd == "step":
            conn.send(venv.step(arg))
        elif cmd == "reset":
            if arg is not None:
                venv.seed(arg)
            conn.send((venv.reset(), venv.reset_infos))
        elif cmd == "env_method":
            name, args, kw = arg
            conn.send(venv.env_method(name, *args, **kw))
        elif cmd == "close":
            venv.close()
            conn.send(None)
            return


class WorkerVecEnv(VecEnv):
    """W worker processes with K batched envs each (``num_envs = W * K``)."""

    def __init__(self, workers: int, envs_per_worker: int, **kwargs):
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(method)
        self.k = envs_per_worker
        self.conns, self.procs = [], []
        for _ in range(workers):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, {**kwargs, "n_envs": envs_per_worker}), daemon=True)
            proc.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(proc)
        spaces = [self._recv(c) for c in self.conns]
        self.render_mode = None
        super().__init__(workers * envs_per_worker, *spaces[0])
        self._closed = False

    def reset(self):
        seeds = self._seeds
        for w, c in enumerate(self.conns):
            s = seeds[w * self.k]
            c.send(("reset", s))
        out = [self._recv(c) for c in self.conns]
        self.reset_infos = [i for _, infos in out for i in infos]
        self._reset_seeds()
        self._reset_options()
        return np.concatenate([o for o, _ in out])

    def step_async(self, actions: np.ndarray) -> None:
        from env.task.actions import check_actions

        # checked here, before the slicing below could split a wrongly shaped array across workers
        actions = check_actions(actions, (self.num_envs, self.action_space.shape[0]), what="actions")
        for w, c in enumerate(self.conns):
            c.send(("step", actions[w * self.k : (w + 1) * self.k]))

    def step_wait(self):
        out = [self._recv(c) for c in self.conns]
        obs = np.concatenate([o[0] for o in out])
        rewards = np.concatenate([o[1] for o in out])
        dones = np.concatenate([o[2] for o in out])
        infos = [i for o in out for i in o[3]]
        return obs, rewards, dones, infos

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        for c in self.conns:
            c.send(("env_method", (method_name, args, kwargs)))
        return [r for c in self.conns for r in self._recv(c)]

    @staticmethod
    def _recv(conn: Connection):
        msg = conn.recv()
        if isinstance(msg, tuple) and len(msg) == 2 and isinstance(msg[0], str) and msg[0] == "error":
            raise WorkerError(f"a worker of WorkerVecEnv failed:\n{msg[1]}")
        return msg

    def get_attr(self, attr_name: str, indices=None) -> list:
        if attr_name == "render_mode":
            return [None] * len(self._get_indices(indices))
        raise AttributeError(f"{type(self).__name__} does not forward get_attr({attr_name!r})")

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        raise AttributeError(f"{type(self).__name__} does not forward set_attr({attr_name!r})")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for c in self.conns:
            try:
                c.send(("close", None))
                c.recv()
            except (BrokenPipeError, EOFError):
                pass
        for p in self.procs:
            p.join(timeout=5)
