"""``junction replay``: watch a recorded episode in sumo-gui; export it as FCD XML or a video.

Episodes come from :class:`env.playback.recording.EpisodeRecorder` (e.g. ``junction eval --record DIR``).
Without a ``DISPLAY`` sumo-gui runs under a private Xvfb (for ``--screenshot``).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WIDTHxHEIGHT, got {text!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"size out of range: {text!r}")
    return w, h


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="replay a recorded episode in sumo-gui (screenshot, FCD XML, video)",
        description="Watch a recorded episode (junction eval --record DIR) in sumo-gui; export it as "
        "SUMO FCD XML or a top-down video. Without a DISPLAY, sumo-gui runs under a "
        "private Xvfb.",
    )
    p.add_argument("episode", type=Path, metavar="EPISODE", help="an episode .npz written by --record")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed, 1 = real time, 0 = as fast as possible")
    p.add_argument("--screenshot", type=Path, metavar="PNG", help="save sumo-gui's view as an image")
    p.add_argument(
        "--screenshot-step",
        type=int,
        metavar="K",
        help="row of the screenshot (0 = after reset; negative counts from the end; default: the last)",
    )
    p.add_argument("--fcd", type=Path, metavar="OUT.xml", help="write the episode as SUMO FCD XML")
    p.add_argument("--video", type=Path, metavar="OUT.gif|mp4", help="render the episode top-down into a video")
    p.add_argument("--video-size", type=_size, default=(640, 640), metavar="WxH", help="video frame size [px]")
    p.add_argument(
        "--scenarios",
        type=Path,
        metavar="DIR",
        help="the scenario set (default: the directory recorded in the episode)",
    )
    p.add_argument("--no-gui", action="store_true", help="only write --fcd / --video, do not open sumo-gui")
    p.add_argument("--headless", action="store_true", help="run sumo-gui under Xvfb even if DISPLAY is set")
    p.add_argument("--track", action="store_true", help="the view follows the ego (default: the junction)")
    p.add_argument(
        "--zoom-extent",
        type=float,
        default=40.0,
        metavar="M",
        help="metres shown from the view centre to the nearer window edge",
    )
    p.add_argument("--window-size", type=_size, default=(1200, 900), metavar="WxH", help="sumo-gui window size")
    p.add_argument("--keep-open", action="store_true", help="leave sumo-gui open at the end (needs a display)")
    p.set_defaults(func=run_replay)


def _check_outputs(args: argparse.Namespace) -> None:
    """Every output path, before sumo-gui or the renderer starts."""
    from generate.paths import check_output_file

    if args.fcd:
        check_output_file(args.fcd, (".xml",), what="--fcd")
    if args.video:
        check_output_file(args.video, (".gif", ".mp4"), what="--video")
    if args.screenshot:
        check_output_file(
            args.screenshot,
            (".png", ".jpg", ".jpeg", ".bmp", ".gif", ".svg", ".eps", ".pdf", ".ps"),
            what="--screenshot",
        )


def run_replay(args: argparse.Namespace) -> int:
    from traci.exceptions import FatalTraCIError, TraCIException

    from env.playback.display import ReplayError, virtual_display
    from env.playback.outputs import write_fcd, write_video
    from env.playback.recording import EpisodeFormatError, check_episode_set, load_episode
    from env.playback.replay import SumoGuiReplay
    from generate.paths import OutputPathError
    from generate.scenario import ScenarioError, load_scenario_set

    try:
        _check_outputs(args)
        episode = load_episode(args.episode)
        scenarios = args.scenarios
        if scenarios is None and not Path(episode.header["scenarios_dir"]).is_dir():
            raise ScenarioError(
                f"{args.episode}: its scenario set {episode.header['scenarios_dir']} is gone; pass --scenarios DIR"
            )
        load_scenario_set(scenarios or episode.header["scenarios_dir"]).by_id(episode.scenario)  # fail early
        check_episode_set(episode, scenarios or episode.header["scenarios_dir"])
        print(
            f"{args.episode}: scenario {episode.scenario}, {episode.steps} steps, outcome {episode.outcome}, "
            f"reward {episode.header['total_reward']:.1f}"
        )
        if args.fcd:
            print(f"FCD: {write_fcd(episode, args.fcd)}")
        if args.video:
            print(f"video: {write_video(episode, args.video, scenarios, args.speed, args.video_size)}")
        if args.no_gui:
            if args.screenshot:
                raise ReplayError("--screenshot needs sumo-gui; drop --no-gui")
            return 0
        if args.keep_open and (args.headless or not os.environ.get("DISPLAY")):
            raise ReplayError("--keep-open needs a display (DISPLAY is unset or --headless was given)")
        with (
            virtual_display(force=args.headless),
            SumoGuiReplay(
                episode,
                scenarios,
                speed=args.speed,
                track=args.track,
                half_extent=args.zoom_extent,
                window=args.window_size,
                keep_open=args.keep_open,
            ) as replay,
        ):
            replay.run(screenshot=args.screenshot, screenshot_step=args.screenshot_step)
        if args.screenshot:
            print(f"screenshot: {args.screenshot}")
    except (EpisodeFormatError, ScenarioError, ReplayError, OutputPathError, FileNotFoundError) as exc:
        print(f"junction replay: error: {exc}", file=sys.stderr)
        return 2
    except (TraCIException, FatalTraCIError) as exc:  # e.g. the sumo-gui window was closed
        print(f"junction replay: sumo-gui stopped the replay: {exc}", file=sys.stderr)
        return 1
    return 0
