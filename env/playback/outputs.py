"""A recorded episode (:mod:`env.playback.recording`) as files: SUMO FCD XML and a video.

- :func:`write_fcd` writes the episode as SUMO floating-car data (``<fcd-export>``), readable
  by sumolib and SUMO's tools, in SUMO's frame (:func:`env.playback.replay.sumo_poses`).
- :func:`write_video` a GIF (Pillow) or an mp4 (ffmpeg) of the env's top-down frames.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from env.playback.display import ReplayError
from env.playback.recording import Episode
from env.playback.replay import ego_id, sumo_poses
from sumo_net.atomic import atomic_path


def write_fcd(episode: Episode, path: str | Path) -> Path:
    """Write the episode as SUMO FCD XML (``<fcd-export><timestep time><vehicle .../>``):
    front-bumper positions and compass angles, like ``sumo --fcd-output``; type ``ego`` or
    ``target``. Written atomically."""
    from lxml import etree

    path = Path(path)
    root = etree.Element("fcd-export")
    ego = ego_id(episode)
    for k, t in enumerate(episode.time):
        step = etree.SubElement(root, "timestep", time=f"{t:.2f}")
        for vid, (x, y, angle, speed) in sumo_poses(episode, k).items():
            etree.SubElement(
                step,
                "vehicle",
                id=vid,
                x=repr(x),
                y=repr(y),
                angle=repr(angle),
                type="ego" if vid == ego else "target",
                speed=repr(speed),
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        etree.ElementTree(root).write(str(tmp), pretty_print=True, xml_declaration=True, encoding="UTF-8")
    return path


def write_video(
    episode: Episode,
    path: str | Path,
    scenarios: str | Path | None = None,
    speed: float = 1.0,
    size: tuple[int, int] = (640, 640),
) -> Path:
    """Render the episode with the env's top-down renderer into a ``.gif`` (Pillow) or an
    ``.mp4`` (needs ``ffmpeg`` on PATH)."""
    from env.playback.render import episode_frames

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ReplayError(f"{path}: video must end in .gif or .mp4")
    ffmpeg = shutil.which("ffmpeg")
    if suffix == ".mp4" and ffmpeg is None:
        raise ReplayError(f"{path}: writing mp4 needs ffmpeg on PATH (apt-get install ffmpeg); or write a .gif")
    fps = (1.0 / episode.step_length) * (speed if speed > 0 else 1.0)
    frames = episode_frames(episode, scenarios, *size)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # the temporary's name has no video suffix: formats are explicit
        if suffix == ".gif":
            from PIL import Image

            images = [Image.fromarray(f) for f in frames]
            images[0].save(
                tmp, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0
            )
        else:
            _ffmpeg(ffmpeg, frames, tmp, fps, size)
    return path


def _ffmpeg(ffmpeg: str, frames, out: Path, fps: float, size: tuple[int, int]) -> None:
    first = next(frames)
    h, w = first.shape[:2]
    cmd = [
        ffmpeg,
        "-y",
        "-loglevel",
        "error",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-s",
        f"{w}x{h}",
        "-r",
        f"{fps:g}",
        "-i",
        "-",
        "-pix_fmt",
        "yuv420p",
        "-f",
        "mp4",
        str(out),
    ]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        proc.stdin.write(first.tobytes())
        for f in frames:
            proc.stdin.write(f.tobytes())
        proc.stdin.close()
    except BrokenPipeError:
        pass
    err = proc.stderr.read().decode(errors="replace")
    if proc.wait() != 0:
        raise ReplayError(f"ffmpeg failed writing {out}: {err.strip()}")
