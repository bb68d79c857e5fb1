"""Typed, frozen configuration of the environment."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from sumo_net.config_io import from_dict, is_finite_number

#: The target-traffic modes (``EnvConfig.traffic``).
TRAFFIC = ("replay", "reactive")


@dataclass(frozen=True)
class RewardConfig:
    """Reward constants (defaults: CommonRoad-RL 2022.1 hybrid reward)."""

    rho_long: float = 5.0  # rho1, per metre of longitudinal advancement
    rho_lat: float = 5.0  # rho2, per metre of lateral advancement (towards the path)
    collision: float = -1000.0  # sigma1
    off_road: float = -1000.0  # sigma1
    dynamics: float = -1000.0  # sigma1 (friction circle violated)
    time_out: float = -100.0  # sigma2
    goal: float = 2000.0  # phi
    #: [per step] a reward for motion, paid on steps where the ego's signed speed is at least
    #: ``moving_speed`` (so neither standing nor reversing earns it). It is added to the step's bonus
    #: (the ``dropout_bonus`` column), on top of curriculum 2's psi. The default 1.0 is a deviation
    #: from the paper's reward (0 is the paper's, ``--set env.reward.moving=0``): on the paper's
    #: reward 5 of the 18 table runs lost a goal direction, 3 of them by waiting before the turn until
    #: the time-out; with it no run of 18 timed out (docs/results.md items 45, 47, 48; README).
    moving: float = 1.0
    moving_speed: float = 1.0  # [m/s]

    def __post_init__(self) -> None:
        for name in ("rho_long", "rho_lat", "collision", "off_road", "dynamics", "time_out", "goal", "moving"):
            v = getattr(self, name)
            if not is_finite_number(v):
                raise ValueError(f"reward.{name} must be a finite number, got {v!r}")
        if not (is_finite_number(self.moving_speed) and self.moving_speed > 0):
            raise ValueError(f"reward.moving_speed must be a finite speed > 0 [m/s], got {self.moving_speed!r}")


@dataclass(frozen=True)
class EnvConfig:
    """Everything the co-simulation needs besides the scenarios."""

    step_length: float = 0.1  # [s] ego and SUMO step
    lookahead: int = 4  # N future states of each target [steps]
    # [s] the paper's "a time-out of 150 sec". Release 0.1 read it as 150 steps (15 s); with this release's
    # learner (minibatch 2048, masked normalisation, waypoints 2-25 m) 15 s left curriculum 1 seed 1 at 0.0 %
    # train success after 1.6 M steps (it drove too slowly to find the goal), where 150 s learned (round 6 of
    # experiments/ablate_task.txt, docs/results.md)
    time_out: float = 150.0
    # [m] along the path from the ego's projection, clamped to the path's ends. Not CommonRoad-RL's default
    # ``distances_route_reference_path`` (-1000, 0, 5, 15, 100): on the val split its agent lost left turns
    # (val 57.5 %, left 0.0 %) where these near points kept all three (87.1 %, left 95.4 %; curriculum 1,
    # minibatch 2048, 15 s, seed 0, 1.6 M steps: experiments/ablate_task.txt, docs/results.md)
    waypoint_offsets: tuple[float, ...] = (2.0, 5.0, 10.0, 15.0, 25.0)
    path_resolution: float = 0.25  # [m] spacing of the resampled reference path
    max_targets: int = 5  # observed targets (nearest first)
    # [m/s] the ego's lowest speed: KS1's (CommonRoad ``parameters_vehicle1``) -13.9 lets it reverse; 0 is an
    # ego without a reverse gear (an ablation of issue 12: a policy that stands still dithers about 0 m/s,
    # half its steps backwards, so exploring forwards earns no advancement reward on average)
    ego_v_min: float = -13.9
    # CommonRoad sets: "position" (CommonRoad-RL 2023.1.3's default ``relax_is_goal_reached: True``: the
    # ego's centre in the goal region) or "strict" (also inside the goal's time and speed windows);
    # generated sets have neither window and ignore it
    goal_check: str = "position"
    #: "replay" (the paper's, the default): targets drive their SUMO trajectories blind to the ego, which
    #: is not a SUMO vehicle, and the future states are ground truth. "reactive": the ego is a SUMO vehicle
    #: placed at its KS1 pose each step, so targets brake behind it and yield to it by the net's right of
    #: way; their future states are then a constant-velocity prediction (docs/environment.md). Generated
    #: sets only: CommonRoad sets' obstacles are recorded
    traffic: str = "replay"
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        if len(self.waypoint_offsets) != 5:
            raise ValueError(f"waypoint_offsets needs 5 values (15 observation entries): {self.waypoint_offsets}")
        if self.lookahead != 4 or self.max_targets != 5:
            raise ValueError("the paper's 129-value observation needs lookahead=4 and max_targets=5")
        if not self.time_out > 0 or not self.step_length > 0:
            raise ValueError("time_out and step_length must be positive")
        if self.goal_check not in ("position", "strict"):
            raise ValueError(f"goal_check must be 'position' or 'strict', got {self.goal_check!r}")
        if self.traffic not in TRAFFIC:
            raise ValueError(f"traffic must be one of {', '.join(TRAFFIC)}, got {self.traffic!r}")
        if not -50.0 <= self.ego_v_min <= 0.0:  # also refuses NaN
            raise ValueError(f"ego_v_min must be a speed in [-50, 0] m/s: {self.ego_v_min}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict, prefix: str = "", where: str = "") -> EnvConfig:
        """Build from a plain dict; unknown keys raise ValueError with their dotted path."""
        return from_dict(cls, data, where=where, prefix=prefix)
