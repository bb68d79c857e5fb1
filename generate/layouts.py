"""Every layout's facts in one place: how its scenario set is made, its Gymnasium id, the paper's budget and
figures for it, and the TTC driver's settings tuned for it.

A generated layout (``four-way``, ``t-junction``) has its geometry in :mod:`sumo_net.layout` and is sampled
by ``junction generate``; an imported one (``zam-tjunction``, the paper's own T-junction: CommonRoad's
``ZAM_Tjunction-1``) is read from a map by ``junction import-commonroad`` and carries its geometry in its
set (``map.json``). Everything else about a layout is a field of its :class:`LayoutFacts` here; the
tables other modules read (``generate.sampling.PAPER_COUNTS``, ``train.config.PAPER_ITERATIONS`` and
``IMPORTED_LAYOUTS``, ``train.table.PAPER_SUCCESS`` and ``PAPER_CONVERGENCE``, ``train.ttc.LAYOUT_SETTINGS``,
``env.adapters.registration.IDS``) are views of :data:`LAYOUTS`. A new layout is one entry.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class LayoutFacts:
    kind: str  # the scenario set's ``layout.kind``
    gym_id: str  # its Gymnasium id
    paper_iterations: int  # Table II's PPO iterations
    paper_success: dict[str, float]  # the paper's test success [%] per method and TTC
    paper_convergence: dict[str, str]  # the paper's "start converging around" per method
    #: generated: (scenarios, of them test) of the paper's set, ``id_prefix`` the scenario ids' prefix
    paper_counts: tuple[int, int] | None = None
    id_prefix: str | None = None
    #: imported: how to make the default set (``{root}``: its directory), shown when it is missing
    import_hint: str | None = None
    #: the TTC driver's settings tuned for it (``experiments/tune_ttc.py``), over ``train.ttc.TTCConfig``'s
    ttc_settings: dict[str, float] = field(default_factory=dict)

    @property
    def generated(self) -> bool:
        return self.paper_counts is not None


_PAPER_T_SUCCESS = {"ttc": 90.85, "none": 92.68, "c1": 99.39, "c2": 99.39}
_PAPER_T_CONVERGENCE = {"none": "8.25 M", "c1": "6 M", "c2": "6 M"}

LAYOUTS: dict[str, LayoutFacts] = {
    f.kind: f
    for f in (
        LayoutFacts(
            "four-way",
            "junction/FourWay-v0",
            paper_iterations=650,
            paper_success={"ttc": 84.33, "none": 81.33, "c1": 92.66, "c2": 93.83},
            paper_convergence={"none": "9.25 M", "c1": "7.25 M", "c2": "8.5 M"},
            paper_counts=(2000, 600),
            id_prefix="fw",
        ),
        # this project's own T-junction, a different task from the paper's (docs/commonroad.md), shown beside
        # the paper's T-junction figures for comparison
        LayoutFacts(
            "t-junction",
            "junction/TJunction-v0",
            paper_iterations=600,
            paper_success=_PAPER_T_SUCCESS,
            paper_convergence=_PAPER_T_CONVERGENCE,
            paper_counts=(544, 164),
            id_prefix="tj",
        ),
        # the paper's T-junction: CommonRoad's ZAM_Tjunction-1, imported
        LayoutFacts(
            "zam-tjunction",
            "junction/ZAMTJunction-v0",
            paper_iterations=600,
            paper_success=_PAPER_T_SUCCESS,
            paper_convergence=_PAPER_T_CONVERGENCE,
            import_hint="import CommonRoad's ZAM_Tjunction-1 files (https://commonroad.in.tum.de/scenarios) with "
            "`junction import-commonroad DIR --out {root} --train 380 --seed 0`, or pass the set's directory",
            # slow constant-speed traffic, 14.7 s episodes, a follower behind the ego: 98.67 % on 150 fit
            # scenarios (defaults: 23.33 %), 100 % on val; results/ttc/tuning-zam.json
            ttc_settings={
                "cruise_speed": 5.0,
                "turn_speed": 6.0,
                "ttc_threshold": 1.5,
                "collision_radius": 3.5,
                "max_accel": 2.5,
            },
        ),
    )
}
GENERATED = tuple(k for k, f in LAYOUTS.items() if f.generated)
