"""CommonRoad kinematic single-track (KS) model, vehicle 1 (Ford Escort), on compiled kernels.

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

The maths is written once, as the scalar kernels of ``env/physics/kernels.py`` (:func:`env.physics.kernels.step_one`,
:func:`~env.physics.kernels.constrain`, :func:`~env.physics.kernels.scale`); the functions here broadcast arrays
over them. ``tests/test_dynamics.py`` checks them against CommonRoad's ``vehiclemodels``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import legendre as _leg

from env.physics import kernels

__all__ = ["VEHICLE1", "VehicleParams", "center_pose", "constrain_input", "friction_violation"]
__all__ += ["scale_action", "step_ks", "yaw_rate"]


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

    @functools.cached_property
    def vector(self) -> np.ndarray:
        """The parameters as the kernels of ``env/physics/kernels.py`` read them."""
        return kernels.params_vector(self)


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
_SMAT = np.ascontiguousarray(_SMAT)
#: what env/physics/kernels.py's KS step reads: nodes, weights, integration matrix
TABLES = (_NODES, _WEIGHTS, _SMAT)


def _pair(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """``x`` (..., 5) and ``u`` (..., 2) broadcast to one leading shape, as contiguous (N, .) rows."""
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    xs = np.ascontiguousarray(np.broadcast_to(x, (*lead, 5)).reshape(-1, 5), dtype=np.float64)
    us = np.ascontiguousarray(np.broadcast_to(u, (*lead, 2)).reshape(-1, 2), dtype=np.float64)
    return xs, us, lead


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
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    xs, us, lead = _pair(x, u)
    out = np.empty_like(us)
    kernels.constrain_many(xs, us, out, params.vector)
    return out.reshape(*lead, 2)


def step_ks(x: np.ndarray, u: np.ndarray, dt: float, params: VehicleParams = VEHICLE1, substeps: int = 1) -> np.ndarray:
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
    xs, us, lead = _pair(x, u)
    out = np.empty_like(xs)
    kernels.step_many(xs, us, out, float(dt), params.vector, int(substeps), *TABLES)
    return out.reshape(*lead, 5)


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


def friction_violation(x: np.ndarray, accel: np.ndarray | float, params: VehicleParams = VEHICLE1) -> np.ndarray:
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


def center_pose(x: np.ndarray, params: VehicleParams = VEHICLE1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    flat = np.ascontiguousarray(a.reshape(-1, 2))
    out = np.empty_like(flat)
    kernels.scale_many(flat, out, params.vector)
    return out.reshape(a.shape)
