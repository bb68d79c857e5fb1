"""CommonRoad kinematic single-track (KS) vehicle model, vectorised with numpy.

Re-implements ``vehiclemodels.vehicle_dynamics_ks`` with ``parameters_vehicle1`` (Ford Escort),
including the CommonRoad steering and acceleration constraints, as a discrete-time step
function for use inside an RL environment. Pure numpy: no Gym, no SUMO.

State ``x = [..., 5]``: rear-axle position x [m], y [m], steering angle delta [rad],
speed v [m/s], yaw [rad]. Input ``u = [..., 2]``: steering velocity [rad/s], longitudinal
acceleration [m/s^2], held constant over a step. Any leading batch axes are supported.

Integration scheme: with ``u`` constant, delta and v are decoupled from the pose and are solved
in closed form (delta is linear until it reaches a steering bound; v is linear, then
``v**2`` is linear in time above the point where the ``a_max * v_switch / v`` limit binds,
and v stops at ``v_min``/``v_max``). The times at which these pieces switch split each step
into at most four smooth segments. On each segment yaw, x and y are integrated by Gauss-Legendre
collocation: the yaw rate at the nodes is integrated with the spectral (Lagrange) integration
matrix, and the segment totals use the Gauss weights. Since every integrand is smooth on its
segment, the error is far below 1e-9 for ``dt = 0.1`` s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import legendre as _leg

__all__ = [
    "VEHICLE1",
    "VehicleParams",
    "center_pose",
    "constrain_input",
    "friction_violation",
    "scale_action",
    "step_ks",
    "yaw_rate",
]


@dataclass(frozen=True)
class VehicleParams:
    """KS-model vehicle parameters; defaults are CommonRoad vehicle 1 (Ford Escort).

    Attributes:
        length: Vehicle length [m].
        width: Vehicle width [m].
        a: Distance from the centre of gravity to the front axle [m].
        b: Distance from the centre of gravity to the rear axle [m].
        steer_min: Minimum steering angle [rad].
        steer_max: Maximum steering angle [rad].
        steer_rate_min: Minimum steering velocity [rad/s].
        steer_rate_max: Maximum steering velocity [rad/s].
        v_min: Minimum longitudinal speed [m/s].
        v_max: Maximum longitudinal speed [m/s].
        v_switch: Speed above which the positive acceleration limit is power-limited [m/s].
        a_max: Maximum absolute longitudinal acceleration [m/s^2].
    """

    length: float = 4.298  # [m]
    width: float = 1.674  # [m]
    a: float = 0.88392  # [m]
    b: float = 1.50876  # [m]
    steer_min: float = -0.91  # [rad]
    steer_max: float = 0.91  # [rad]
    steer_rate_min: float = -0.4  # [rad/s]
    steer_rate_max: float = 0.4  # [rad/s]
    v_min: float = -13.9  # [m/s]
    v_max: float = 45.8  # [m/s]
    v_switch: float = 4.755  # [m/s]
    a_max: float = 11.5  # [m/s^2]

    @property
    def wheelbase(self) -> float:
        """Distance between front and rear axle, ``a + b`` [m]."""
        return self.a + self.b


VEHICLE1 = VehicleParams()


def _gauss_tables(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes/weights on [0, 1] and the node-to-node integration matrix.

    Args:
        m: Number of nodes.

    Returns:
        ``(nodes, weights, smat)`` where ``smat[i, j] = int_0^{nodes[i]} L_j(s) ds`` for the
        Lagrange basis polynomials ``L_j`` of the nodes.
    """
    z, w = _leg.leggauss(m)
    lagrange = np.linalg.inv(_leg.legvander(z, m - 1))  # column j: Legendre coeffs of L_j
    smat = np.stack([_leg.legval(z, _leg.legint(lagrange[:, j], lbnd=-1)) for j in range(m)], 1)
    return 0.5 * (z + 1.0), 0.5 * w, 0.5 * smat


_NODES, _WEIGHTS, _SMAT_T = (lambda t: (t[0], t[1], np.ascontiguousarray(t[2].T)))(
    _gauss_tables(8)
)


def constrain_input(x: np.ndarray, u: np.ndarray, params: VehicleParams = VEHICLE1) -> np.ndarray:
    """Apply the CommonRoad steering and acceleration constraints at state ``x``.

    Vectorised copy of ``vehiclemodels.utils.steering_constraints.steering_constraints`` and
    ``vehiclemodels.utils.acceleration_constraints.acceleration_constraints``.

    Args:
        x: States, shape ``(..., 5)``.
        u: Raw inputs ``[steering velocity [rad/s], acceleration [m/s^2]]``, shape ``(..., 2)``.
        params: Vehicle parameters.

    Returns:
        The inputs actually applied at ``x``, shape ``(..., 2)``.
    """
    p = params
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    delta, v, sv, acc = x[..., 2], x[..., 3], u[..., 0], u[..., 1]
    stop = ((delta <= p.steer_min) & (sv <= 0)) | ((delta >= p.steer_max) & (sv >= 0))
    sv = np.where(stop, 0.0, np.clip(sv, p.steer_rate_min, p.steer_rate_max))
    pos_limit = np.where(v > p.v_switch, p.a_max * p.v_switch / np.maximum(v, p.v_switch), p.a_max)
    stop = ((v <= p.v_min) & (acc <= 0)) | ((v >= p.v_max) & (acc >= 0))
    acc = np.where(stop, 0.0, np.minimum(np.maximum(acc, -p.a_max), pos_limit))
    return np.stack(np.broadcast_arrays(sv, acc), axis=-1)


def step_ks(
    x: np.ndarray,
    u: np.ndarray,
    dt: float,
    params: VehicleParams = VEHICLE1,
    substeps: int = 1,
) -> np.ndarray:
    """Advance the constrained KS model by ``dt`` with the input held constant.

    Args:
        x: States ``[x [m], y [m], delta [rad], v [m/s], yaw [rad]]`` (rear axle), shape
            ``(..., 5)``.
        u: Inputs ``[steering velocity [rad/s], acceleration [m/s^2]]``, shape ``(..., 2)``,
            broadcastable against ``x[..., :2]``. Constraints are applied internally.
        dt: Step length [s], > 0.
        params: Vehicle parameters.
        substeps: Number of equal pieces each smooth segment is split into (1 is accurate to
            < 1e-9 for dt = 0.1 s; raise it for much longer steps).

    Returns:
        The next states, float64, shape ``broadcast(x.shape[:-1], u.shape[:-1]) + (5,)``.

    Raises:
        ValueError: If the trailing axes are not 5 and 2, or ``dt``/``substeps`` is invalid.
    """
    p = params
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if x.shape[-1:] != (5,) or u.shape[-1:] != (2,):
        raise ValueError(f"expected x (..., 5) and u (..., 2), got {x.shape} and {u.shape}")
    if not dt > 0.0 or substeps < 1:
        raise ValueError(f"need dt > 0 and substeps >= 1, got dt={dt}, substeps={substeps}")
    d0, v0, yaw0 = x[..., 2], x[..., 3], x[..., 4]
    sv = np.minimum(np.maximum(u[..., 0], p.steer_rate_min), p.steer_rate_max)  # [rad/s]
    acc = u[..., 1]  # [m/s^2]

    # Steering angle: delta0 + sv*t, stopped by the bound it moves towards (if not beyond it).
    d_lo, d_hi = np.minimum(d0, p.steer_min), np.maximum(d0, p.steer_max)  # [rad]
    t_d = np.where(sv == 0.0, dt, (np.where(sv > 0.0, d_hi, d_lo) - d0) / np.where(sv == 0, 1, sv))

    # Speed: linear with a1, then v^2 linear (slope k) once a_max*v_switch/v < a1; clamp.
    pos = acc > 0.0
    a1 = np.where(pos, np.minimum(acc, p.a_max), np.maximum(acc, -p.a_max))  # [m/s^2]
    a1_safe = np.where(a1 == 0.0, 1.0, a1)
    k = 2.0 * p.a_max * p.v_switch  # d(v^2)/dt in the power-limited regime [m^2/s^3]
    v1 = np.maximum(v0, p.a_max * p.v_switch / a1_safe)  # speed at the regime switch [m/s]
    t1 = np.where(pos, (v1 - v0) / a1_safe, np.inf)  # [s]
    v_lo, v_hi = np.minimum(v0, p.v_min), np.maximum(v0, p.v_max)  # [m/s]
    t_cap = np.where(
        pos,
        np.where(p.v_max <= v1, (p.v_max - v0) / a1_safe, t1 + (p.v_max**2 - v1 * v1) / k),
        np.where(a1 < 0.0, (v_lo - v0) / a1_safe, dt),
    )

    # Split [0, dt] into smooth segments (zero-length ones are harmless).
    bps = np.sort(np.minimum(np.maximum(np.stack([t_d, t1, t_cap], -1), 0.0), dt), axis=-1)
    starts = np.concatenate([np.zeros_like(bps[..., :1]), bps], axis=-1)  # [s]
    h = np.concatenate([bps, np.full_like(bps[..., :1], dt)], axis=-1) - starts  # [s]
    if substeps > 1:
        frac = np.arange(substeps) / substeps
        starts = (starts[..., None] + h[..., None] * frac).reshape(*h.shape[:-1], -1)
        h = np.repeat(h / substeps, substeps, axis=-1)

    def delta_v(t: np.ndarray, e: tuple[slice | None, ...]) -> tuple[np.ndarray, np.ndarray]:
        delta = np.minimum(np.maximum(d0[e] + sv[e] * t, d_lo[e]), d_hi[e])
        lin = t <= t1[e]
        vsq = np.maximum(v1[e] ** 2 + k * (t - np.where(lin, 0.0, t1[e])), 0.0)
        v = np.where(lin, v0[e] + a1[e] * t, np.sqrt(vsq))
        return delta, np.minimum(np.maximum(v, v_lo[e]), v_hi[e])

    e2 = (Ellipsis, None, None)
    delta, v = delta_v(starts[..., None] + h[..., None] * _NODES, e2)  # (..., S, m)
    w = v * np.tan(delta) * (1.0 / p.wheelbase)  # yaw rate at the nodes [rad/s]
    seg = (w @ _WEIGHTS) * h  # yaw change per segment [rad]
    cum = np.cumsum(seg, axis=-1)
    yaw_n = (yaw0[..., None] + cum - seg)[..., None] + h[..., None] * (w @ _SMAT_T)
    hv = h[..., None] * v
    dx = (hv * np.cos(yaw_n)) @ _WEIGHTS
    dy = (hv * np.sin(yaw_n)) @ _WEIGHTS
    d_end, v_end = delta_v(np.float64(dt), (Ellipsis,))
    out = np.stack(
        np.broadcast_arrays(
            x[..., 0] + dx.sum(-1), x[..., 1] + dy.sum(-1), d_end, v_end, yaw0 + cum[..., -1]
        ),
        axis=-1,
    )
    return out
