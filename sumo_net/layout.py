"""Parametric junction layouts as frozen dataclasses.

A layout fully determines a network: the same layout always builds the same ``.net.xml``
(builds are cached by a hash of these fields, see :mod:`sumo_net.build`).
"""

from __future__ import annotations

import hashlib
import json
import numbers
from dataclasses import asdict, dataclass
from typing import Literal

from sumo_net.config_io import from_dict
from sumo_net.errors import JunctionError

Kind = Literal["four-way", "t-junction"]
JunctionType = Literal["priority", "right_before_left", "allway_stop"]

#: Arm name -> unit vector pointing from the junction centre to the arm's far node.
ARM_DIRECTIONS: dict[str, tuple[float, float]] = {
    "N": (0.0, 1.0),
    "E": (1.0, 0.0),
    "S": (0.0, -1.0),
    "W": (-1.0, 0.0),
}
ARMS: dict[str, tuple[str, ...]] = {"four-way": ("N", "E", "S", "W"), "t-junction": ("E", "S", "W")}
_AXES = {"east-west": ("E", "W"), "north-south": ("N", "S")}
_JUNCTION_TYPES = ("priority", "right_before_left", "allway_stop")
BUILDER_VERSION = 2  # bump when the XML or the netconvert options of a build change


class LayoutError(JunctionError, ValueError):
    """A layout parameter is out of range or not supported."""


@dataclass(frozen=True)
class Layout:
    """One unsignalized junction with straight arms.

    The junction centre is at the origin; arm ``X`` runs from the centre to a node at
    ``arm_length`` in direction :data:`ARM_DIRECTIONS` [X]. Each arm carries an incoming edge
    ``X_in`` (towards the centre) and an outgoing edge ``X_out``.
    """

    kind: Kind = "four-way"
    arm_length: float = 100.0  # [m] centre to the arm's far node
    lanes: int = 1  # lanes per direction
    lane_width: float = 3.5  # [m]
    speed_limit: float = 13.89  # [m/s] (50 km/h)
    major_road: Literal["east-west", "north-south"] = "east-west"  # has priority
    junction_type: JunctionType = "priority"
    # [m] kerb radius at the junction's corners (netconvert's junction radius). 8 m is a common urban
    # kerb radius; SUMO's default of 4 m gives a 9.3 m right turn (centreline radius ~6 m) that KS1's
    # 0.4 rad/s steering rate can only follow at walking pace
    corner_radius: float = 8.0

    def __post_init__(self) -> None:
        if self.kind not in ARMS:
            raise LayoutError(f"unknown layout kind {self.kind!r}; choose one of {sorted(ARMS)}")
        if self.junction_type == "unregulated":
            raise LayoutError(
                "junction_type 'unregulated' is refused: SUMO vehicles then drive through each "
                "other without any collision being reported; use 'priority', "
                "'right_before_left' or 'allway_stop'"
            )
        if self.junction_type not in _JUNCTION_TYPES:
            raise LayoutError(f"unknown junction_type {self.junction_type!r}; choose one of {_JUNCTION_TYPES}")
        if self.major_road not in _AXES:
            raise LayoutError(f"major_road must be one of {sorted(_AXES)}, got {self.major_road!r}")
        if self.kind == "t-junction" and self.major_road != "east-west":
            raise LayoutError("a T-junction's major road is its through road: 'east-west'")
        # an int, not 2.0 (netconvert refuses numLanes="2.0") nor "2"
        if isinstance(self.lanes, bool) or not isinstance(self.lanes, numbers.Integral) or not 1 <= self.lanes <= 4:
            raise LayoutError(f"lanes must be an integer in [1, 4], got {self.lanes!r}")
        for name, lo, hi in (
            ("arm_length", 30.0, 2000.0),
            ("lane_width", 2.0, 6.0),
            ("speed_limit", 1.0, 40.0),
            ("corner_radius", 0.5, 30.0),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise LayoutError(f"{name} must be a number in [{lo}, {hi}], got {value!r}")
            if not (lo <= float(value) <= hi):
                raise LayoutError(f"{name} must be in [{lo}, {hi}], got {value!r}")

    @property
    def arms(self) -> tuple[str, ...]:
        return ARMS[self.kind]

    def is_major(self, arm: str) -> bool:
        return arm in _AXES[self.major_road]

    def key(self) -> str:
        """Short stable hash of the parameters (and the builder version), for caching."""
        payload = json.dumps({**asdict(self), "builder": BUILDER_VERSION}, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Layout:
        return from_dict(cls, data, kind="layout field", error=LayoutError)


FOUR_WAY = Layout("four-way")
T_JUNCTION = Layout("t-junction")
LAYOUTS: dict[str, Layout] = {"four-way": FOUR_WAY, "t-junction": T_JUNCTION}
