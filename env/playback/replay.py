"""Replaying a recorded episode (:mod:`env.playback.recording`) in sumo-gui.

- :class:`SumoGuiReplay` opens sumo-gui through TraCI on the scenario's net and puts the ego
  and the targets at their recorded poses, row by row (``vehicle.moveToXY`` with
  ``keepRoute=2``: exact position and angle, anywhere on or off the road). The ego has its own
  red vType with the KS1 size, the goal region is a green polygon, the reference path a
  yellow line, and the view is centred on the junction (or tracks the ego).
- :func:`sumo_poses` gives a row's poses in SUMO's frame; :mod:`env.playback.outputs` writes
  them as FCD XML, or the episode as a video. The display (sumo-gui's binary, a private Xvfb)
  is :mod:`env.playback.display`.

Poses go to SUMO's frame only through :mod:`env.physics.coordinates` (front bumper, compass degrees).
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from env.physics.coordinates import centre_to_front, heading_to_sumo_angle
from env.playback.display import ReplayError, sumo_gui_binary, virtual_display  # noqa: F401 (re-exported)
from env.playback.recording import Episode, check_episode_set

EGO_ID = "ego"
EGO_TYPE = "replay_ego"
EGO_RGBA = (230, 20, 20, 255)
TARGET_RGBA = (40, 110, 230, 255)
GOAL_RGBA = (40, 200, 60, 110)
PATH_RGBA = (245, 190, 40, 255)
VIEW = "View #0"


# ---------------------------------------------------------------- poses in SUMO's frame


def sumo_poses(episode: Episode, k: int) -> dict[str, tuple[float, float, float, float]]:
    """Vehicle id -> (x, y, angle, speed) of row ``k`` in SUMO's frame (front bumper, compass
    degrees); the ego first, then the targets present at row ``k``."""
    ego_x, ego_y, ego_yaw = episode.ego_pose[k]
    length = episode.ego_size[0]
    fx, fy = centre_to_front(ego_x, ego_y, ego_yaw, length)
    out = {
        ego_id(episode): (float(fx), float(fy), float(heading_to_sumo_angle(ego_yaw)), float(episode.ego_state[k, 3]))
    }
    st = episode.target_state[k]
    for i in np.flatnonzero(episode.target_present[k]):
        x, y, v, h = st[i]
        fx, fy = centre_to_front(x, y, h, episode.target_length[i])
        out[str(episode.target_ids[i])] = (float(fx), float(fy), float(heading_to_sumo_angle(h)), float(v))
    return out


def ego_id(episode: Episode) -> str:
    ids = set(map(str, episode.target_ids))
    vid = EGO_ID
    while vid in ids:
        vid += "_"
    return vid


# ---------------------------------------------------------------- sumo-gui


class SumoGuiReplay:
    """An episode in sumo-gui, driven through TraCI (use as a context manager).

    Args:
        episode: the recorded episode.
        scenarios: the scenario set directory (default: the one named in the episode).
        speed: replay speed (1 = real time; 0 = as fast as possible).
        track: the view follows the ego instead of staying on the junction.
        half_extent: metres shown from the view centre to the nearer window edge.
        window: sumo-gui window size [px].
        keep_open: leave sumo-gui open at the end (interactive use).
    """

    def __init__(
        self,
        episode: Episode,
        scenarios: str | Path | None = None,
        speed: float = 1.0,
        track: bool = False,
        half_extent: float = 40.0,
        window: tuple[int, int] = (1200, 900),
        keep_open: bool = False,
        extra_args: tuple[str, ...] = (),
    ):
        from env.playback.render import scenario_geometry, set_view
        from generate.scenario import load_scenario_set

        self.episode = episode
        self.sset = load_scenario_set(scenarios or episode.header["scenarios_dir"])
        check_episode_set(episode, self.sset.root)  # the same ids in another set draw the wrong goal
        self.scenario = self.sset.by_id(episode.scenario)
        ds = float(episode.header.get("path_resolution", 0.25))
        self.path_xy, self.goal_xy = scenario_geometry(self.sset, self.scenario, ds)
        self.centre = set_view(self.sset)[1]
        self.speed, self.track, self.half_extent = float(speed), track, float(half_extent)
        self.window, self.keep_open, self.extra_args = window, keep_open, tuple(extra_args)
        self.ego = ego_id(episode)
        self.conn = None
        self._label = f"replay-{os.getpid()}-{id(self)}"
        self._in_sim: set[str] = set()
        self._last_wall = None

    # ------------------------------------------------------------ lifecycle
    def __enter__(self) -> SumoGuiReplay:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        import traci

        ep = self.episode
        cmd = [
            sumo_gui_binary(),
            "-n",
            str(self.sset.net_file),
            "--start",
            "--step-length",
            repr(ep.step_length),
            "--window-size",
            f"{self.window[0]},{self.window[1]}",
            "--window-pos",
            "0,0",
            "--delay",
            "0",
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--collision.action",
            "none",
            "--time-to-teleport",
            "-1",
            *self.extra_args,
        ]
        if not self.keep_open:
            cmd.append("--quit-on-end")
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # traci prints " Retrying in 1 seconds"
                traci.start(cmd, label=self._label, stdout=subprocess.DEVNULL, doSwitch=False)
        except Exception as exc:  # traci raises FatalTraCIError / TraCIException / OSError
            raise ReplayError(f"sumo-gui did not start ({' '.join(cmd[:3])} ...): {exc}") from exc
        self.conn = c = traci.getConnection(self._label)
        length, width = ep.ego_size
        self._vtype(EGO_TYPE, length, width, EGO_RGBA)
        for vid, tl, tw in zip(ep.target_ids, ep.target_length, ep.target_width, strict=True):
            self._vtype(f"replay_{vid}", float(tl), float(tw), TARGET_RGBA)
        edge = next(e for e in c.edge.getIDList() if not e.startswith(":"))
        c.route.add("replay_route", [edge])
        c.polygon.add("goal", [tuple(p) for p in self.goal_xy], GOAL_RGBA, fill=True, polygonType="goal", layer=5)
        c.polygon.add(
            "reference_path",
            [tuple(p) for p in self.path_xy[::4]],
            PATH_RGBA,
            fill=False,
            polygonType="path",
            layer=6,
            lineWidth=0.3,
        )
        with contextlib.suppress(Exception):
            c.gui.setSchema(VIEW, "real world")
        c.gui.setOffset(VIEW, *self.centre)
        (x0, y0), (x1, y1) = c.gui.getBoundary(VIEW)
        c.gui.setZoom(VIEW, c.gui.getZoom(VIEW) * min(x1 - x0, y1 - y0) / (2 * self.half_extent))

    def _vtype(self, type_id: str, length: float, width: float, rgba) -> None:
        vt = self.conn.vehicletype
        vt.copy("DEFAULT_VEHTYPE", type_id)
        vt.setLength(type_id, length)
        vt.setWidth(type_id, width)
        vt.setMinGap(type_id, 0.0)
        vt.setColor(type_id, rgba)
        vt.setShapeClass(type_id, "passenger/sedan")

    def close(self) -> None:
        if self.conn is None:
            return
        conn, self.conn = self.conn, None
        with contextlib.suppress(Exception):
            conn.close(wait=True)

    # ------------------------------------------------------------ rows
    def show(self, k: int) -> dict[str, tuple[float, float, float]]:
        """Put every vehicle at its pose of row ``k``, advance SUMO one step and return what
        SUMO reports back: id -> (x, y, angle) in SUMO's frame."""
        self._place(k)
        self.conn.simulationStep()
        if self.track and k == 0:
            self.conn.gui.trackVehicle(VIEW, self.ego)
        self._pace()
        v = self.conn.vehicle
        return {vid: (*v.getPosition(vid), v.getAngle(vid)) for vid in self._in_sim}

    def _place(self, k: int) -> None:
        v = self.conn.vehicle
        poses = sumo_poses(self.episode, k)
        for vid in sorted(self._in_sim - poses.keys()):
            v.remove(vid)
            self._in_sim.discard(vid)
        for vid, (x, y, angle, speed) in poses.items():
            if vid not in self._in_sim:
                v.add(vid, "replay_route", typeID=EGO_TYPE if vid == self.ego else f"replay_{vid}", depart="now")
                v.setSpeedMode(vid, 0)
                v.setLaneChangeMode(vid, 0)
                self._in_sim.add(vid)
            v.moveToXY(vid, "", -1, x, y, angle=angle, keepRoute=2)
            v.setSpeed(vid, speed)  # what the GUI shows; moveToXY fixes the pose

    def _pace(self) -> None:
        if self.speed <= 0:
            return
        now = time.monotonic()
        if self._last_wall is not None:
            wait = self.episode.step_length / self.speed - (now - self._last_wall)
            if wait > 0:
                time.sleep(wait)
        self._last_wall = time.monotonic()

    def screenshot(self, k: int, path: str | Path, size: tuple[int, int] | None = None, timeout: float = 20.0) -> Path:
        """Save the view showing row ``k`` (which must be the row last shown) as an image.

        sumo-gui writes a screenshot at the next simulation step, so the row's poses are
        placed again and SUMO steps once more (the poses do not change)."""
        path = Path(path).resolve()
        path.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        w, h = size or (-1, -1)
        self.conn.gui.screenshot(VIEW, str(path), w, h)
        self._place(k)
        self.conn.simulationStep()
        deadline = time.monotonic() + timeout
        while not (path.exists() and path.stat().st_size > 0):
            if time.monotonic() > deadline:
                raise ReplayError(f"sumo-gui wrote no screenshot {path} within {timeout:.0f} s")
            time.sleep(0.05)
        time.sleep(0.1)  # let the writer finish the file
        return path

    def run(
        self,
        screenshot: str | Path | None = None,
        screenshot_step: int | None = None,
        on_row: Callable[[int, dict], None] | None = None,
        stop_after_screenshot: bool = False,
    ) -> None:
        """Show every row; take ``screenshot`` at row ``screenshot_step`` (default: the last)."""
        last = len(self.episode.time) - 1
        shot_at = last if screenshot_step is None else screenshot_step
        if not -last - 1 <= shot_at <= last:
            raise ReplayError(f"--screenshot-step {shot_at} is outside the episode's rows 0..{last}")
        shot_at %= last + 1
        for k in range(last + 1):
            readback = self.show(k)
            if on_row is not None:
                on_row(k, readback)
            if screenshot is not None and k == shot_at:
                self.screenshot(k, screenshot)
                if stop_after_screenshot:
                    return
