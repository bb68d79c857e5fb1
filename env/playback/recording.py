"""Whole episodes saved to compact ``.npz`` files, for replay in sumo-gui, FCD export and video.

:class:`EpisodeRecorder` wraps any :class:`env.adapters.junction_env.JunctionEnv` (directly or under
other wrappers) and writes one file per episode into a directory when the episode ends.
:func:`load_episode` reads one back and refuses a truncated, corrupt or foreign file with an
:class:`EpisodeFormatError` that names the file.

File format ``sumo-junction-rl/episode``, version 2: a NumPy ``.npz`` (zip, compressed) whose
entry ``header`` is a JSON string (format, version, scenario id, scenarios directory, step
length, outcome, the content hash of the scenario set (``scenario_set_hash``, see
:func:`generate.scenario.scenario_set_hash`), the docs of every field, ...) and whose other entries are the arrays of
:data:`FIELDS`. With T steps, rows ``0..T`` are the states after ``reset`` and after each
step; ``n`` is the scenario's number of targets; N the look-ahead. All poses are in our frame:
metres in the net's coordinates, headings in radians counter-clockwise from +x, target
positions at the vehicle centre (:mod:`env.physics.coordinates` converts to SUMO's frame).
Version 1 files (before the scenario-set hash) are refused with a message to re-record them:
without the hash a replay cannot tell whether a scenario set is the one recorded.
Files are written atomically (a temporary file in the same directory, then a link/rename),
so a reader never sees a half-written episode. Every file is sealed with the SHA-256 of its bytes
(:mod:`sumo_net.integrity`), checked before numpy parses it; files written before the seal are checked
by zip's CRC of every member instead.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from env.physics.dynamics import VEHICLE1, center_pose
from env.task.reward import REWARD_TERMS
from generate.paths import pid_alive
from generate.scenario import scenario_set_hash, target_ids
from sumo_net.config_io import is_finite_number
from sumo_net.errors import JunctionError
from sumo_net.integrity import IntegrityError, check_zip, seal

FORMAT = "sumo-junction-rl/episode"
VERSION = 2  # 2: the header holds ``scenario_set_hash``
PARTIAL = ".partial-"  # temporaries: .partial-PID-SCENARIO-XXXX.npz.tmp, renamed when complete

#: name -> (dtype kind, shape in symbols, doc). Symbols: T steps, n targets, N look-ahead, A action size.
FIELDS: dict[str, tuple[str, tuple[str, ...], str]] = {
    "time": ("f", ("T+1",), "ego clock [s]: 0 after reset, then k * step_length"),
    "ego_state": ("f", ("T+1", 5), "KS1 state [x, y, steer, v, yaw] at the rear axle [m, m, rad, m/s, rad]"),
    "ego_pose": (
        "f",
        ("T+1", 3),
        "ego centre pose [x, y, yaw] (centre of gravity, see env.physics.dynamics.center_pose)",
    ),
    "action": ("f", ("T", "A"), "the action passed to step k+1, as given (the env clips it to [-1, 1])"),
    "reward": ("f", ("T",), "reward of step k+1"),
    "reward_terms": ("f", ("T", len(REWARD_TERMS)), "reward terms of step k+1, columns header['reward_terms']"),
    "dropped": ("b", ("T+1", "N"), "future state i+1 was dropped from the observation at row k"),
    "target_ids": ("U", ("n",), "target ids of the scenario (slot order)"),
    "target_length": ("f", ("n",), "target lengths [m]"),
    "target_width": ("f", ("n",), "target widths [m]"),
    "target_state": ("f", ("T+1", "n", 4), "target states [x, y, v, heading] at the centre; 0 when absent"),
    "target_present": ("b", ("T+1", "n"), "target is in the simulation at row k"),
    "lookahead_state": ("f", ("N", "n", 4), "target states of the N steps after the last row (ground truth)"),
    "lookahead_present": ("b", ("N", "n"), "presence of those states"),
}


class EpisodeFormatError(JunctionError, ValueError):
    """A file is not a readable episode of this format and version."""


@dataclass(frozen=True)
class Episode:
    """One recorded episode (arrays as in :data:`FIELDS`, ``header`` the JSON header)."""

    path: Path | None
    header: dict
    time: np.ndarray
    ego_state: np.ndarray
    ego_pose: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    reward_terms: np.ndarray
    dropped: np.ndarray
    target_ids: np.ndarray
    target_length: np.ndarray
    target_width: np.ndarray
    target_state: np.ndarray
    target_present: np.ndarray
    lookahead_state: np.ndarray
    lookahead_present: np.ndarray

    @property
    def steps(self) -> int:
        return len(self.reward)

    @property
    def scenario(self) -> str:
        return self.header["scenario"]

    @property
    def outcome(self) -> str:
        return self.header["outcome"]

    @property
    def step_length(self) -> float:
        return float(self.header["step_length"])

    @property
    def ego_size(self) -> tuple[float, float]:
        return float(self.header["ego"]["length"]), float(self.header["ego"]["width"])

    def term(self, name: str) -> np.ndarray:
        """One reward term per step (``advance_long`` ... ``dropout_bonus``)."""
        return self.reward_terms[:, list(self.header["reward_terms"]).index(name)]

    def future(self, k: int, horizon: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Target states and presence of rows k+1 .. k+horizon (default N), look-ahead included."""
        horizon = self.header["lookahead"] if horizon is None else horizon
        states = np.concatenate([self.target_state, self.lookahead_state])[k + 1 : k + 1 + horizon]
        present = np.concatenate([self.target_present, self.lookahead_present])[k + 1 : k + 1 + horizon]
        return states, present


# ---------------------------------------------------------------- the wrapper


class EpisodeRecorder(gym.Wrapper):
    """Record every episode of a JunctionEnv into ``directory`` (one ``.npz`` per episode).

    A file is written when an episode terminates or is truncated (outcome from ``info``,
    ``"truncated"`` if there is none), and also when ``reset`` or ``close`` cuts an episode
    that had at least one step (outcome ``"unfinished"``). :attr:`paths` lists what was written.
    """

    def __init__(self, env: gym.Env, directory: str | Path):
        super().__init__(env)
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        remove_stale_partials(self.directory)
        self.paths: list[Path] = []
        self._rows: dict[str, list] | None = None
        self.set_hash = scenario_set_hash(env.unwrapped.scenario_set.root)

    @property
    def last_path(self) -> Path | None:
        return self.paths[-1] if self.paths else None

    # ------------------------------------------------------------ gym API
    def reset(self, *, seed=None, options=None):
        self._flush("unfinished")
        obs, info = self.env.reset(seed=seed, options=options)
        self._rows = {
            k: []
            for k in (
                "time",
                "ego_state",
                "dropped",
                "target_state",
                "target_present",
                "action",
                "reward",
                "reward_terms",
            )
        }
        self._snapshot(None)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._rows is not None:
            rows = self._rows
            rows["action"].append(np.array(action, dtype=np.float64).reshape(-1))
            rows["reward"].append(float(reward))
            rows["reward_terms"].append([float(info.get(k, 0.0)) for k in REWARD_TERMS])
            self._snapshot(info)
            if terminated or truncated:
                self._flush(info.get("outcome", "truncated" if truncated else "unknown"), force=True)
        return obs, reward, terminated, truncated, info

    def close(self):
        try:
            self._flush("unfinished")
        finally:
            super().close()

    # ------------------------------------------------------------ recording
    def _snapshot(self, info: dict | None) -> None:
        base = self.env.unwrapped
        n = len(target_ids(base.scenario_set, base.scenario))
        states, present = base.target_window()
        rows = self._rows
        rows["time"].append(len(rows["time"]) * base.config.step_length)
        rows["ego_state"].append(base.ego_state)
        rows["target_state"].append(states[0, :n].copy())
        rows["target_present"].append(present[0, :n].copy())
        if info is not None and "dropped" in info:
            rows["dropped"].append(np.asarray(info["dropped"], dtype=bool).copy())
        else:
            rows["dropped"].append(base.dropped)

    def _flush(self, outcome: str, force: bool = False) -> None:
        rows, self._rows = self._rows, None
        if rows is None or (not force and not rows["reward"]):
            return
        base = self.env.unwrapped
        ids = target_ids(base.scenario_set, base.scenario)
        n = len(ids)
        states, present = base.target_window()
        lengths, widths = base.target_sizes().T
        ego_state = np.asarray(rows["ego_state"], dtype=np.float64).reshape(-1, 5)
        cx, cy, yaw = center_pose(ego_state, VEHICLE1)
        n_act = base.action_space.shape[0]
        arrays = {
            "time": np.asarray(rows["time"], dtype=np.float64),
            "ego_state": ego_state,
            "ego_pose": np.stack([cx, cy, yaw], axis=-1),
            "action": np.asarray(rows["action"], dtype=np.float64).reshape(-1, n_act),
            "reward": np.asarray(rows["reward"], dtype=np.float64),
            "reward_terms": np.asarray(rows["reward_terms"], dtype=np.float64).reshape(-1, len(REWARD_TERMS)),
            "dropped": np.asarray(rows["dropped"], dtype=bool).reshape(len(rows["time"]), -1),
            "target_ids": np.array(ids, dtype=str).reshape(n),
            "target_length": np.asarray(lengths[:n], dtype=np.float64).copy(),
            "target_width": np.asarray(widths[:n], dtype=np.float64).copy(),
            "target_state": np.asarray(rows["target_state"], dtype=np.float64).reshape(-1, n, 4),
            "target_present": np.asarray(rows["target_present"], dtype=bool).reshape(-1, n),
            "lookahead_state": states[1:, :n].copy(),
            "lookahead_present": present[1:, :n].copy(),
        }
        sc = base.scenario
        header = {
            "format": FORMAT,
            "version": VERSION,
            "scenario": sc.id,
            "split": sc.split,
            "scenarios_dir": str(Path(base.scenario_set.root).resolve()),
            "scenario_set_hash": self.set_hash,
            "layout": base.scenario_set.layout.kind,
            "step_length": base.config.step_length,
            "lookahead": base.config.lookahead,
            "path_resolution": base.config.path_resolution,
            # replay: targets blind to the ego; reactive: they answered it (the states are what they did)
            "traffic": base.config.traffic,
            "steps": len(rows["reward"]),
            "outcome": outcome,
            "total_reward": float(np.sum(arrays["reward"])),
            "curriculum": getattr(base.curriculum, "name", None),
            "evaluation": bool(getattr(base.curriculum, "evaluation", False)),
            "ego": {
                "length": VEHICLE1.length,
                "width": VEHICLE1.width,
                "b": VEHICLE1.b,
                "lane": sc.ego.lane,
                "s": sc.ego.s,
            },
            "goal": {
                "lane": sc.goal.lane,
                "direction": sc.goal.direction,
                "s_min": sc.goal.s_min,
                "s_max": sc.goal.s_max,
                "heading_tolerance": sc.goal.heading_tolerance,
            },
            "reward_terms": list(REWARD_TERMS),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "fields": {k: {"shape": list(shape), "doc": doc} for k, (_, shape, doc) in FIELDS.items()},
        }
        self.paths.append(save_episode(self.directory, header, arrays))


# ---------------------------------------------------------------- files


def save_episode(directory: Path, header: dict, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``header`` + ``arrays`` atomically as ``DIR/<scenario>-<k>.npz`` (k: first free)."""
    directory = Path(directory)
    fd, tmp = tempfile.mkstemp(prefix=f"{PARTIAL}{os.getpid()}-{header['scenario']}-", suffix=".npz.tmp", dir=directory)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; an episode is an ordinary file
        buf = io.BytesIO()
        np.savez_compressed(buf, header=np.array(json.dumps(header)), **arrays)
        with os.fdopen(fd, "wb") as f:
            f.write(seal(buf.getvalue()))  # every byte covered by a SHA-256 (sumo_net.integrity)
            f.flush()
            os.fsync(f.fileno())
        for k in range(100_000):
            final = directory / f"{header['scenario']}-{k:03d}.npz"
            if final.exists():
                continue
            try:
                os.link(tmp, final)  # atomic and never overwrites (another process may race us)
            except FileExistsError:
                continue
            except OSError:  # no hard links on this file system
                os.replace(tmp, final)
            return final
        raise FileExistsError(f"{directory}: no free file name for scenario {header['scenario']!r}")
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def remove_stale_partials(directory: Path) -> None:
    """Delete the temporaries of writers killed mid-write (their pid no longer exists)."""
    for p in Path(directory).glob(f"{PARTIAL}*.npz.tmp"):
        pid = p.name[len(PARTIAL) :].split("-", 1)[0]
        if pid.isdigit() and not pid_alive(int(pid)):
            p.unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def load_episode(path: str | Path) -> Episode:
    """Read and validate an episode file; any problem raises :class:`EpisodeFormatError`
    naming ``path``."""
    path = Path(path)
    if not path.is_file():
        raise EpisodeFormatError(f"{path}: no such episode file")
    try:
        check_zip(path)  # before numpy parses anything: a flipped bit is found, not loaded
    except (IntegrityError, OSError) as exc:
        raise EpisodeFormatError(f"{path}: truncated or corrupt episode file ({exc})") from None
    try:
        with np.load(path, allow_pickle=False) as data:
            names = set(data.files)
            if "header" not in names:
                raise EpisodeFormatError(f"{path}: not a {FORMAT} file (no 'header' entry)")
            header = json.loads(str(data["header"][()]))
            _check_header(path, header)
            missing = sorted(set(FIELDS) - names)
            if missing:
                raise EpisodeFormatError(f"{path}: missing field(s) {', '.join(missing)}")
            arrays = {k: data[k] for k in FIELDS}
    except EpisodeFormatError:
        raise
    except Exception as exc:  # numpy's parser (its tokenizer too) raises anything on crafted bytes: name the file
        raise EpisodeFormatError(f"{path}: truncated or corrupt episode file ({type(exc).__name__}: {exc})") from None
    _check_arrays(path, header, arrays)
    return Episode(path=path, header=header, **arrays)


def check_episode_set(episode: Episode, root: str | Path) -> None:
    """Refuse a scenario set other than the one the episode was recorded on.

    Raises:
        EpisodeFormatError: the content hash of ``root`` differs from the episode's
            (a set with the same ids but other nets, routes, egos or goals).
    """
    got = scenario_set_hash(root)
    want = episode.header["scenario_set_hash"]
    if got != want:
        raise EpisodeFormatError(
            f"{episode.path}: recorded on another scenario set than {root} (content hash {want[:12]}..., "
            f"{root} has {got[:12]}...); pass the set it was recorded on with --scenarios"
        )


def _check_header(path: Path, header) -> None:
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        got = header.get("format") if isinstance(header, dict) else type(header).__name__
        raise EpisodeFormatError(f"{path}: header 'format' must be {FORMAT!r}, got {got!r}")
    if header.get("version") != VERSION:
        hint = (
            " (version 1 does not identify its scenario set; record it again with `junction eval --record`)"
            if header.get("version") == 1
            else ""
        )
        raise EpisodeFormatError(
            f"{path}: header 'version' is {header.get('version')!r}; this code reads version {VERSION}{hint}"
        )
    for key in (
        "scenario",
        "scenarios_dir",
        "scenario_set_hash",
        "step_length",
        "lookahead",
        "steps",
        "outcome",
        "total_reward",
        "ego",
        "reward_terms",
    ):
        if key not in header:
            raise EpisodeFormatError(f"{path}: header lacks {key!r}")
    for key, ok in _HEADER_TYPES.items():
        if not ok(header[key]):
            raise EpisodeFormatError(f"{path}: header {key!r} has a bad value {header[key]!r}")
    resolution = header.get("path_resolution", 1.0)  # optional in the header
    if not (is_finite_number(resolution) and resolution > 0):
        raise EpisodeFormatError(f"{path}: header 'path_resolution' has a bad value {resolution!r}")


def _count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 10**7


_HEADER_TYPES = {
    "scenario": lambda v: isinstance(v, str) and v != "",
    "scenarios_dir": lambda v: isinstance(v, str),
    "scenario_set_hash": lambda v: isinstance(v, str),
    "step_length": lambda v: is_finite_number(v) and v > 0,
    "lookahead": _count,
    "steps": _count,
    "outcome": lambda v: isinstance(v, str),
    "total_reward": is_finite_number,
    "ego": lambda v: isinstance(v, dict) and all(is_finite_number(v.get(k)) and v[k] > 0 for k in ("length", "width")),
    "reward_terms": lambda v: v == list(REWARD_TERMS),
}


def _check_arrays(path: Path, header: dict, arrays: dict[str, np.ndarray]) -> None:
    t = int(header["steps"])
    sizes = {
        "T": t,
        "T+1": t + 1,
        "N": int(header["lookahead"]),
        "n": len(arrays["target_ids"]),
        "A": arrays["action"].shape[1] if arrays["action"].ndim == 2 else -1,
    }
    for name, (kind, shape, _) in FIELDS.items():
        a = arrays[name]
        want = tuple(sizes[s] if isinstance(s, str) else s for s in shape)
        if a.shape != want:
            raise EpisodeFormatError(f"{path}: field {name!r} has shape {a.shape}, expected {want} ({shape})")
        if a.dtype.kind != kind:
            raise EpisodeFormatError(f"{path}: field {name!r} has dtype {a.dtype}, expected kind {kind!r}")
        if kind == "f" and not np.all(np.isfinite(a)):
            raise EpisodeFormatError(f"{path}: field {name!r} holds NaN or infinite values")
