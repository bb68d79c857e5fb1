"""Unit tests for ``env.physics.dynamics`` (pure numpy/scipy unit tests: no SUMO, no Gym needed).

The reference is CommonRoad's ``vehicle_dynamics_ks`` with ``parameters_vehicle1``, integrated
over each 0.1 s step with the input held constant by scipy's DOP853 at rtol = atol = 1e-13.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from vehiclemodels.parameters_vehicle1 import parameters_vehicle1
from vehiclemodels.utils.acceleration_constraints import acceleration_constraints
from vehiclemodels.utils.steering_constraints import steering_constraints
from vehiclemodels.vehicle_dynamics_ks import vehicle_dynamics_ks

from env.physics.dynamics import (
    VEHICLE1,
    VehicleParams,
    center_pose,
    constrain_input,
    friction_violation,
    scale_action,
    step_ks,
    yaw_rate,
)

P_REF = parameters_vehicle1()
DT = 0.1  # [s]
N_STEPS = 150  # 15 s episode
TOL = 1e-6  # max abs error per state component
# [x, y, delta, v, yaw]: at rest, moderate, fast with steering near a bound, near v_max, reversing
INITIAL_STATES = [
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1.0, -2.0, 0.5, 10.0, 1.0],
    [0.0, 0.0, -0.9, 30.0, -2.0],
    [5.0, 5.0, 0.9, 44.0, 0.0],
    [0.0, 0.0, 0.0, -13.0, 3.0],
]


def _ref_step(x: np.ndarray, u: np.ndarray, dt: float = DT) -> np.ndarray:
    sol = solve_ivp(
        lambda _t, y: vehicle_dynamics_ks(y, u, P_REF),
        (0.0, dt),
        x,
        method="DOP853",
        rtol=1e-13,
        atol=1e-13,
    )
    assert sol.success
    return sol.y[:, -1]


def _random_inputs(rng: np.random.Generator, n: int = N_STEPS) -> np.ndarray:
    """Piecewise-constant random inputs (blocks of 3-30 steps) so that bounds are reached."""
    blocks = []
    while sum(len(b) for b in blocks) < n:
        u = [rng.uniform(-0.6, 0.6), rng.uniform(-15.0, 15.0)]  # beyond the limits on purpose
        blocks.append(np.tile(u, (int(rng.integers(3, 31)), 1)))
    return np.concatenate(blocks)[:n]


def test_params_match_commonroad_vehicle1() -> None:
    p = VEHICLE1
    assert (p.length, p.width, p.a, p.b) == (P_REF.l, P_REF.w, P_REF.a, P_REF.b)
    s, lon = P_REF.steering, P_REF.longitudinal
    assert (p.steer_min, p.steer_max, p.steer_rate_min, p.steer_rate_max) == (
        s.min,
        s.max,
        s.v_min,
        s.v_max,
    )
    assert (p.v_min, p.v_max, p.v_switch, p.a_max) == (
        lon.v_min,
        lon.v_max,
        lon.v_switch,
        lon.a_max,
    )
    assert p.wheelbase == pytest.approx(0.88392 + 1.50876)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.a = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_reference_over_episode(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x0 = np.array(INITIAL_STATES)
    u_seq = np.stack([_random_inputs(rng) for _ in INITIAL_STATES], axis=1)  # (T, N, 2)
    x_ref, x_batch, x_single = x0.copy(), x0.copy(), [row.copy() for row in x0]
    err = np.zeros(5)
    visited = []
    for u in u_seq:
        visited.append(np.concatenate([x_ref, u], axis=1))
        x_ref = np.array([_ref_step(xi, ui) for xi, ui in zip(x_ref, u, strict=True)])
        x_batch = step_ks(x_batch, u, DT)
        x_single = [step_ks(xi, ui, DT) for xi, ui in zip(x_single, u, strict=True)]
        err = np.maximum(err, np.abs(x_batch - x_ref).max(axis=0))
        err = np.maximum(err, np.abs(np.array(x_single) - x_ref).max(axis=0))
    assert err.max() < TOL, f"max abs error per state component: {err}"
    # The episodes must actually exercise the constraint regimes.
    vis = np.concatenate(visited)
    delta, v, acc = vis[:, 2], vis[:, 3], vis[:, 6]
    assert np.any(np.abs(delta) > VEHICLE1.steer_max - 1e-9), "steering bound never reached"
    assert np.any((v > VEHICLE1.v_switch) & (acc * v > VEHICLE1.a_max * VEHICLE1.v_switch))
    assert np.any((v < 0.0) & (acc < 0.0)), "never braked into reverse"


def test_matches_reference_outside_bounds_and_at_speed_limits() -> None:
    x0 = np.array(
        [
            [0.0, 0.0, 0.95, 46.0, 0.0],  # beyond steer_max and v_max
            [0.0, 0.0, -0.95, -14.0, 1.0],  # beyond steer_min and v_min
            [0.0, 0.0, 0.2, 45.7, 0.0],  # reaches v_max within the first step
            [0.0, 0.0, 0.2, -13.85, 0.0],  # reaches v_min within the first step
        ]
    )
    u = np.array([[0.4, 5.0], [-0.4, -5.0], [0.3, 20.0], [0.3, -20.0]])
    x_ref, x_ours = x0.copy(), x0.copy()
    for _ in range(10):
        x_ref = np.array([_ref_step(xi, ui) for xi, ui in zip(x_ref, u, strict=True)])
        x_ours = step_ks(x_ours, u, DT)
        assert np.abs(x_ours - x_ref).max() < TOL
    np.testing.assert_allclose(x_ours[:, 2], [0.95, -0.95, 0.5, 0.5], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(x_ours[:, 3], [46.0, -14.0, 45.8, -13.9])
    # Pushing back inwards moves the state again.
    x_in = step_ks(x0[:2], [[-0.4, -1.0], [0.4, 1.0]], DT)
    np.testing.assert_allclose(x_in[:, 2:4], [[0.91, 45.9], [-0.91, -13.9]], atol=1e-12)


def test_batch_axes_equal_single_calls() -> None:
    rng = np.random.default_rng(42)
    x = np.stack(
        [
            rng.uniform(-50, 50, (4, 3)),
            rng.uniform(-50, 50, (4, 3)),
            rng.uniform(-1.0, 1.0, (4, 3)),  # some beyond the steering bounds
            rng.uniform(-15.0, 47.0, (4, 3)),  # some beyond the speed bounds
            rng.uniform(-np.pi, np.pi, (4, 3)),
        ],
        axis=-1,
    )
    u = np.stack([rng.uniform(-0.6, 0.6, (4, 3)), rng.uniform(-15, 15, (4, 3))], axis=-1)
    u[0, 0] = 0.0  # no input at all
    out = step_ks(x, u, DT)
    assert out.shape == (4, 3, 5) and out.dtype == np.float64
    single = np.array([[step_ks(x[i, j], u[i, j], DT) for j in range(3)] for i in range(4)])
    np.testing.assert_allclose(out, single, rtol=0, atol=1e-11)
    # Broadcasting of u against x, and substeps only refine an already converged result.
    np.testing.assert_allclose(step_ks(x, u[0, 0], DT), step_ks(x, np.zeros((4, 3, 2)), DT))
    np.testing.assert_allclose(step_ks(x, u[0], DT), step_ks(x, np.broadcast_to(u[0], u.shape), DT))
    np.testing.assert_allclose(step_ks(x, u, DT, substeps=3), out, rtol=0, atol=1e-10)
    np.testing.assert_allclose(step_ks(x[1, 2], u[1, 2], DT, substeps=3), out[1, 2], atol=1e-10)


def test_bad_shapes_raise() -> None:
    with pytest.raises(ValueError, match="expected x"):
        step_ks(np.zeros(4), np.zeros(2), DT)
    with pytest.raises(ValueError, match="expected x"):
        step_ks(np.zeros(5), np.zeros(3), DT)
    with pytest.raises(ValueError, match="dt > 0"):
        step_ks(np.zeros(5), np.zeros(2), 0.0)


def test_steering_stays_within_bounds() -> None:
    rng = np.random.default_rng(7)
    x = np.zeros((64, 5))
    x[:, 3] = rng.uniform(0.0, 20.0, 64)
    for _ in range(N_STEPS):
        u = np.stack([rng.choice([-1.0, 1.0], 64) * 0.8, rng.uniform(-5, 5, 64)], axis=-1)
        u[rng.random(64) < 0.2, 0] *= -1.0
        x = step_ks(x, u, DT)
        assert np.all(np.abs(x[:, 2]) <= VEHICLE1.steer_max)
    for delta, sv in [(0.91, 0.4), (0.91, 5.0), (-0.91, -0.4), (-0.91, -5.0)]:
        x_b = step_ks([0.0, 0.0, delta, 10.0, 0.0], [sv, 0.0], DT)
        assert x_b[2] == delta, "pushing outward at the bound must keep the bound"
    x_in = step_ks([0.0, 0.0, 0.91, 10.0, 0.0], [-1.0, 0.0], DT)
    assert x_in[2] == pytest.approx(0.91 - 0.4 * DT)  # steering velocity clipped to 0.4 rad/s
    x_hit = step_ks([0.0, 0.0, 0.89, 10.0, 0.0], [0.4, 0.0], DT)  # hits the bound after 0.05 s
    assert x_hit[2] == 0.91


def test_acceleration_limits() -> None:
    p = VEHICLE1
    k = 2.0 * p.a_max * p.v_switch  # d(v^2)/dt above v_switch at full throttle [m^2/s^3]
    cases = [
        (0.0, 20.0, 11.5 * DT),  # below v_switch: clipped to a_max
        (20.0, 11.5, math.sqrt(20.0**2 + k * DT)),  # above v_switch: a_max * v_switch / v
        (4.0, 11.5, math.sqrt(p.v_switch**2 + k * (DT - (p.v_switch - 4.0) / 11.5))),  # crossing
        (10.0, 2.0, 10.0 + 2.0 * DT),  # above v_switch but below the power limit (5.47 m/s^2)
        (10.0, -30.0, 10.0 - 11.5 * DT),  # braking clipped to -a_max
        (45.7, 10.0, 45.8),  # stops at v_max
        (-13.85, -11.5, -13.9),  # stops at v_min
    ]
    for v0, acc, v_expected in cases:
        x1 = step_ks([0.0, 0.0, 0.0, v0, 0.0], [0.0, acc], DT)
        assert x1[3] == pytest.approx(v_expected, abs=1e-12), (v0, acc)
        assert x1[0] == pytest.approx(_ref_step(np.array([0.0, 0, 0, v0, 0]), [0.0, acc])[0])
    assert step_ks([0.0, 0.0, 0.0, 20.0, 0.0], [0.0, 11.5], DT)[3] < 20.0 + 11.5 * DT - 0.5


def test_constrain_input_matches_commonroad() -> None:
    p = VEHICLE1
    deltas = [-1.0, -0.91, -0.5, 0.0, 0.91, 1.0]
    speeds = [-14.0, -13.9, 0.0, 4.755, 4.8, 20.0, 45.8, 46.0]
    svs = [-1.0, -0.4, -0.1, 0.0, 0.1, 0.4, 1.0]
    accs = [-20.0, -11.5, -1.0, 0.0, 1.0, 5.0, 11.5, 20.0]
    grid = np.array(np.meshgrid(deltas, speeds, svs, accs, indexing="ij")).reshape(4, -1).T
    x = np.zeros((len(grid), 5))
    x[:, 2], x[:, 3] = grid[:, 0], grid[:, 1]
    got = constrain_input(x, grid[:, 2:], p)
    want = [
        (
            steering_constraints(d, sv, P_REF.steering),
            acceleration_constraints(v, a, P_REF.longitudinal),
        )
        for d, v, sv, a in grid
    ]
    np.testing.assert_array_equal(got, np.array(want, dtype=float))


def test_scale_action() -> None:
    np.testing.assert_allclose(scale_action([0.5, -0.5]), [0.2, -5.75])
    np.testing.assert_allclose(scale_action([2.0, -3.0]), [0.4, -11.5])  # clipped
    batch = scale_action(np.array([[[1.0, 1.0]], [[-1.0, 0.0]]]))
    assert batch.shape == (2, 1, 2)
    np.testing.assert_allclose(batch, [[[0.4, 11.5]], [[-0.4, 0.0]]])
    for bad in (np.array([np.nan, 0.5]), np.array([[0.1, np.inf], [0.0, 0.0]]), [-np.inf, 0]):
        with pytest.raises(ValueError, match=re.escape(repr(np.asarray(bad, dtype=float)))):
            scale_action(bad)
    with pytest.raises(ValueError):
        scale_action([0.1, 0.2, 0.3])


def test_yaw_rate_and_friction_violation() -> None:
    x = np.array([[0.0, 0.0, 0.1, 10.0, 0.0], [0.0, 0.0, 0.1, 20.0, 0.0]])
    # 10 / 2.39268 * tan(0.1) = 0.419340 rad/s -> lateral 10 * 0.41934 = 4.1934 m/s^2 (^2 = 17.58)
    np.testing.assert_allclose(yaw_rate(x), [0.4193401, 0.8386802], rtol=1e-6)
    assert bool(friction_violation(x[0], 11.0))  # 121 + 17.58 = 138.6 > 132.25
    assert not bool(friction_violation(x[0], 10.0))  # 100 + 17.58 = 117.6 < 132.25
    assert not bool(friction_violation(x[0], -10.0))
    # At 20 m/s the lateral part alone is 16.77 m/s^2 > 11.5 m/s^2.
    viol = friction_violation(x, np.array([0.0, 0.0]))
    assert viol.dtype == np.bool_
    np.testing.assert_array_equal(viol, [False, True])


def test_center_pose() -> None:
    b = 1.50876
    x = np.array(
        [
            [1.0, 2.0, 0.3, 5.0, 0.0],
            [1.0, 2.0, 0.0, 0.0, np.pi / 2],
            [-3.0, 4.0, 0.0, 1.0, np.pi],
            [0.0, 0.0, 0.0, 1.0, np.pi / 4],
        ]
    )
    cx, cy, yaw = center_pose(x)
    np.testing.assert_allclose(cx, [1.0 + b, 1.0, -3.0 - b, b / math.sqrt(2)], atol=1e-12)
    np.testing.assert_allclose(cy, [2.0, 2.0 + b, 4.0, b / math.sqrt(2)], atol=1e-12)
    np.testing.assert_array_equal(yaw, x[:, 4])
    cx1, cy1, _ = center_pose(x[0], VehicleParams(b=2.0))
    assert (cx1, cy1) == (3.0, 2.0)


@pytest.mark.parametrize("n_envs", [1, 5])
def test_fused_apply_kernel_matches_reference_over_episode(n_envs: int) -> None:
    """JunctionCore.apply's kernel (action scaling, constraints, KS step, clock) at E = 1 and
    E = 5 against CommonRoad's KS model integrated by scipy: the same kernel for every E."""
    from env.physics import kernels
    from env.physics.dynamics import TABLES

    rng = np.random.default_rng(11 + n_envs)
    x = np.array(INITIAL_STATES[:n_envs], dtype=float)
    ref = x.copy()
    prev_accel, t = np.zeros(n_envs), np.zeros(n_envs)
    actions = rng.uniform(-1.3, 1.3, (40, n_envs, 2))  # some beyond [-1, 1]: clipped
    for a in actions:
        u = np.clip(a, -1, 1) * [P_REF.steering.v_max, P_REF.longitudinal.a_max]
        want_acc = [acceleration_constraints(r[3], ui[1], P_REF.longitudinal) for r, ui in zip(ref, u, strict=True)]
        assert kernels.apply_actions(x, prev_accel, t, a, DT, VEHICLE1.vector, *TABLES) == -1
        ref = np.array([_ref_step(r, ui) for r, ui in zip(ref, u, strict=True)])
        np.testing.assert_allclose(x, ref, rtol=0, atol=TOL)
        np.testing.assert_allclose(prev_accel, want_acc, rtol=0, atol=1e-5)  # at states 1e-6 apart
    np.testing.assert_allclose(t, 40 * DT, atol=1e-12)
    bad = np.zeros((n_envs, 2))
    bad[-1, 1] = np.nan
    before = x.copy()
    assert kernels.apply_actions(x, prev_accel, t, bad, DT, VEHICLE1.vector, *TABLES) == n_envs - 1
    np.testing.assert_array_equal(x, before)  # a bad action changes nothing


def test_friction_circle_boundary_and_other_vehicle_parameters() -> None:
    """Exactly on the circle is no violation (``>``, not ``>=``); the check uses the given vehicle's
    wheelbase and a_max, not vehicle 1's."""
    p = dataclasses.replace(VEHICLE1, a=1.0, b=1.0, a_max=5.0)  # wheelbase 2 m
    x = np.array([0.0, 0.0, math.atan(0.5), 4.0, 0.0])  # yaw rate 4 / 2 * 0.5 = 1 rad/s: lateral 4 m/s^2
    assert yaw_rate(x, p) == pytest.approx(1.0)
    assert not bool(friction_violation(x, 3.0, p))  # 9 + 16 = 25 = a_max^2
    assert bool(friction_violation(x, 3.0 + 1e-9, p))  # with vehicle 1's wheelbase: 9 + 9.6 < 25
    assert not bool(friction_violation(x, 10.0)) and bool(friction_violation(x, 11.5 + 1e-9))  # vehicle 1
    assert not bool(friction_violation(x, 3.0, dataclasses.replace(p, a_max=6.0)))


def test_gauss_tables_integrate_polynomials_exactly() -> None:
    """The KS step's quadrature (built at import, so checked here by calling it): nodes and weights of
    Gauss-Legendre on [0, 1], and ``smat @ f(nodes)`` the integral of ``f`` from 0 to each node."""
    from env.physics.dynamics import TABLES, _gauss_tables

    for m in (3, 6):
        nodes, weights, smat = _gauss_tables(m)
        z, w = np.polynomial.legendre.leggauss(m)
        np.testing.assert_allclose(nodes, (z + 1) / 2, atol=1e-15)
        np.testing.assert_allclose(weights, w / 2, atol=1e-15)
        assert weights.sum() == pytest.approx(1.0, abs=1e-14)
        for k in range(m):  # degree m - 1 is integrated exactly
            np.testing.assert_allclose(smat @ nodes**k, nodes ** (k + 1) / (k + 1), atol=1e-13)
            assert weights @ nodes ** (2 * k) == pytest.approx(1 / (2 * k + 1), abs=1e-13)
    for got, want in zip(TABLES, _gauss_tables(6), strict=True):
        np.testing.assert_array_equal(got, want)
    assert TABLES[2].flags.c_contiguous
