"""``python tests/kill_at.py POINT N ARGS...``: ``junction ARGS`` that kills itself with SIGKILL at the N-th
call of POINT (not a test module). The kill lands at a chosen point of the work, at any machine speed:

* ``rollout``: an env step of the batched VecEnv (in the middle of a rollout);
* ``update``: an Adam step of the PPO update (in the middle of an update);
* ``checkpoint``: a tensor file written into the checkpoint's temporary directory (in the middle of a
  checkpoint write).
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _patch(owner, name: str, n: int) -> None:
    original = getattr(owner, name)
    calls = [0]

    def wrapper(*args, **kwargs):
        calls[0] += 1
        if calls[0] == n:
            os.kill(os.getpid(), signal.SIGKILL)
        return original(*args, **kwargs)

    setattr(owner, name, wrapper)


def main(argv: list[str]) -> int:
    sys.path.insert(0, str(ROOT))
    point, n, args = argv[0], int(argv[1]), argv[2:]
    if point == "rollout":
        from env.adapters.vector import BatchedJunctionVecEnv

        _patch(BatchedJunctionVecEnv, "step_wait", n)
    elif point == "update":
        import torch

        _patch(torch.optim.Adam, "step", n)
    elif point == "checkpoint":
        import train.checkpoint

        _patch(train.checkpoint, "_save_tensors", n)
    else:
        raise SystemExit(f"unknown kill point {point!r}")
    from train.cli import main as junction

    return junction(args)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
