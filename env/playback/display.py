"""A display for sumo-gui: the binary, and a private Xvfb when there is no ``DISPLAY``.

- :func:`sumo_gui_binary` finds sumo-gui (``$SUMO_HOME``, the eclipse-sumo wheel, ``PATH``).
- :func:`virtual_display` runs a private ``Xvfb`` when there is no ``DISPLAY`` (headless
  screenshots in CI).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

from sumo_net.errors import JunctionError


class ReplayError(JunctionError, RuntimeError):
    """A replay cannot run (no sumo-gui, no display, no Xvfb, unknown video format...)."""


def sumo_gui_binary() -> str:
    """Path of sumo-gui: ``$SUMO_HOME/bin``, the eclipse-sumo wheel's, or on ``PATH``."""
    candidates = []
    if os.environ.get("SUMO_HOME"):
        candidates.append(Path(os.environ["SUMO_HOME"]) / "bin" / "sumo-gui")
    with contextlib.suppress(ImportError):
        import sumo

        candidates.append(Path(sumo.SUMO_HOME) / "bin" / "sumo-gui")
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return str(c)
    found = shutil.which("sumo-gui")
    if found:
        return found
    raise ReplayError("sumo-gui not found: install the eclipse-sumo package or set SUMO_HOME")


@contextlib.contextmanager
def virtual_display(force: bool = False, size: tuple[int, int] = (1600, 1200)) -> Iterator[str]:
    """Yield a usable ``DISPLAY``: the current one, or (none set, or ``force``) a private Xvfb
    started here, set in ``os.environ`` for child processes and stopped on exit."""
    if os.environ.get("DISPLAY") and not force:
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise ReplayError(
            "no DISPLAY and no Xvfb to run sumo-gui headless: apt-get install xvfb "
            "(the Debian packages are listed in .ci/apt-packages.txt)"
        )
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [xvfb, "-displayfd", str(write_fd), "-screen", "0", f"{size[0]}x{size[1]}x24", "-nolisten", "tcp", "-noreset"],
        pass_fds=(write_fd,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_fd)
    try:
        number = _read_display_number(read_fd, proc)
    finally:
        os.close(read_fd)
    previous = os.environ.get("DISPLAY")
    os.environ["DISPLAY"] = f":{number}"
    try:
        yield os.environ["DISPLAY"]
    finally:
        if previous is None:
            os.environ.pop("DISPLAY", None)
        else:
            os.environ["DISPLAY"] = previous
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _read_display_number(fd: int, proc: subprocess.Popen, timeout: float = 15.0) -> int:
    import select

    data, deadline = b"", time.monotonic() + timeout
    while not data.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            proc.kill()
            raise ReplayError(f"Xvfb did not report a display within {timeout:.0f} s")
        chunk = os.read(fd, 16)
        if not chunk:
            raise ReplayError(f"Xvfb exited with code {proc.wait()} before reporting a display")
        data += chunk
    return int(data)
