"""Target trajectories computed by SUMO, once per scenario, and cached on disk beside their set.

Targets never react to the ego (it is not a SUMO vehicle), and with ``sigma = 0`` SUMO is
deterministic, so the states a scenario's targets go through are a fixed function of the
scenario. :class:`TrajectoryBank` runs each scenario once in libsumo, through the very code path
:class:`env.targets.traffic.SumoTraffic` uses for a live episode, and keeps every frame an episode can
observe (up to the time-out plus the look-ahead). Envs then read look-ahead windows out of the
bank with one fancy index for all their environments; tests check that this is bit for bit what
live SUMO gives.

A bank covers every scenario of its set; rows are filled on demand (:meth:`TrajectoryBank.fill`).
It is stored as ``<set>/.cache/bank-<sha12>.npz``, where ``sha12`` is a hash of its key (see
:func:`bank_key`): the set's content hash, the config fields that change the frames, SUMO's
version and :data:`FORMAT_VERSION`. Another key is another file, so a changed set or config
rebuilds; a file that cannot be read, or whose bytes do not match the SHA-256 it is sealed with
(:mod:`sumo_net.integrity`), raises :class:`BankCacheError` naming it (delete it to rebuild).
Where the set's directory is not writable the bank lives in memory only (one warning).
In one process envs of one set and key share one bank (:func:`shared_bank`).
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
import weakref
from collections.abc import Callable, Iterable
from importlib import metadata
from pathlib import Path

import numpy as np

from env.targets.traffic import SumoTraffic
from env.task.config import EnvConfig
from generate.scenario import ScenarioSet, read_tracks, scenario_set_hash
from sumo_net.atomic import atomic_path
from sumo_net.errors import JunctionError
from sumo_net.integrity import check_zip, seal_file

#: Bumped whenever the bank's arrays or their meaning change (old cache files are then ignored).
FORMAT_VERSION = 1
#: The sub-directory of a scenario set that holds the cache (not part of the set's content hash).
CACHE_DIR = ".cache"


class BankCacheError(JunctionError, RuntimeError):
    """A trajectory-bank cache file exists but cannot be read."""


def frames_needed(config: EnvConfig) -> int:
    """Frames an episode can observe: every step until the time-out, each with its look-ahead."""
    return math.ceil(config.time_out / config.step_length - 1e-9) + config.lookahead + 2


def sumo_version() -> str:
    """The installed SUMO's version (of the libsumo package; ``unknown`` if it has no metadata)."""
    for dist in ("libsumo", "eclipse-sumo"):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return "unknown"


def bank_key(set_hash: str, config: EnvConfig) -> dict:
    """What a bank's frames depend on: the set's content, the frame-changing config, SUMO."""
    return {
        "format": FORMAT_VERSION,
        "scenario_set_hash": set_hash,
        "sumo": sumo_version(),
        "time_out": config.time_out,
        "step_length": config.step_length,
        "lookahead": config.lookahead,
        "max_targets": config.max_targets,
    }


def cache_file(root: str | Path, key: dict) -> Path:
    """``<root>/.cache/bank-<sha12>.npz``, ``sha12`` the first 12 hex digits of the key's SHA-256."""
    sha = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]
    return Path(root) / CACHE_DIR / f"bank-{sha}.npz"


class TrajectoryBank:
    """States (S, H, M, 4), presence (S, H, M) and sizes (S, M, 2) of the S scenarios of a set.

    Args:
        scenario_set: the set (its ``scenarios`` order is the bank's row order).
        config: the env's config (time-out, step, look-ahead and slots set the frames).
        cache: keep the bank in ``<set>/.cache`` (loaded here if present, written by :meth:`fill`
            and :meth:`save`); False: memory only.
        api: the SUMO API that fills rows (``libsumo``; ``traci`` for a process that runs libsumo).
        set_hash: :func:`generate.scenario.scenario_set_hash` of the set, if already known.
    """

    def __init__(
        self,
        scenario_set: ScenarioSet,
        config: EnvConfig,
        cache: bool = True,
        api: str = "libsumo",
        set_hash: str | None = None,
    ):
        self.scenario_set = scenario_set
        self.config = config
        self.api = api
        self.ids = [s.id for s in scenario_set.scenarios]
        self.index = {sid: i for i, sid in enumerate(self.ids)}
        s, m, h = len(self.ids), config.max_targets, frames_needed(config)
        self.states = np.zeros((s, h, m, 4))
        self.present = np.zeros((s, h, m), dtype=bool)
        self.sizes = np.zeros((s, m, 2))
        self.filled = np.zeros(s, dtype=bool)
        self._window = np.arange(config.lookahead + 1)
        self._dirty = False
        self.key = bank_key(set_hash or scenario_set_hash(scenario_set.root), config)
        self.path: Path | None = cache_file(scenario_set.root, self.key) if cache else None
        if self.path is not None and self.path.exists():
            self._load(self.path)

    # ------------------------------------------------------------ filling
    def fill(
        self, rows: Iterable[int], progress: Callable[[Iterable], Iterable] | None = None, save: bool = True
    ) -> int:
        """Compute the rows ``rows`` not filled yet (one SUMO simulation, closed at the end); with
        ``save``, write the cache if any row was computed. Returns the number computed."""
        missing = [int(i) for i in rows if not self.filled[int(i)]]
        if not missing:
            return 0
        cfg = self.config
        m, h, n0 = cfg.max_targets, self.states.shape[1], cfg.lookahead + 1
        recorded = [i for i in missing if self.scenario_set.scenarios[i].tracks_file]
        if recorded:  # CommonRoad scenarios: the recorded states, read straight from their tracks files
            for i in progress(recorded) if progress else recorded:
                sc = self.scenario_set.scenarios[i]
                states, present, sizes, _ = read_tracks(self.scenario_set.root / sc.tracks_file, m, frames=h)
                self.states[i], self.present[i], self.sizes[i] = states, present, sizes
                self.filled[i] = True
            missing = [i for i in missing if i not in set(recorded)]
            self._dirty = True
            if not missing:
                if save or self.filled.all():
                    self.save()
                return len(recorded)
        traffic = SumoTraffic(self.scenario_set.net_file, m, cfg.lookahead, cfg.step_length, api=self.api)
        try:
            for i in progress(missing) if progress else missing:
                traffic.load(self.scenario_set.scenarios[i])
                states, present = traffic.window()
                self.states[i, :n0], self.present[i, :n0] = states, present
                for k in range(n0, h):
                    traffic.advance()
                    states, present = traffic.window()
                    self.states[i, k], self.present[i, k] = states[-1], present[-1]
                    if not present[-1].any() and traffic.sumo.simulation.getMinExpectedNumber() == 0:
                        break  # every target has left and none is pending: the later frames stay absent (zeros)
                lengths, widths = traffic.sizes
                self.sizes[i, :, 0], self.sizes[i, :, 1] = lengths, widths
                self.filled[i] = True
        finally:
            traffic.close()
        self._dirty = True
        if save or self.filled.all():
            self.save()
        return len(missing)

    # ------------------------------------------------------------ reading
    def windows(self, rows: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Look-ahead windows (E, N+1, M, 4) and presence of rows ``rows`` at ego steps ``step``
        (beyond the stored frames: absent). The rows must be filled."""
        h = self.states.shape[1]
        k = step[:, None] + self._window
        inside = k < h
        kc = np.minimum(k, h - 1)
        s = rows[:, None]
        return self.states[s, kc], self.present[s, kc] & inside[..., None]

    # ------------------------------------------------------------ the disk cache
    def save(self) -> Path | None:
        """Write the filled rows to the cache (merged with rows another process wrote meanwhile);
        a no-op without a cache or new rows. An unwritable set directory turns the cache off with
        one warning."""
        if self.path is None or not self._dirty:
            return None
        if self.path.exists():
            self._load(self.path, merge=True)
        try:
            self.path.parent.mkdir(exist_ok=True)
            with atomic_path(self.path) as tmp, open(tmp, "wb") as f:
                np.savez(
                    f,
                    key=np.array(json.dumps(self.key, sort_keys=True)),
                    states=self.states,
                    present=self.present,
                    sizes=self.sizes,
                    filled=self.filled,
                    ids=np.array(self.ids, dtype=str),
                )
                f.flush()
                seal_file(tmp)  # the SHA-256 of every byte, checked before the next read parses it
        except OSError as exc:
            warnings.warn(
                f"trajectory bank: cannot write its cache {self.path} ({exc.strerror or exc}); "
                "keeping it in memory only",
                RuntimeWarning,
                stacklevel=2,
            )
            self.path = None
            return None
        self._dirty = False
        return self.path

    def _load(self, path: Path, merge: bool = False) -> None:
        """Read the cache ``path``: rows this bank has not filled are taken from it. A file of
        another key (a hash collision of the name) is ignored; an unreadable one raises."""
        try:
            check_zip(path)  # the seal (every member's CRC for a cache written before it) before numpy parses
            with np.load(path, allow_pickle=False) as data:
                key = json.loads(str(data["key"]))
                if key != self.key:
                    return
                filled, ids = data["filled"], data["ids"].tolist()
                take = filled & ~self.filled
                if not take.any():
                    return
                states, present, sizes = data["states"], data["present"], data["sizes"]  # each read once
                if ids != self.ids or states.shape != self.states.shape:
                    raise ValueError(
                        f"holds {len(ids)} scenarios of shape {states.shape}, "
                        f"the set {len(self.ids)} of shape {self.states.shape}"
                    )
                if take.all():  # a fresh bank and a complete file: no copies
                    self.states, self.present, self.sizes = states, present, sizes
                else:
                    self.states[take], self.present[take], self.sizes[take] = states[take], present[take], sizes[take]
                self.filled |= take
                if not merge:
                    self._dirty = False
        except Exception as exc:  # numpy's parser raises anything on damaged bytes: name the file
            raise BankCacheError(
                f"{path}: unreadable trajectory-bank cache ({type(exc).__name__}: {exc}); delete it and it is rebuilt"
            ) from None


#: Banks alive in this process, by (set directory, cache file or key), shared by the envs of one set.
_SHARED: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def shared_bank(
    scenario_set: ScenarioSet, config: EnvConfig, cache: bool = True, api: str = "libsumo"
) -> TrajectoryBank:
    """The bank of ``scenario_set`` and ``config`` that this process already holds, or a new one."""
    set_hash = scenario_set_hash(scenario_set.root)
    key = (str(Path(scenario_set.root).resolve()), json.dumps(bank_key(set_hash, config), sort_keys=True), cache)
    bank = _SHARED.get(key)
    if bank is None:
        bank = TrajectoryBank(scenario_set, config, cache=cache, api=api, set_hash=set_hash)
        _SHARED[key] = bank
    return bank
