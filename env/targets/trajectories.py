"""Target trajectories computed by SUMO, once per scenario, and cached on disk beside their set.

Targets never react to the ego (it is not a SUMO vehicle), and with ``sigma = 0`` SUMO is
deterministic, so the states a scenario's targets go through are a fixed function of the
scenario. :class:`TrajectoryBank` runs each scenario once in libsumo, through the very code path
:class:`env.targets.traffic.SumoTraffic` uses for a live episode, and keeps every frame an episode can
observe (up to the time-out plus the look-ahead), storing only the states of targets that exist
(the default four-way set's 2000 scenarios: 32 MB, not the 497 MB of a dense array padded to the
time-out; ``docs/speed.md``). Envs then read look-ahead windows out of the bank with two
gathers for all their environments; tests check that this is bit for bit what live SUMO gives.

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
FORMAT_VERSION = 2  # 2: compact (only present states), was dense (S, H, M, 4)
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
    """The targets of the S scenarios of a set: states [x, y, v, heading] and presence by frame and
    slot, and sizes (S, M, 2); stored compactly (see below), read as dense windows.

    Only what a target exists for is stored: a scenario's frames up to its last target's exit
    (the frames after it, up to the time-out, are absent), and of those only the present states.
    ``_rows`` (R, M) holds, per stored frame and slot, the index of its state in ``_values``
    (P, 4), 0 for absent (``_values[0]`` is zeros, and ``_rows[0]`` an absent frame that stands
    for every frame past a scenario's end); scenario ``s`` owns the rows ``_offset[s]`` to
    ``_offset[s] + _length[s]``. Absent states read as zeros, as in the dense arrays before.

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
        s, m = len(self.ids), config.max_targets
        self.frames = frames_needed(config)  # frames an episode can observe (the dense length)
        self.sizes = np.zeros((s, m, 2))
        self.filled = np.zeros(s, dtype=bool)
        self._offset = np.zeros(s, dtype=np.int64)
        self._length = np.zeros(s, dtype=np.int64)
        self._rows = np.zeros((1 + 64 * s, m), dtype=np.int32)
        self._values = np.zeros((1 + 64 * s, 4))
        self._n_rows, self._n_values = 1, 1  # the absent frame and the zero state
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
        m, h, n0 = cfg.max_targets, self.frames, cfg.lookahead + 1
        recorded = [i for i in missing if self.scenario_set.scenarios[i].tracks_file]
        if recorded:  # CommonRoad scenarios: the recorded states, read straight from their tracks files
            for i in progress(recorded) if progress else recorded:
                sc = self.scenario_set.scenarios[i]
                states, present, sizes, _ = read_tracks(self.scenario_set.root / sc.tracks_file, m, frames=h)
                self._put(i, states, present, sizes)
            missing = [i for i in missing if i not in set(recorded)]
            self._dirty = True
            if not missing:
                if save or self.filled.all():
                    self.save()
                return len(recorded)
        traffic = SumoTraffic(self.scenario_set.net_file, m, cfg.lookahead, cfg.step_length, api=self.api)
        states, present = np.zeros((h, m, 4)), np.zeros((h, m), dtype=bool)
        try:
            for i in progress(missing) if progress else missing:
                traffic.load(self.scenario_set.scenarios[i])
                states[:], present[:] = 0.0, False
                states[:n0], present[:n0] = traffic.window()
                for k in range(n0, h):
                    traffic.advance()
                    window, here = traffic.window()
                    states[k], present[k] = window[-1], here[-1]
                    if not here[-1].any() and traffic.sumo.simulation.getMinExpectedNumber() == 0:
                        break  # every target has left and none is pending: the later frames stay absent
                lengths, widths = traffic.sizes
                self._put(i, states, present, np.stack([lengths, widths], axis=1))
        finally:
            traffic.close()
        self._dirty = True
        if save or self.filled.all():
            self.save()
        return len(missing)

    def _put(self, i: int, states: np.ndarray, present: np.ndarray, sizes: np.ndarray) -> None:
        """Store scenario ``i`` from its dense states (T, M, 4), presence (T, M) and sizes (M, 2)."""
        here = np.flatnonzero(present.any(axis=1))
        length = int(here[-1]) + 1 if len(here) else 0
        present = present[:length]
        n = int(present.sum())
        self._grow(length, n)
        index = np.zeros(present.shape, dtype=np.int32)
        index[present] = np.arange(self._n_values, self._n_values + n)
        self._values[self._n_values : self._n_values + n] = states[:length][present]
        self._rows[self._n_rows : self._n_rows + length] = index
        self._offset[i], self._length[i] = self._n_rows, length
        self._n_rows += length
        self._n_values += n
        self.sizes[i] = sizes
        self.filled[i] = True

    def _grow(self, rows: int, values: int) -> None:
        """Room for ``rows`` more frames and ``values`` more states (capacity doubled as needed)."""
        if self._n_rows + rows > len(self._rows):
            grown = np.zeros((max(2 * len(self._rows), self._n_rows + rows), self._rows.shape[1]), np.int32)
            grown[: self._n_rows] = self._rows[: self._n_rows]
            self._rows = grown
        if self._n_values + values > len(self._values):
            grown = np.zeros((max(2 * len(self._values), self._n_values + values), 4))
            grown[: self._n_values] = self._values[: self._n_values]
            self._values = grown

    def _trim(self) -> None:
        """Drop the spare capacity (once every scenario is in)."""
        if len(self._rows) > self._n_rows:
            self._rows = self._rows[: self._n_rows].copy()
        if len(self._values) > self._n_values:
            self._values = self._values[: self._n_values].copy()

    # ------------------------------------------------------------ reading
    def windows(self, rows: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Look-ahead windows (E, N+1, M, 4) and presence of rows ``rows`` at ego steps ``step``
        (beyond a scenario's stored frames: absent, zeros). The rows must be filled."""
        k = step[:, None] + self._window
        frame = np.where(k < self._length[rows, None], self._offset[rows, None] + k, 0)
        index = self._rows.take(frame, axis=0)  # take: ~5x faster than fancy indexing here at E = 512
        return self._values.take(index, axis=0), index != 0

    def dense(self, row: int) -> tuple[np.ndarray, np.ndarray]:
        """Scenario ``row``'s states (H, M, 4) and presence (H, M) over every frame an episode can
        observe (H = :func:`frames_needed`), absent ones zero."""
        length, offset = int(self._length[row]), int(self._offset[row])
        index = np.zeros((self.frames, self._rows.shape[1]), dtype=np.int32)
        index[:length] = self._rows[offset : offset + length]
        return self._values[index], index != 0

    @property
    def nbytes(self) -> int:
        """Bytes the bank's arrays hold in memory."""
        arrays = (self.sizes, self.filled, self._offset, self._length, self._rows, self._values)
        return sum(a.nbytes for a in arrays)

    # ------------------------------------------------------------ the disk cache
    def save(self) -> Path | None:
        """Write the filled rows to the cache (merged with rows another process wrote meanwhile);
        a no-op without a cache or new rows. An unwritable set directory turns the cache off with
        one warning."""
        if self.path is None or not self._dirty:
            return None
        if self.path.exists():
            self._load(self.path, merge=True)
        if self.filled.all():
            self._trim()
        try:
            self.path.parent.mkdir(exist_ok=True)
            with atomic_path(self.path) as tmp, open(tmp, "wb") as f:
                np.savez(
                    f,
                    key=np.array(json.dumps(self.key, sort_keys=True)),
                    rows=self._rows[: self._n_rows],
                    values=self._values[: self._n_values],
                    offset=self._offset,
                    length=self._length,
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
                rows, values, offset, length, sizes = (data[k] for k in ("rows", "values", "offset", "length", "sizes"))
                if ids != self.ids or rows.shape[1:] != self._rows.shape[1:] or length.max(initial=0) > self.frames:
                    raise ValueError(
                        f"holds {len(ids)} scenarios of {rows.shape[1:]} slots, "
                        f"the set {len(self.ids)} of {self._rows.shape[1:]}"
                    )
                if take.all():  # a fresh bank and a complete file: its arrays, no copies
                    self._rows, self._values, self._offset, self._length = rows, values, offset, length
                    self._n_rows, self._n_values = len(rows), len(values)
                    self.sizes, self.filled = sizes, filled.copy()
                else:
                    for i in np.flatnonzero(take):
                        start, n = int(offset[i]), int(length[i])
                        index = rows[start : start + n]
                        self._put(int(i), values[index], index != 0, sizes[i])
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
