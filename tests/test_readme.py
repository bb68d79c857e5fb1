"""The README's Python example runs as written: extracted from README.md and run in a subprocess.

Only its two constants change: ``SCENARIOS`` points at a 20-scenario four-way set generated here
(``junction generate --count 20``), and ``ITERATIONS`` is 1 (one PPO iteration of 16384 steps,
the paper's config otherwise). Real SUMO, real SB3.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest
from cli_helpers import ROOT, junction

pytestmark = pytest.mark.slow  # one PPO iteration of 16384 samples, about 20 s

README = ROOT / "README.md"


def python_example() -> str:
    """The README's one ```python block."""
    blocks = re.findall(r"^```python\n(.*?)^```$", README.read_text(), flags=re.S | re.M)
    assert len(blocks) == 1, f"README.md has {len(blocks)} python blocks, expected 1"
    return blocks[0]


def _set(code: str, name: str, value: str) -> str:
    """``code`` with the line ``NAME = ...`` given ``value``; the line must exist once."""
    new, n = re.subn(rf"^{name} = [^#\n]*", f"{name} = {value}  ", code, flags=re.M)
    assert n == 1, f"README example: no single line `{name} = ...`"
    return new


def test_the_readme_python_example_runs(tmp_path):
    scenarios = tmp_path / "scenarios"
    gen = junction("generate", "--layout", "four-way", "--count", 20, "--out", scenarios)
    assert gen.returncode == 0, gen.stderr
    code = _set(_set(python_example(), "SCENARIOS", repr(str(scenarios))), "ITERATIONS", "1")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    outcomes = {"goal", "collision", "off_road", "dynamics", "time_out"}
    # part 1: episodes of random actions end with a named outcome
    ended = [line.split() for line in lines if line.startswith("fw-") and len(line.split()) == 3]
    assert ended and all(outcome in outcomes for _, outcome, _ in ended)
    # part 2: one iteration is in curriculum 1's first phase
    assert "phase at the end: 0" in lines
    # part 3: the test episode ends with an outcome, on a test scenario
    last = lines[-1].split()
    assert len(last) == 2 and last[0].startswith("fw-") and last[1] in outcomes


def test_the_readme_names_the_gym_ids_the_package_registers():
    """The example's ids are the registered ones, in the ``env:`` form Gymnasium 1.x needs."""
    from env.adapters.registration import IDS

    code = python_example()
    used = set(re.findall(r'gym\.make\("env:(junction/[A-Za-z]+-v\d+)"', code))
    assert used and used <= set(IDS)
