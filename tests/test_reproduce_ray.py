"""The local Ray cluster that ``junction reproduce`` starts (real Ray)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_the_local_cluster_runs_its_workers_at_the_drivers_priority():
    """Ray would run them at nice 15, where any busy process next to them starves them."""
    code = (
        "import argparse, os\n"
        "from train.reproduce_ray import init_ray\n"
        "ray = init_ray(argparse.Namespace(address=None, cpus=1))\n"
        "print(os.nice(0), ray.get(ray.remote(lambda: os.nice(0)).remote()))\n"
        "ray.shutdown()\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "RAY_worker_niceness"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    driver, worker = map(int, r.stdout.split())
    assert worker == driver
