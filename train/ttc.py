"""The rule-based time-to-collision (TTC) driver of the paper's comparison.

It reads the same observation the agents get (only current target states: future states are
never used) and acts in the same normalised action space, so it runs wherever a policy runs:
``predict(obs) -> (actions, None)`` as in stable-baselines3.

- Lateral: pure pursuit on the observed reference-path waypoints, look-ahead distance
  ``clip(lookahead_time * v, lookahead_min, lookahead_max)``.
Defaults were re-tuned for this release's task (150 s time-out) on the *train* split only:
``experiments/tune_ttc.py`` (a coordinate search over threshold, speeds, collision radius and
acceleration, on the first 100 ``fit`` scenarios of each layout; 98.5 % there, 96.07 % four-way and
98.68 % T-junction ``val``; results/ttc/tuning.json). The test split was never used for tuning.

- Longitudinal: drive at ``cruise_speed`` (``turn_speed`` when the path ahead turns by more than
  ``turn_heading``), and brake with ``brake`` when the time to collision with any target falls
  below ``ttc_threshold``. TTC: the ego is extrapolated along the path at max(v, ``min_plan_speed``),
  each target along its heading at its speed; a collision is a centre distance below
  ``collision_radius``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from env.physics.dynamics import VEHICLE1
from env.task.config import EnvConfig
from env.task.observation import LAYOUT, N_TARGETS
from generate.layouts import LAYOUTS


@dataclass(frozen=True)
class TTCConfig:
    # re-tuned on the train split for the moving T-junction start (results/ttc/tuning-moving.json; 10 and 6
    # before, results/ttc/tuning.json)
    cruise_speed: float = 8.0  # [m/s]
    turn_speed: float = 5.0  # [m/s] when the path ahead turns
    turn_heading: float = 0.6  # [rad] heading change of the farthest waypoint that counts as a turn
    ttc_threshold: float = 4.0  # [s]
    horizon: float = 5.0  # [s] TTC search horizon
    time_step: float = 0.1  # [s] TTC search resolution
    collision_radius: float = 4.5  # [m] centre distance that counts as a collision
    min_plan_speed: float = 4.0  # [m/s] the ego speed assumed when extrapolating from rest
    accel_gain: float = 1.0  # [1/s] speed-tracking gain
    max_accel: float = 2.0  # [m/s^2]
    brake: float = -6.0  # [m/s^2]
    lookahead_time: float = 0.8  # [s]
    lookahead_min: float = 3.5  # [m]
    lookahead_max: float = 12.0  # [m]
    step_length: float = 0.1  # [s]
    near_waypoints: float = 30.0  # [m] waypoints at most this far ahead steer the ego and show turns


#: Settings tuned for a layout other than the generated ones, on that layout's train split only
#: (``experiments/tune_ttc.py --wide``); a layout not listed drives with :class:`TTCConfig`'s defaults.
LAYOUT_SETTINGS: dict[str, dict[str, float]] = {kind: f.ttc_settings for kind, f in LAYOUTS.items() if f.ttc_settings}


def ttc_config(layout: str | None = None) -> TTCConfig:
    """The TTC driver's settings for ``layout`` (a set's ``layout.kind``): its tuned ones, else the defaults."""
    return TTCConfig(**LAYOUT_SETTINGS.get(layout or "", {}))


class TTCPolicy:
    """Deterministic rule-based driver over batches of raw (unnormalised) observations."""

    def __init__(
        self,
        config: TTCConfig | None = None,
        params=VEHICLE1,
        waypoint_offsets: tuple[float, ...] = EnvConfig().waypoint_offsets,
    ):
        self.cfg = config or TTCConfig()
        self.params = params
        self._times = np.arange(0.0, self.cfg.horizon + 1e-9, self.cfg.time_step)
        # which observed waypoints the driver uses (by their offset along the path, env.task.config): those
        # ahead (offset >= 0) to extrapolate the ego, those at most ``near_waypoints`` m ahead to steer
        # and to see a turn coming (the 100 m waypoint shows the goal direction, not the next turn)
        off = np.asarray(waypoint_offsets, dtype=float)
        self._ahead = np.flatnonzero(off >= 0.0)
        self._near = np.flatnonzero((off >= 0.0) & (off <= self.cfg.near_waypoints))
        if not len(self._near):
            raise ValueError(f"TTC needs a waypoint 0-{self.cfg.near_waypoints} m ahead; offsets {waypoint_offsets}")

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        actions = np.stack([self._act(o) for o in obs]).astype(np.float32)
        return actions, None

    def time_to_collision(self, o: np.ndarray) -> float:
        """Smallest time [s] at which some target comes within ``collision_radius`` (inf if none)."""
        c = self.cfg
        v = o[LAYOUT.slices["ego"]][0]
        wp = o[LAYOUT.slices["path"]].reshape(5, 3)[self._ahead]
        path = np.vstack([[0.0, 0.0], wp[:, :2]])
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        d = max(v, c.min_plan_speed) * self._times
        ex, ey = np.interp(d, arc, path[:, 0]), np.interp(d, arc, path[:, 1])
        tg = o[LAYOUT.slices["targets_now"]].reshape(N_TARGETS, 4)
        present = np.any(tg != 0.0, axis=1)
        if not present.any():
            return float("inf")
        tg = tg[present]
        tx = tg[:, 0:1] + tg[:, 2:3] * np.cos(tg[:, 3:4]) * self._times
        ty = tg[:, 1:2] + tg[:, 2:3] * np.sin(tg[:, 3:4]) * self._times
        hit = np.hypot(tx - ex, ty - ey) < c.collision_radius
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), len(self._times))
        k = first.min()
        return float(self._times[k]) if k < len(self._times) else float("inf")

    def _act(self, o: np.ndarray) -> np.ndarray:
        c, p = self.cfg, self.params
        v, _, steer, _ = o[LAYOUT.slices["ego"]]
        wp = o[LAYOUT.slices["path"]].reshape(5, 3)[self._near]
        # lateral: pure pursuit towards the waypoint nearest the look-ahead distance
        ld = np.clip(c.lookahead_time * v, c.lookahead_min, c.lookahead_max)
        rx, ry = wp[:, 0] + p.b, wp[:, 1]  # waypoints seen from the rear axle (the KS reference point)
        dist = np.hypot(rx, ry)
        k = int(np.argmin(np.abs(dist - ld)))
        tx, ty = rx[k], ry[k]
        alpha = np.arctan2(ty, tx)
        target_steer = np.arctan2(2.0 * p.wheelbase * np.sin(alpha), max(np.hypot(tx, ty), 1e-3))
        steer_rate = np.clip((target_steer - steer) / c.step_length, p.steer_rate_min, p.steer_rate_max)
        # longitudinal: cruise, slow for turns, brake below the TTC threshold
        target_v = c.turn_speed if abs(wp[-1, 2]) > c.turn_heading else c.cruise_speed
        accel = np.clip(c.accel_gain * (target_v - v), c.brake, c.max_accel)
        if self.time_to_collision(o) < c.ttc_threshold:
            accel = c.brake if v > 0.1 else -v / c.step_length
        return np.array([steer_rate / p.steer_rate_max, accel / p.a_max])


class RandomPolicy:
    """Uniform random actions in [-1, 1] (seeded)."""

    def __init__(self, action_dim: int = 2, seed: int = 0):
        self.action_dim = action_dim
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        n = np.atleast_2d(obs).shape[0]
        return self.rng.uniform(-1.0, 1.0, (n, self.action_dim)).astype(np.float32), None
