"""Write a whole scenario set atomically: a temporary directory renamed at the end."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from generate.layouts import LAYOUTS as LAYOUT_FACTS
from generate.paths import OutputPathError, check_output_dir, pid_alive
from generate.sampling import GeneratorSettings, Sampler
from generate.scenario import MANIFEST, NET_FILE, SCHEMA, Scenario, manifest_dict, write_routes
from sumo_net.build import build_net
from sumo_net.errors import JunctionError
from sumo_net.jsonio import read_json
from sumo_net.layout import LAYOUTS


class OutputExistsError(JunctionError, FileExistsError):
    """The output path cannot be used: a file, a directory that is not a scenario set, a
    non-empty set without ``force``, or the current directory."""


#: The entries a scenario set directory holds (a directory of only these is a set, even with a
#: broken manifest, so that ``--force`` can repair it).
SET_ENTRIES = frozenset({MANIFEST, NET_FILE, "routes"})


def is_scenario_set(path: Path) -> bool:
    """``path`` holds a manifest of our schema, or nothing but the entries of a set."""
    try:
        if read_json(path / MANIFEST, ValueError).get("schema") == SCHEMA:
            return True
    except ValueError:  # no manifest, or not ours
        pass
    names = {p.name for p in path.iterdir()}
    return MANIFEST in names and names <= SET_ENTRIES


def check_set_output(out: Path, force: bool) -> Path:
    """The rules of ``generate --out`` (checked before any work), returning the absolute path.

    ``out`` may be missing, an empty directory, or (with ``force``) a scenario set, which is
    replaced as a whole. Refused with the reason: a file; a non-empty directory that is not a
    scenario set (even with ``force``: it is not ours to delete); the current directory or one of
    its ancestors (replacing it would leave the shell in a deleted directory).
    """
    out = Path(os.path.realpath(out) if Path(out).is_symlink() else os.path.abspath(out))  # a link: its target
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise OutputExistsError(f"{out} is a file; --out names the directory of a scenario set")
        cwd = Path.cwd().resolve()
        if out.resolve() == cwd or out.resolve() in cwd.parents:
            raise OutputExistsError(
                f"{out} is the current directory or one of its parents; name a new "
                "directory below it, e.g. --out scenarios/NAME"
            )
        if any(out.iterdir()):
            if not is_scenario_set(out):
                raise OutputExistsError(
                    f"{out} is not empty and is not a scenario set (no {MANIFEST} of "
                    f"{SCHEMA!r}); refusing to replace it, even with --force"
                )
            if not force:
                raise OutputExistsError(f"{out} exists and is not empty; pass --force to replace it")
    try:
        check_output_dir(out, what="--out")
    except OutputPathError as exc:
        raise OutputExistsError(str(exc)) from None
    return out


def id_prefix(layout: str) -> str:
    return LAYOUT_FACTS[layout].id_prefix


def sample_set(settings: GeneratorSettings, net_file: Path, progress: Iterable[int] | None = None) -> list[Scenario]:
    """Draw ``settings.count`` scenarios; the test split is a random subset of ``n_test``."""
    layout = LAYOUTS[settings.layout]
    rng = np.random.default_rng(settings.seed)
    test = np.zeros(settings.count, dtype=bool)
    test[rng.permutation(settings.count)[: settings.n_test]] = True
    sampler = Sampler(layout, net_file, settings)
    width = max(5, len(str(settings.count - 1)))
    indices = progress if progress is not None else range(settings.count)
    return [
        sampler.sample(rng, f"{id_prefix(settings.layout)}-{i:0{width}d}", "test" if test[i] else "train")
        for i in indices
    ]


def generate_set(settings: GeneratorSettings, out: Path, force: bool = False, progress=None) -> Path:
    """Generate and write a scenario set to ``out``.

    Everything is written to a temporary sibling directory that is renamed to ``out`` only
    when complete, so an interrupted run leaves nothing that looks like a finished set.
    ``out`` must pass :func:`check_set_output` (an existing set is replaced only with ``force``).
    """
    _recover_swap(Path(os.path.abspath(out)))
    out = check_set_output(Path(out), force)
    layout = LAYOUTS[settings.layout]
    net_cached = build_net(layout)
    out.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_partials(out)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-{os.getpid()}-", dir=out.parent))
    try:
        shutil.copyfile(net_cached, tmp / NET_FILE)
        (tmp / "routes").mkdir()
        indices = range(settings.count) if progress is None else progress(range(settings.count))
        scenarios = sample_set(settings, tmp / NET_FILE, indices)
        for sc in scenarios:
            write_routes(sc, tmp / sc.routes_file)
        publish_set(tmp, out, manifest_dict(layout, _jsonable(settings.to_dict()), scenarios))
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _rename_exchange(a: Path, b: Path) -> bool:
    """Swap two directories atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False where the
    system or file system cannot."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


def publish_set(tmp: Path, out: Path, manifest: dict) -> None:
    """Write ``manifest`` (last: a set without it is not a set) into the complete set ``tmp`` and put the
    set at ``out`` (:func:`_swap_in` over a previous one), as generated and imported sets are published."""
    (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    os.chmod(tmp, 0o755)
    if out.exists():
        _swap_in(tmp, out)
    else:
        os.replace(tmp, out)


def _swap_in(tmp: Path, out: Path) -> None:
    """Put the complete set ``tmp`` at ``out`` and delete the previous one. A kill -9 at any point
    leaves the previous set or the new one at ``out``: atomic exchange where the system has it;
    otherwise two renames, and the next run restores ``.NAME.old-PID`` if it finds ``out`` missing
    (:func:`_recover_swap`)."""
    if _rename_exchange(tmp, out):
        shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the previous set
        return
    trash = out.with_name(f".{out.name}.old-{os.getpid()}")
    os.replace(out, trash)
    os.replace(tmp, out)
    shutil.rmtree(trash, ignore_errors=True)


def _recover_swap(out: Path) -> None:
    """After a run killed between the two renames of :func:`_swap_in`: restore the previous set
    if ``out`` is missing, else delete the leftover."""
    for p in sorted(out.parent.glob(f".{out.name}.old-*")):
        pid = p.name[len(f".{out.name}.old-") :]
        if pid.isdigit() and not pid_alive(int(pid)):
            if not out.exists():
                os.replace(p, out)
            else:
                shutil.rmtree(p, ignore_errors=True)


def _remove_stale_partials(out: Path) -> None:
    """Remove the temporaries that killed runs (SIGKILL, power loss) left beside ``out``: those
    whose process no longer exists."""
    for p in out.parent.glob(f".{out.name}.partial-*"):
        pid = p.name[len(f".{out.name}.partial-") :].split("-", 1)[0]
        if pid.isdigit() and not pid_alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj
