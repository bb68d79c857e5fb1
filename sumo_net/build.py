"""Build ``.net.xml`` files: plain XML (nodes, edges) written with lxml, then netconvert.

Builds are cached under :func:`cache_dir` by a hash of the layout's parameters, the number of
tiles and the SUMO version, and written atomically. netconvert's errors and warnings become
:class:`NetBuildError` exceptions that name the layout.
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import tempfile
from pathlib import Path

from lxml import etree

from sumo_net.atomic import atomic_path
from sumo_net.errors import JunctionError
from sumo_net.layout import ARM_DIRECTIONS, Layout

SUMO_VERSION = "1.28.0"


class NetBuildError(JunctionError, RuntimeError):
    """netconvert failed or warned while building a layout."""


def netconvert_binary() -> Path:
    """The ``netconvert`` shipped by the ``eclipse-sumo`` wheel."""
    import sumo  # the eclipse-sumo wheel; sets SUMO_HOME

    path = Path(sumo.SUMO_HOME) / "bin" / "netconvert"
    if not path.exists():
        raise NetBuildError(f"netconvert not found at {path}; is the eclipse-sumo wheel installed?")
    return path


def cache_dir() -> Path:
    """Where built nets are kept: ``$SUMO_JUNCTION_CACHE`` or ``~/.cache/sumo-junction-rl``."""
    root = os.environ.get("SUMO_JUNCTION_CACHE") or Path.home() / ".cache" / "sumo-junction-rl"
    return Path(root) / "nets"


def tile_prefix(tile: int | None) -> str:
    """Id prefix of tile ``tile`` in a tiled net (``""`` for a single junction)."""
    return "" if tile is None else f"k{tile}_"


def tile_spacing(layout: Layout) -> float:
    """Distance [m] between the centres of neighbouring tiles: no geometry can touch."""
    return 2.0 * layout.arm_length + 100.0


def tile_origin(layout: Layout, tile: int, tiles: int) -> tuple[float, float]:
    """Centre [m] of tile ``tile`` among ``tiles`` laid out on a square grid."""
    cols = math.ceil(math.sqrt(tiles))
    row, col = divmod(tile, cols)
    d = tile_spacing(layout)
    return col * d, row * d


def plain_xml(layout: Layout, tiles: int | None = None) -> tuple[etree._Element, etree._Element]:
    """The plain ``nodes`` and ``edges`` XML of a layout, or of ``tiles`` disjoint copies."""
    nodes = etree.Element("nodes")
    edges = etree.Element("edges")
    for tile in [None] if tiles is None else range(tiles):
        ox, oy = (0.0, 0.0) if tile is None else tile_origin(layout, tile, tiles)
        p = tile_prefix(tile)
        etree.SubElement(nodes, "node", id=f"{p}C", x=_f(ox), y=_f(oy), type=layout.junction_type)
        for arm in layout.arms:
            dx, dy = ARM_DIRECTIONS[arm]
            x, y = ox + dx * layout.arm_length, oy + dy * layout.arm_length
            etree.SubElement(nodes, "node", id=f"{p}{arm}", x=_f(x), y=_f(y), type="dead_end")
            common = {
                "numLanes": str(layout.lanes),
                "speed": _f(layout.speed_limit),
                "width": _f(layout.lane_width),
                "priority": "2" if layout.is_major(arm) else "1",
            }
            etree.SubElement(edges, "edge", id=f"{p}{arm}_in", to=f"{p}C", **{"from": f"{p}{arm}"}, **common)
            etree.SubElement(edges, "edge", id=f"{p}{arm}_out", to=f"{p}{arm}", **{"from": f"{p}C"}, **common)
    return nodes, edges


def _f(value: float) -> str:
    return f"{value:.3f}"


#: segments per internal lane (netconvert's ``--junctions.internal-link-detail``; its default is 5)
INTERNAL_LINK_DETAIL = 20


def netconvert_args(layout: Layout) -> list[str]:
    return [
        "--no-turnarounds",
        "true",
        "--offset.disable-normalization",
        "true",
        "--junctions.corner-detail",
        "5",
        # internal (junction) lanes as 20 segments instead of netconvert's 5 (4 straight pieces, whose
        # heading jumped by up to 0.49 rad inside a turn and made the curvature input spike to 0.25 1/m)
        "--junctions.internal-link-detail",
        str(INTERNAL_LINK_DETAIL),
        "--default.lanewidth",
        _f(layout.lane_width),
        "--default.junctions.radius",
        _f(layout.corner_radius),
        "--no-warnings",
        "false",
    ]


def build_net(layout: Layout, tiles: int | None = None, out: Path | None = None) -> Path:
    """Build (or fetch from the cache) the net of ``layout``; ``tiles`` copies if given.

    Returns the path of the ``.net.xml``. With ``out`` the net is written there instead of
    the cache (still atomically).
    """
    if tiles is not None and tiles < 1:
        raise ValueError(f"tiles must be >= 1, got {tiles}")
    # the cache name carries a digest of the netconvert options, so that a change of them never reuses a stale net
    opts = hashlib.sha256(" ".join(netconvert_args(layout)).encode()).hexdigest()[:8]
    name = f"{layout.kind}-{layout.key()}-{opts}" + ("" if tiles is None else f"-x{tiles}")
    target = Path(out) if out is not None else cache_dir() / f"{name}-sumo{SUMO_VERSION}.net.xml"
    if out is None and target.exists():  # an explicit ``out`` may hold another layout's net: rebuild
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="netbuild-", dir=target.parent) as tmp:
        tmpdir = Path(tmp)
        nodes, edges = plain_xml(layout, tiles)
        for tree, fname in ((nodes, "plain.nod.xml"), (edges, "plain.edg.xml")):
            etree.ElementTree(tree).write(
                str(tmpdir / fname), pretty_print=True, xml_declaration=True, encoding="UTF-8"
            )
        with atomic_path(target) as result_path:  # netconvert writes the net by file name
            _netconvert(tmpdir, result_path, layout, tiles)
    return target


def _netconvert(tmpdir: Path, result_path: Path, layout: Layout, tiles: int | None) -> None:
    """Run netconvert on the plain XML in ``tmpdir``, writing ``result_path``; errors raise."""
    cmd = [
        str(netconvert_binary()),
        "--node-files",
        str(tmpdir / "plain.nod.xml"),
        "--edge-files",
        str(tmpdir / "plain.edg.xml"),
        "--output-file",
        str(result_path),
        *netconvert_args(layout),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    messages = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.startswith(("Warning", "Error"))]
    if proc.returncode != 0 or messages or not result_path.exists():
        detail = "\n".join(messages) or proc.stderr.strip() or f"exit code {proc.returncode}"
        raise NetBuildError(f"netconvert failed for layout {layout} (tiles={tiles}):\n{detail}")
    _strip_generated_header(result_path, layout, tiles)


def _strip_generated_header(path: Path, layout: Layout, tiles: int | None) -> None:
    """Replace netconvert's header comment (a timestamp and temporary paths) with a fixed one,
    so that the same layout always gives a byte-identical file."""
    text = path.read_text(encoding="utf-8")
    start = text.find("<!-- generated on")
    if start >= 0:
        end = text.index("-->", start) + 3
        note = f"<!-- sumo-junction-rl layout {layout.to_dict()} tiles={tiles}, netconvert {SUMO_VERSION} -->"
        text = text[:start] + note + text[end:]
    path.write_text(text, encoding="utf-8")
