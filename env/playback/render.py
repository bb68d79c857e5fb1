"""Top-down RGB frames of the junction, drawn with matplotlib (Agg, no window, no pyplot).

:class:`FrameRenderer` draws the drivable area once, the scenario's reference path and goal
region when the scenario changes, and per frame only the vehicles (blitting over a cached
background), so a frame costs a few milliseconds. It serves two callers:

- :class:`EnvRenderer`: ``JunctionEnv(render_mode="rgb_array").render()`` (and so Gymnasium's
  ``RecordVideo``) draws the live env;
- :func:`episode_frames`: the frames of a recorded episode (``junction replay --video``).

Colours: the ego red, targets blue, their future states (only those the observation keeps)
as fading light-blue outlines, the goal region green, the reference path a dashed line.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from env.physics.collision import corners
from env.physics.dynamics import VEHICLE1, center_pose
from generate.scenario import target_ids

EGO_COLOUR = "#d62728"
TARGET_COLOUR = "#1f5fbf"
FUTURE_COLOUR = "#9cd0ff"
GOAL_COLOUR = "#2ca02c"
ROAD_COLOUR = "#4a4a4a"
GROUND_COLOUR = "#dfe6d6"
PATH_COLOUR = "#f2c14e"


@functools.lru_cache(maxsize=16)
def junction_centre(net_file: str) -> tuple[float, float]:
    """The net's junction: the node with the most incoming edges."""
    from sumo_net.geometry import read_net

    node = max(read_net(str(net_file)).getNodes(), key=lambda n: len(n.getIncoming()))
    x, y = node.getCoord()[:2]
    return float(x), float(y)


def goal_polygon(road, samples: int = 24) -> np.ndarray:
    """(K, 2) outline of the goal region: path arc lengths ``road.goal_s``, ± the goal lane's
    half width."""
    s = np.linspace(road.goal_s[0], road.goal_s[1], samples)
    grid = np.arange(len(road.xy)) * road.ds
    x, y = np.interp(s, grid, road.xy[:, 0]), np.interp(s, grid, road.xy[:, 1])
    h = np.interp(s, grid, road.heading)
    hw = road.goal_half_width
    left = np.column_stack([x - hw * np.sin(h), y + hw * np.cos(h)])
    right = np.column_stack([x + hw * np.sin(h), y - hw * np.cos(h)])
    return np.concatenate([left, right[::-1]])


def scenario_geometry(scenario_set, scenario, ds: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference path (n, 2) and goal outline (K, 2) of a scenario of ``scenario_set`` (a CommonRoad
    scenario's goal: its goal region's outline)."""
    from env.physics.road import set_road

    road = set_road(scenario_set, scenario, ds)
    if scenario.recorded is not None:
        from env.adapters.adapter import goal_region

        region = goal_region(scenario.recorded)
        region = max(getattr(region, "geoms", [region]), key=lambda p: p.area)
        return road.xy, np.asarray(region.exterior.coords)[:-1, :2]
    return road.xy, goal_polygon(road)


def set_view(scenario_set) -> tuple[object, tuple[float, float]]:
    """(drivable area, view centre) of a set: a CommonRoad map's lanelet union and the centre of its
    intersection's turn lanelets; a generated net's lanes and its junction."""
    from env.physics.road import set_area

    area = set_area(scenario_set)
    lmap = scenario_set.lanelet_map
    if lmap is not None and lmap.turns:
        from shapely.ops import unary_union

        c = unary_union([lmap.get(b).polygon for _, _, b in lmap.turns]).centroid
        return area, (float(c.x), float(c.y))
    if lmap is not None:
        c = area.centroid
        return area, (float(c.x), float(c.y))
    return area, junction_centre(str(scenario_set.net_file))


def _area_path(area):
    from matplotlib.path import Path as MplPath

    polys = getattr(area, "geoms", [area])
    verts, codes = [], []
    for poly in polys:
        for ring in (poly.exterior, *poly.interiors):
            xy = np.asarray(ring.coords)[:, :2]
            verts.append(xy)
            codes.append([MplPath.MOVETO] + [MplPath.LINETO] * (len(xy) - 2) + [MplPath.CLOSEPOLY])
    return MplPath(np.concatenate(verts), np.concatenate(codes))


class FrameRenderer:
    """Frames of one net (width x height pixels) around its junction.

    Args:
        net_file: the ``.net.xml``.
        width, height: frame size [px] (made even, for video encoders).
        half_extent: metres shown from the junction centre to the nearer frame edge.
        max_targets, horizon: sizes of the artist pools (targets, future states per target).
    """

    def __init__(
        self,
        scenario_set,
        width: int = 640,
        height: int = 640,
        half_extent: float = 60.0,
        max_targets: int = 5,
        horizon: int = 4,
    ):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import PathPatch, Polygon

        area, (cx, cy) = set_view(scenario_set)
        self.width, self.height = int(width) // 2 * 2, int(height) // 2 * 2
        dpi = 100
        self.fig = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi, facecolor=GROUND_COLOUR)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        ax.set_facecolor(GROUND_COLOUR)
        r = half_extent / min(self.width, self.height)
        ax.set_xlim(cx - r * self.width, cx + r * self.width)
        ax.set_ylim(cy - r * self.height, cy + r * self.height)
        ax.set_aspect("equal", adjustable="box")
        ax.add_patch(PathPatch(_area_path(area), facecolor=ROAD_COLOUR, edgecolor="none", zorder=0))
        (self._path_line,) = ax.plot([], [], ls=(0, (4, 3)), color=PATH_COLOUR, lw=1.2, zorder=2)
        self._goal = ax.add_patch(
            Polygon(
                np.zeros((3, 2)),
                closed=True,
                facecolor=GOAL_COLOUR,
                alpha=0.45,
                edgecolor=GOAL_COLOUR,
                lw=1.0,
                zorder=1,
                visible=False,
            )
        )

        def pool(n, **kw):
            return [
                ax.add_patch(Polygon(np.zeros((4, 2)), closed=True, animated=True, visible=False, **kw))
                for _ in range(n)
            ]

        self._futures = [
            pool(
                max_targets,
                facecolor="none",
                edgecolor=FUTURE_COLOUR,
                lw=1.2,
                alpha=0.95 - 0.6 * j / max(horizon - 1, 1),
                zorder=3,
            )
            for j in range(horizon)
        ]
        self._targets = pool(max_targets, facecolor=TARGET_COLOUR, edgecolor="white", lw=0.8, zorder=4)
        self._ego = pool(1, facecolor=EGO_COLOUR, edgecolor="white", lw=1.0, zorder=5)[0]
        self._text = ax.text(
            0.015,
            0.985,
            "",
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=10,
            family="monospace",
            color="black",
            animated=True,
            zorder=6,
        )
        self._scenario_key = None
        self._background = None

    # ------------------------------------------------------------ static parts
    def set_scenario(self, key, path_xy: np.ndarray | None, goal_xy: np.ndarray | None) -> None:
        """Reference path and goal region of a scenario (redrawn only when ``key`` changes)."""
        if key == self._scenario_key and self._background is not None:
            return
        self._scenario_key = key
        if path_xy is None:
            self._path_line.set_data([], [])
        else:
            self._path_line.set_data(path_xy[:, 0], path_xy[:, 1])
        self._goal.set_visible(goal_xy is not None)
        if goal_xy is not None:
            self._goal.set_xy(goal_xy)
        self._background = None

    # ------------------------------------------------------------ frames
    def draw(
        self, ego_pose=None, targets=None, present=None, sizes=None, futures=None, future_present=None, text: str = ""
    ) -> np.ndarray:
        """One frame (height, width, 3) uint8.

        Args:
            ego_pose: [x, y, yaw] of the ego centre, or None.
            targets: (n, 4) [x, y, v, heading] at the centre; present: (n,) bool; sizes: (n, 2).
            futures: (K, n, 4) future states to draw as outlines (K <= horizon); future_present: (K, n).
        """
        if self._background is None:
            self.canvas.draw()
            self._background = self.canvas.copy_from_bbox(self.fig.bbox)
        self.canvas.restore_region(self._background)
        n = 0 if targets is None else len(targets)
        if n > len(self._targets):
            raise ValueError(f"{n} targets; this renderer draws at most {len(self._targets)}")
        for j, row in enumerate(self._futures):
            for i, patch in enumerate(row):
                ok = futures is not None and j < len(futures) and i < n and bool(future_present[j, i])
                if ok:
                    st = futures[j, i]
                    patch.set_xy(corners(st[0], st[1], st[3], sizes[i, 0], sizes[i, 1]))
                    patch.set_visible(True)
                    self.ax.draw_artist(patch)
        for i, patch in enumerate(self._targets):
            if i < n and present[i]:
                st = targets[i]
                patch.set_xy(corners(st[0], st[1], st[3], sizes[i, 0], sizes[i, 1]))
                patch.set_visible(True)
                self.ax.draw_artist(patch)
        if ego_pose is not None:
            self._ego.set_xy(corners(ego_pose[0], ego_pose[1], ego_pose[2], VEHICLE1.length, VEHICLE1.width))
            self._ego.set_visible(True)
            self.ax.draw_artist(self._ego)
        if text:
            self._text.set_text(text)
            self._text.set_visible(True)
            self.ax.draw_artist(self._text)
        rgba = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[..., :3])

    def close(self) -> None:
        self.fig.clear()
        self._background = None


class EnvRenderer:
    """Frames of a live :class:`env.adapters.junction_env.JunctionEnv` (what ``env.render()`` returns)."""

    def __init__(self, env, width: int = 640, height: int = 640):
        self.env = env
        cfg = env.config
        self.renderer = FrameRenderer(
            env.scenario_set, width, height, max_targets=cfg.max_targets, horizon=cfg.lookahead
        )

    def frame(self) -> np.ndarray:
        env = self.env
        r = self.renderer
        sc = env.scenario
        if sc is None or not env.started:  # before the first reset, or after close: the road only
            r.set_scenario(None, None, None)
            return r.draw()
        r.set_scenario(sc.id, *scenario_geometry(env.scenario_set, sc, env.config.path_resolution))
        n = len(target_ids(env.scenario_set, sc))
        states, present = env.target_window()
        sizes = env.target_sizes()[:n]
        keep = np.flatnonzero(~env.dropped)
        futures = fut_present = None
        if keep.size:
            futures, fut_present = states[1:][keep][:, :n], present[1:][keep][:, :n]
        return r.draw(
            np.asarray(center_pose(env.ego_state)),
            states[0, :n],
            present[0, :n],
            sizes,
            futures,
            fut_present,
            text=f"{sc.id}  t={env.episode_time:5.1f} s",
        )

    def close(self) -> None:
        self.renderer.close()


def episode_frames(
    episode, scenarios: str | Path | None = None, width: int = 640, height: int = 640, show_future: bool = True
) -> Iterator[np.ndarray]:
    """The frames (one per row, reset first) of a recorded :class:`env.playback.recording.Episode`.

    Future states are drawn where the observation kept them (``episode.dropped``).
    """
    from env.playback.recording import check_episode_set
    from env.task.config import EnvConfig
    from generate.scenario import load_scenario_set

    sset = load_scenario_set(scenarios or episode.header["scenarios_dir"])
    check_episode_set(episode, sset.root)
    sc = sset.by_id(episode.scenario)
    n = len(episode.target_ids)
    r = FrameRenderer(sset, width, height, max_targets=max(n, 1), horizon=episode.header["lookahead"])
    ds = float(episode.header.get("path_resolution", EnvConfig().path_resolution))
    r.set_scenario(sc.id, *scenario_geometry(sset, sc, ds))
    sizes = np.column_stack([episode.target_length, episode.target_width])
    last = len(episode.time) - 1
    try:
        for k in range(last + 1):
            futures = fut_present = None
            keep = np.flatnonzero(~episode.dropped[k]) if show_future else np.array([], int)
            if keep.size:
                fs, fp = episode.future(k)
                keep = keep[keep < len(fs)]
                futures, fut_present = fs[keep], fp[keep]
            text = f"{sc.id}  t={episode.time[k]:5.1f} s"
            if k == last:
                text += f"  {episode.outcome}"
            yield r.draw(
                episode.ego_pose[k],
                episode.target_state[k],
                episode.target_present[k],
                sizes,
                futures,
                fut_present,
                text=text,
            )
    finally:
        r.close()
