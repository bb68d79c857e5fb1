"""CommonRoad kinematic single-track (KS) model, vehicle 1 (Ford Escort), vectorised numpy.

Re-implements ``vehiclemodels.vehicle_dynamics_ks`` + ``parameters_vehicle1`` including the
CommonRoad steering and acceleration constraints as a discrete-time step for the RL hot path.
State ``x = [..., 5]``: rear-axle x [m], y [m], steering angle delta [rad], speed v [m/s],
yaw [rad]. Input ``u = [..., 2]``: steering velocity [rad/s], acceleration [m/s^2], held
constant over a step. Any leading batch axes.

Integration: with ``u`` constant, delta and v are decoupled from the pose and solved in closed
form (delta linear until a steering bound; v linear, then ``v**2`` linear once the
``a_max * v_switch / v`` limit binds, stopping at ``v_min``/``v_max``). The switching times split
a step into <= 4 smooth segments, on each of which yaw, x, y are integrated by 6-node
Gauss-Legendre collocation (spectral integration matrix for yaw at the nodes, Gauss weights for
the totals). Error < 1e-10 for ``dt = 0.1`` s even at extreme yaw rates.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from operator import mul

import numpy as np
from numpy.polynomial import legendre as _leg

__all__ = ["VEHICLE1", "VehicleParams", "center_pose", "constrain_input", "friction_violation"]
__all__ += ["constrain_input_float", "scale_action", "scale_action_float", "step_ks", "step_ks_float", "yaw_rate"]


@dataclass(frozen=True)
class VehicleParams:
    """KS-model vehicle parameters; defaults are CommonRoad ``parameters_vehicle1``."""

    length: float = 4.298  # vehicle length [m]
    width: float = 1.674  # vehicle width [m]
    a: float = 0.88392  # centre of gravity to front axle [m]
    b: float = 1.50876  # centre of gravity to rear axle [m]
    steer_min: float = -0.91  # minimum steering angle [rad]
    steer_max: float = 0.91  # maximum steering angle [rad]
    steer_rate_min: float = -0.4  # minimum steering velocity [rad/s]
    steer_rate_max: float = 0.4  # maximum steering velocity [rad/s]
    v_min: float = -13.9  # minimum speed [m/s]
    v_max: float = 45.8  # maximum speed [m/s]
    v_switch: float = 4.755  # above this the positive accel limit is a_max*v_switch/v [m/s]
    a_max: float = 11.5  # maximum absolute longitudinal acceleration [m/s^2]

    @property
    def wheelbase(self) -> float:
        """Distance between front and rear axle, ``a + b`` [m]."""
        return self.a + self.b


VEHICLE1 = VehicleParams()


def _gauss_tables(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return Gauss-Legendre nodes and weights on [0, 1] and the integration matrix.

    ``smat[i, j] = int_0^{nodes[i]} L_j(s) ds`` for the Lagrange basis ``L_j`` of the ``m`` nodes.
    """
    z, w = _leg.leggauss(m)
    lagrange = np.linalg.inv(_leg.legvander(z, m - 1))  # column j: Legendre coeffs of L_j
    smat = np.stack([_leg.legval(z, _leg.legint(lagrange[:, j], lbnd=-1)) for j in range(m)], 1)
    return 0.5 * (z + 1.0), 0.5 * w, 0.5 * smat


# 6 nodes per smooth segment: error < 1e-10 [m] even at 25 rad/s yaw rate over dt = 0.1 s.
_NODES, _WEIGHTS, _SMAT = _gauss_tables(6)
_SMAT_T = np.ascontiguousarray(_SMAT.T)
_NODES_L, _WEIGHTS_L, _SMAT_L = _NODES.tolist(), _WEIGHTS.tolist(), _SMAT.tolist()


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
    if x.shape == (5,) and u.shape == (2,):  # scalar fast path, the same IEEE operations
        return np.array(constrain_input_float(float(x[2]), float(x[3]), float(u[0]), float(u[1]), p))
    delta, v, sv, acc = x[..., 2], x[..., 3], u[..., 0], u[..., 1]
    stop = ((delta <= p.steer_min) & (sv <= 0)) | ((delta >= p.steer_max) & (sv >= 0))
    sv = np.where(stop, 0.0, np.clip(sv, p.steer_rate_min, p.steer_rate_max))
    pos_limit = np.where(v > p.v_switch, p.a_max * p.v_switch / np.maximum(v, p.v_switch), p.a_max)
    stop = ((v <= p.v_min) & (acc <= 0)) | ((v >= p.v_max) & (acc >= 0))
    acc = np.where(stop, 0.0, np.minimum(np.maximum(acc, -p.a_max), pos_limit))
    return np.stack(np.broadcast_arrays(sv, acc), axis=-1)


def constrain_input_float(delta: float, v: float, sv: float, acc: float, p: VehicleParams) -> tuple[float, float]:
    if (delta <= p.steer_min and sv <= 0) or (delta >= p.steer_max and sv >= 0):
        sv = 0.0
    else:
        sv = min(max(sv, p.steer_rate_min), p.steer_rate_max)
    pos_limit = p.a_max * p.v_switch / max(v, p.v_switch) if v > p.v_switch else p.a_max
    if (v <= p.v_min and acc <= 0) or (v >= p.v_max and acc >= 0):
        acc = 0.0
    else:
        acc = min(max(acc, -p.a_max), pos_limit)
    return sv, acc


def step_ks(
    x: np.ndarray, u: np.ndarray, dt: float, params: VehicleParams = VEHICLE1, substeps: int = 1
) -> np.ndarray:
    """Advance the constrained KS model by ``dt`` with the input held constant.

    Args:
        x: States ``[x [m], y [m], delta [rad], v [m/s], yaw [rad]]`` (rear axle), shape
            ``(..., 5)``.
        u: Raw inputs ``[steering velocity [rad/s], acceleration [m/s^2]]``, shape ``(..., 2)``,
            broadcastable against ``x``; the CommonRoad constraints are applied internally.
        dt: Step length [s], > 0.
        params: Vehicle parameters.
        substeps: Equal pieces each smooth segment is split into (1 is accurate to < 1e-9
            for dt = 0.1 s; raise it only for much longer steps).

    Returns:
        Next states, float64, shape ``broadcast(x.shape[:-1], u.shape[:-1]) + (5,)``.

    Raises:
        ValueError: If the trailing axes are not 5 and 2, or ``dt``/``substeps`` is invalid.
    """
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if x.shape[-1:] != (5,) or u.shape[-1:] != (2,):
        raise ValueError(f"expected x (..., 5) and u (..., 2), got {x.shape} and {u.shape}")
    if not dt > 0.0 or substeps < 1:
        raise ValueError(f"need dt > 0 and substeps >= 1, got dt={dt}, substeps={substeps}")
    if x.ndim == 1 and u.ndim == 1:
        return np.array(step_ks_float(*x.tolist(), *u.tolist(), float(dt), params, int(substeps)))
    return _step_batch(x, u, float(dt), params, int(substeps))


def step_ks_float(px: float, py: float, d0: float, v0: float, yaw: float, sv: float, acc: float, dt: float,
                  p: VehicleParams = VEHICLE1, n: int = 1) -> tuple[float, float, float, float, float]:
    """:func:`step_ks` of one state on Python floats: the same maths as the batch path, but yaw is
    added up segment by segment and the Gauss sums run left to right, where the batch path uses
    ``cumsum`` and matrix products. The two differ in the last digits (about 1e-14 after an
    episode), far below the float32 observation."""
    sv = min(max(sv, p.steer_rate_min), p.steer_rate_max)  # [rad/s]
    d_lo, d_hi = min(d0, p.steer_min), max(d0, p.steer_max)  # [rad]
    t_d = dt if sv == 0.0 else ((d_hi if sv > 0.0 else d_lo) - d0) / sv  # [s]
    k = 2.0 * p.a_max * p.v_switch  # d(v^2)/dt when power-limited [m^2/s^3]
    v_lo, v_hi = min(v0, p.v_min), max(v0, p.v_max)  # [m/s]
    if acc > 0.0:
        a1 = min(acc, p.a_max)  # [m/s^2]
        v1 = max(v0, p.a_max * p.v_switch / a1)  # speed where the power limit binds [m/s]
        t1 = (v1 - v0) / a1
        t_cap = (p.v_max - v0) / a1 if p.v_max <= v1 else t1 + (p.v_max**2 - v1 * v1) / k
    else:
        a1, v1, t1 = max(acc, -p.a_max), v0, math.inf
        t_cap = (v_lo - v0) / a1 if a1 < 0.0 else dt

    def delta_v(t: float) -> tuple[float, float]:
        v = v0 + a1 * t if t <= t1 else math.sqrt(max(v1 * v1 + k * (t - t1), 0.0))
        return min(max(d0 + sv * t, d_lo), d_hi), min(max(v, v_lo), v_hi)

    inv_l = 1.0 / p.wheelbase  # [1/m]
    edges = [0.0, *sorted(min(max(t, 0.0), dt) for t in (t_d, t1, t_cap)), dt]
    for start, end in itertools.pairwise(edges):
        h = (end - start) / n
        for j in range(n if h > 0.0 else 0):
            nodes = [delta_v(start + h * (j + s)) for s in _NODES_L]
            w = [v * math.tan(d) * inv_l for d, v in nodes]  # yaw rate [rad/s]
            yaw_n = [yaw + h * sum(map(mul, row, w)) for row in _SMAT_L]
            vw = [g * v for g, (_, v) in zip(_WEIGHTS_L, nodes, strict=True)]
            px += h * sum(map(mul, vw, map(math.cos, yaw_n)))
            py += h * sum(map(mul, vw, map(math.sin, yaw_n)))
            yaw += h * sum(map(mul, _WEIGHTS_L, w))
    return (px, py, *delta_v(dt), yaw)


def _step_batch(x: np.ndarray, u: np.ndarray, dt: float, p: VehicleParams, n: int) -> np.ndarray:
    """Vectorised path of :func:`step_ks` for arrays with leading batch axes."""
    d0, v0, yaw0 = x[..., 2], x[..., 3], x[..., 4]
    sv = np.minimum(np.maximum(u[..., 0], p.steer_rate_min), p.steer_rate_max)  # [rad/s]
    acc = u[..., 1]  # [m/s^2]
    d_lo, d_hi = np.minimum(d0, p.steer_min), np.maximum(d0, p.steer_max)  # [rad]
    t_d = np.where(sv == 0.0, dt, (np.where(sv > 0.0, d_hi, d_lo) - d0) / np.where(sv == 0, 1, sv))
    pos = acc > 0.0
    a1 = np.where(pos, np.minimum(acc, p.a_max), np.maximum(acc, -p.a_max))  # [m/s^2]
    a1_safe = np.where(a1 == 0.0, 1.0, a1)
    k = 2.0 * p.a_max * p.v_switch  # [m^2/s^3]
    v1 = np.maximum(v0, p.a_max * p.v_switch / a1_safe)  # [m/s]
    v1sq = v1 * v1  # [m^2/s^2]
    t1 = np.where(pos, (v1 - v0) / a1_safe, np.inf)  # [s]
    v_lo, v_hi = np.minimum(v0, p.v_min), np.maximum(v0, p.v_max)  # [m/s]
    t_cap = np.where(
        pos,
        np.where(p.v_max <= v1, (p.v_max - v0) / a1_safe, t1 + (p.v_max**2 - v1sq) / k),
        np.where(a1 < 0.0, (v_lo - v0) / a1_safe, dt),
    )
    # Split [0, dt] into the smooth segments between the switching times (may be empty).
    edges = np.empty((*t_d.shape, 5))  # [s]
    edges[..., 0], edges[..., 4] = 0.0, dt
    edges[..., 1], edges[..., 2], edges[..., 3] = t_d, t1, t_cap
    edges = np.minimum(np.maximum(edges, 0.0), dt)
    edges.sort(axis=-1)
    starts, h = edges[..., :-1], edges[..., 1:] - edges[..., :-1]  # [s]
    if n > 1:
        h = h / n
        starts = (starts[..., None] + h[..., None] * np.arange(n)).reshape(*h.shape[:-1], -1)
        h = np.repeat(h, n, axis=-1)
    e = (..., None, None)
    t = starts[..., None] + h[..., None] * _NODES  # node times (..., S, m) [s]
    v = np.where(t <= t1[e], v0[e] + a1[e] * t, np.sqrt(np.maximum(v1sq[e] + k * (t - t1[e]), 0)))
    v = np.minimum(np.maximum(v, v_lo[e]), v_hi[e])  # [m/s]
    delta = np.minimum(np.maximum(d0[e] + sv[e] * t, d_lo[e]), d_hi[e])  # [rad]
    w = v * np.tan(delta) * (1.0 / p.wheelbase)  # yaw rate at the nodes [rad/s]
    seg = (w @ _WEIGHTS) * h  # yaw change per segment [rad]
    cum = np.cumsum(seg, axis=-1)
    yaw_n = (yaw0[..., None] + cum - seg)[..., None] + h[..., None] * (w @ _SMAT_T)
    hv = h[..., None] * v
    out = np.empty((*t_d.shape, 5))
    out[..., 0] = x[..., 0] + ((hv * np.cos(yaw_n)) @ _WEIGHTS).sum(-1)
    out[..., 1] = x[..., 1] + ((hv * np.sin(yaw_n)) @ _WEIGHTS).sum(-1)
    out[..., 2] = np.minimum(np.maximum(d0 + sv * dt, d_lo), d_hi)
    v_end = np.where(dt <= t1, v0 + a1 * dt, np.sqrt(np.maximum(v1sq + k * (dt - t1), 0.0)))
    out[..., 3] = np.minimum(np.maximum(v_end, v_lo), v_hi)
    out[..., 4] = yaw0 + cum[..., -1]
    return out


def yaw_rate(x: np.ndarray, params: VehicleParams = VEHICLE1) -> np.ndarray:
    """Yaw rate of the KS model, ``v / wheelbase * tan(delta)`` [rad/s].

    Args:
        x: States, shape ``(..., 5)``.
        params: Vehicle parameters.

    Returns:
        Yaw rate [rad/s], shape ``x.shape[:-1]``.
    """
    x = np.asarray(x, dtype=np.float64)
    return x[..., 3] / params.wheelbase * np.tan(x[..., 2])


def friction_violation(
    x: np.ndarray, accel: np.ndarray | float, params: VehicleParams = VEHICLE1
) -> np.ndarray:
    """Friction-circle check ``accel**2 + (v * yaw_rate)**2 > a_max**2``.

    Args:
        x: States, shape ``(..., 5)``.
        accel: Longitudinal acceleration actually applied [m/s^2] (e.g.
            ``constrain_input(x, u)[..., 1]``), broadcastable to ``x.shape[:-1]``.
        params: Vehicle parameters.

    Returns:
        Boolean array, True where the combined acceleration exceeds ``a_max``.
    """
    x = np.asarray(x, dtype=np.float64)
    lateral = x[..., 3] * yaw_rate(x, params)  # [m/s^2]
    return np.asarray(accel, dtype=np.float64) ** 2 + lateral**2 > params.a_max**2


def center_pose(
    x: np.ndarray, params: VehicleParams = VEHICLE1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose of the centre of gravity, ``rear axle + b * (cos yaw, sin yaw)``.

    Args:
        x: States (rear-axle reference), shape ``(..., 5)``.
        params: Vehicle parameters.

    Returns:
        ``(cx [m], cy [m], yaw [rad])``, each of shape ``x.shape[:-1]``.
    """
    x = np.asarray(x, dtype=np.float64)
    yaw = x[..., 4]
    return x[..., 0] + params.b * np.cos(yaw), x[..., 1] + params.b * np.sin(yaw), yaw


def scale_action(action: np.ndarray, params: VehicleParams = VEHICLE1) -> np.ndarray:
    """Map a normalised action in ``[-1, 1]^2`` to the physical input ``u``.

    Args:
        action: ``[steering velocity, acceleration]`` in ``[-1, 1]``, shape ``(..., 2)``;
            out-of-range values are clipped.
        params: Vehicle parameters.

    Returns:
        ``u = [steering velocity [rad/s], acceleration [m/s^2]]``, shape ``(..., 2)``.

    Raises:
        ValueError: If the action has the wrong trailing axis or contains NaN/inf.
    """
    a = np.asarray(action, dtype=np.float64)
    if a.shape[-1:] != (2,):
        raise ValueError(f"action must have shape (..., 2), got {a.shape}: {a!r}")
    if not np.isfinite(a).all():
        raise ValueError(f"action contains NaN or inf: {a!r}")
    return np.clip(a, -1.0, 1.0) * np.array([params.steer_rate_max, params.a_max])


def scale_action_float(steer: float, accel: float, params: VehicleParams = VEHICLE1) -> tuple[float, float]:
    """:func:`scale_action` of one action on Python floats (the same IEEE operations)."""
    if not (math.isfinite(steer) and math.isfinite(accel)):
        raise ValueError(f"action contains NaN or inf: {[steer, accel]!r}")
    return min(max(steer, -1.0), 1.0) * params.steer_rate_max, min(max(accel, -1.0), 1.0) * params.a_max
