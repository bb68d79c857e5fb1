"""The step's hot math, written once as compiled scalar kernels (numba) and looped over envs.

One implementation serves E = 1 and E = 512: the public functions of ``env/physics/dynamics.py`` and
``env/physics/road.py`` (:class:`~env.physics.road.PathBatch`) call these kernels (tests call the
target-block and rectangle kernels alone), and :class:`env.task.core.JunctionCore` calls the two fused ones
(:func:`apply_actions`, :func:`observe_geometry`) once per vector step. The kernels perform the
IEEE operations of the numpy code they replace, in the same order where numpy's order is
defined (element-wise operations, sequential sums of a few terms), so observations compare
equal to the pre-kernel batched path; ``tests/test_golden.py`` pins that.

Compiled once per machine and cached on disk (``cache=True``, in ``__pycache__``); the first
import after a change of this file compiles them again (see docs/speed.md for the figure).
The file stays one module, above the ~400 lines the project's style sets for a module, on purpose:
numba checks a cached kernel against its own source file only (extending the check to other files is numba PR #8396,
unmerged), so a kernel calling a kernel kept in another file would run a stale compiled callee
after an edit of that file.

Conventions: ``p`` is the vehicle parameter vector of :func:`params_vector`; angles in radians;
lengths in metres.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi
#: Lower end of the range target headings relative to the ego are reported in (see
#: env/physics/coordinates.py, which re-exports it as RELATIVE_HEADING_MIN).
RELATIVE_HEADING_MIN = -0.75 * math.pi

# indices of params_vector()
(
    P_LENGTH,
    P_WIDTH,
    P_A,
    P_B,
    P_STEER_MIN,
    P_STEER_MAX,
    P_SR_MIN,
    P_SR_MAX,
    P_V_MIN,
    P_V_MAX,
    P_V_SWITCH,
    P_A_MAX,
    P_INV_L,
    P_K,
    P_POS_LIMIT_NUM,
    P_VMAX_SQ,
    P_AMAX_SQ,
    P_WHEELBASE,
) = range(18)
# PathBatch.FIELDS
F_X, F_Y, F_HEAD, F_CURV, F_HALF, F_CL, F_CR, F_BOUND = range(8)
N_FIELDS = 8
N_TARGETS = 5
TARGET_FIELDS = 4


def params_vector(p) -> np.ndarray:
    """The float64 vector the kernels read a :class:`env.physics.dynamics.VehicleParams` from (the
    derived constants computed as the numpy code computed them)."""
    return np.array(
        [
            p.length,
            p.width,
            p.a,
            p.b,
            p.steer_min,
            p.steer_max,
            p.steer_rate_min,
            p.steer_rate_max,
            p.v_min,
            p.v_max,
            p.v_switch,
            p.a_max,
            1.0 / p.wheelbase,
            2.0 * p.a_max * p.v_switch,
            p.a_max * p.v_switch,
            p.v_max**2,
            p.a_max**2,
            p.wheelbase,
        ]
    )


# ---------------------------------------------------------------- angles


@njit(cache=True)
def wrap(a):
    """Wrap to (-pi, pi] (numpy's ``pi - mod(pi - a, 2 pi)``, bit for bit)."""
    return math.pi - (math.pi - a) % TWO_PI


@njit(cache=True)
def wrap_from(a, lo):
    """Wrap to [lo, lo + 2 pi)."""
    return lo + (a - lo) % TWO_PI


# ---------------------------------------------------------------- KS1 dynamics


@njit(cache=True)
def scale(steer, accel, p):
    """A normalised action in [-1, 1]^2 (clipped) -> [steering velocity, acceleration]."""
    return min(max(steer, -1.0), 1.0) * p[P_SR_MAX], min(max(accel, -1.0), 1.0) * p[P_A_MAX]


@njit(cache=True)
def scale_many(a, out, p):
    for e in range(a.shape[0]):
        out[e, 0], out[e, 1] = scale(a[e, 0], a[e, 1], p)


@njit(cache=True)
def constrain(delta, v, sv, acc, p):
    """CommonRoad's steering and acceleration constraints at steering angle ``delta``, speed ``v``."""
    if (delta <= p[P_STEER_MIN] and sv <= 0) or (delta >= p[P_STEER_MAX] and sv >= 0):
        sv = 0.0
    else:
        sv = min(max(sv, p[P_SR_MIN]), p[P_SR_MAX])
    pos_limit = p[P_POS_LIMIT_NUM] / max(v, p[P_V_SWITCH]) if v > p[P_V_SWITCH] else p[P_A_MAX]
    if (v <= p[P_V_MIN] and acc <= 0) or (v >= p[P_V_MAX] and acc >= 0):
        acc = 0.0
    else:
        acc = min(max(acc, -p[P_A_MAX]), pos_limit)
    return sv, acc


@njit(cache=True)
def _node_state(t, d0, sv, d_lo, d_hi, v0, a1, t1, v1sq, k, v_lo, v_hi):
    if t <= t1:
        v = v0 + a1 * t
    else:
        v = math.sqrt(max(v1sq + k * (t - t1), 0.0))
    return min(max(d0 + sv * t, d_lo), d_hi), min(max(v, v_lo), v_hi)


@njit(cache=True)
def step_one(x, out, sv, acc, dt, p, n, nodes, weights, smat):
    """Advance one KS state ``x`` (5,) by ``dt`` under the raw input (sv, acc), into ``out`` (5,).

    With the input constant, steering and speed are piecewise closed-form; their switching
    times split [0, dt] into <= 4 smooth segments, each integrated by Gauss-Legendre
    collocation of ``len(nodes)`` nodes (``smat`` the integration matrix, row i = node i), each
    cut into ``n`` equal pieces.
    """
    d0, v0, yaw0 = x[2], x[3], x[4]
    sv = min(max(sv, p[P_SR_MIN]), p[P_SR_MAX])
    d_lo, d_hi = min(d0, p[P_STEER_MIN]), max(d0, p[P_STEER_MAX])
    if sv == 0.0:
        t_d = dt
    else:
        t_d = ((d_hi if sv > 0.0 else d_lo) - d0) / sv
    pos = acc > 0.0
    a1 = min(acc, p[P_A_MAX]) if pos else max(acc, -p[P_A_MAX])
    a1_safe = 1.0 if a1 == 0.0 else a1
    k = p[P_K]
    v1 = max(v0, p[P_POS_LIMIT_NUM] / a1_safe)
    v1sq = v1 * v1
    t1 = (v1 - v0) / a1_safe if pos else math.inf
    v_lo, v_hi = min(v0, p[P_V_MIN]), max(v0, p[P_V_MAX])
    if pos:
        t_cap = (p[P_V_MAX] - v0) / a1_safe if p[P_V_MAX] <= v1 else t1 + (p[P_VMAX_SQ] - v1sq) / k
    else:
        t_cap = (v_lo - v0) / a1_safe if a1 < 0.0 else dt
    # the switching times, clipped to [0, dt] and sorted
    e1, e2, e3 = min(max(t_d, 0.0), dt), min(max(t1, 0.0), dt), min(max(t_cap, 0.0), dt)
    if e1 > e2:
        e1, e2 = e2, e1
    if e2 > e3:
        e2, e3 = e3, e2
    if e1 > e2:
        e1, e2 = e2, e1
    inv_l = p[P_INV_L]
    m = nodes.size
    w = np.empty(m)
    vn = np.empty(m)
    cum = 0.0
    sx = 0.0  # the segments' x, y increments summed as numpy's sum reduction does: g0 + ((0 + g1) + ...)
    sy = 0.0
    gx0 = 0.0
    gy0 = 0.0
    first = True
    for seg in range(4):
        lo = 0.0 if seg == 0 else (e1 if seg == 1 else (e2 if seg == 2 else e3))
        hi = e1 if seg == 0 else (e2 if seg == 1 else (e3 if seg == 2 else dt))
        h = hi - lo
        if n > 1:
            h = h / n
        for j in range(n):
            start = lo + h * j if n > 1 else lo
            seg_yaw = 0.0
            for i in range(m):
                d, v = _node_state(start + h * nodes[i], d0, sv, d_lo, d_hi, v0, a1, t1, v1sq, k, v_lo, v_hi)
                w[i] = v * math.tan(d) * inv_l
                vn[i] = v
                seg_yaw += w[i] * weights[i]
            seg_yaw = seg_yaw * h
            cum = seg_yaw if first else cum + seg_yaw  # the cumulative sum including this segment
            base = yaw0 + cum - seg_yaw
            gx = 0.0
            gy = 0.0
            for i in range(m):
                acc_i = 0.0
                for q in range(m):
                    acc_i += w[q] * smat[i, q]
                yaw_i = base + h * acc_i
                hv = h * vn[i]
                gx += hv * math.cos(yaw_i) * weights[i]
                gy += hv * math.sin(yaw_i) * weights[i]
            if first:
                gx0, gy0 = gx, gy
            else:
                sx += gx
                sy += gy
            first = False
    sx = gx0 + sx
    sy = gy0 + sy
    yaw = yaw0 + cum
    out[0] = x[0] + sx
    out[1] = x[1] + sy
    d_end, v_end = _node_state(dt, d0, sv, d_lo, d_hi, v0, a1, t1, v1sq, k, v_lo, v_hi)
    out[2] = d_end
    out[3] = v_end
    out[4] = yaw


@njit(cache=True)
def step_many(x, u, out, dt, p, n, nodes, weights, smat):
    """:func:`step_one` of states ``x`` (N, 5) under raw inputs ``u`` (N, 2), into ``out``."""
    for e in range(x.shape[0]):
        step_one(x[e], out[e], u[e, 0], u[e, 1], dt, p, n, nodes, weights, smat)


@njit(cache=True)
def constrain_many(x, u, out, p):
    for e in range(x.shape[0]):
        out[e, 0], out[e, 1] = constrain(x[e, 2], x[e, 3], u[e, 0], u[e, 1], p)


@njit(cache=True)
def apply_actions(x, prev_accel, t, action, dt, p, nodes, weights, smat):
    """One step of every env: scale the actions (E, 2) and check them, the applied acceleration
    into ``prev_accel``, the KS step of ``x`` in place, the clock ``t`` on by ``dt``.

    Returns -1, or the first env whose action is NaN or infinite (then nothing has changed).
    """
    for e in range(x.shape[0]):
        if not (math.isfinite(action[e, 0]) and math.isfinite(action[e, 1])):
            return e
    out = np.empty(5)
    for e in range(x.shape[0]):
        sv, acc = scale(action[e, 0], action[e, 1], p)
        prev_accel[e] = constrain(x[e, 2], x[e, 3], sv, acc, p)[1]
        step_one(x[e], out, sv, acc, dt, p, 1, nodes, weights, smat)
        x[e, :] = out
        t[e] = t[e] + dt
    return -1


# ---------------------------------------------------------------- reference paths


@njit(cache=True)
def project_one(data, n, last, ds, e, x, y, window_lo, window_hi, full):
    """Arc length and lateral offset (left positive) of point (x, y) on env ``e``'s path, and the
    nearest sample's index. The nearest sample is searched in ``last[e] + [window_lo,
    window_hi)`` clipped to the path, or over the whole padded grid if ``full``."""
    ne = n[e]
    if full:
        lo, hi = 0, data.shape[1]
    else:
        lo, hi = max(last[e] + window_lo, 0), min(last[e] + window_hi, ne)
    best = math.inf
    i = lo
    for j in range(lo, hi):
        d2 = (data[e, j, F_X] - x) ** 2 + (data[e, j, F_Y] - y) ** 2
        if d2 < best:
            best, i = d2, j
    dx, dy = x - data[e, i, F_X], y - data[e, i, F_Y]
    c, s_ = math.cos(data[e, i, F_HEAD]), math.sin(data[e, i, F_HEAD])
    s = min(max(i * ds + c * dx + s_ * dy, 0.0), (ne - 1) * ds)
    return s, -s_ * dx + c * dy, i


@njit(cache=True)
def sample_one(data, n, ds, e, s, out):
    """Every field of env ``e``'s path at arc length ``s`` into ``out`` (F,), linear between
    samples, the last sample held beyond the end."""
    ne = n[e]
    u = min(max(s / ds, 0.0), float(ne - 1))
    k = min(int(u), max(ne - 2, 0))
    f = u - k
    for q in range(data.shape[2]):
        lo = data[e, k, q]
        out[q] = lo + (data[e, k + 1, q] - lo) * f


@njit(cache=True)
def any_reset(last, idx):
    """Whether an env of ``idx`` has not been projected since its reset: then the batch searches
    every env's whole path (the numpy code it replaces did, and the golden file pins it)."""
    for r in range(idx.size):
        if last[idx[r]] < 0:
            return True
    return False


@njit(cache=True)
def project_many(data, n, last, ds, idx, xy, s_out, lat_out, window_lo, window_hi):
    full = any_reset(last, idx)
    for r in range(idx.size):
        e = idx[r]
        s_out[r], lat_out[r], last[e] = project_one(
            data, n, last, ds, e, xy[r, 0], xy[r, 1], window_lo, window_hi, full
        )


@njit(cache=True)
def sample_many(data, n, ds, idx, s, out):
    for r in range(idx.size):
        for q in range(s.shape[1]):
            sample_one(data, n, ds, idx[r], s[r, q], out[r, q])


# ---------------------------------------------------------------- targets and collision


@njit(cache=True)
def target_block_one(cx, cy, yaw, states, present, out, d2):
    """The 5 nearest targets (by current centre distance; ties by slot) of one env in the ego
    frame at every time: ``states`` (H, M, 4), ``present`` (H, M) -> ``out`` (H, 5, 4), absent
    entries zero; ``d2`` (M,) receives the current squared distances."""
    h, m = states.shape[0], states.shape[1]
    c, s_ = math.cos(yaw), math.sin(yaw)
    for j in range(m):
        dx, dy = states[0, j, 0] - cx, states[0, j, 1] - cy
        d2[j] = dx**2 + dy**2
    out[:] = 0.0
    taken = np.zeros(m, dtype=np.bool_)
    for slot in range(min(m, N_TARGETS)):
        best, pick = math.inf, -1
        for j in range(m):
            if taken[j]:
                continue
            dj = d2[j] if present[0, j] else math.inf
            if pick < 0 or dj < best:
                best, pick = dj, j
        taken[pick] = True
        for t in range(h):
            if present[t, pick]:
                dx, dy = states[t, pick, 0] - cx, states[t, pick, 1] - cy
                out[t, slot, 0] = c * dx + s_ * dy
                out[t, slot, 1] = -s_ * dx + c * dy
                out[t, slot, 2] = states[t, pick, 2]
                out[t, slot, 3] = wrap_from(states[t, pick, 3] - yaw, RELATIVE_HEADING_MIN)


@njit(cache=True)
def overlap_one(ax, ay, ayaw, al, aw, bx, by, byaw, bl, bw):
    """Separating-axis test of two rectangles (centre, heading, length, width); touching counts.
    Pairs whose bounding circles are apart are decided without the axis test."""
    dx, dy = bx - ax, by - ay
    reach = 0.5 * (math.hypot(al, aw) + math.hypot(bl, bw))
    if not dx * dx + dy * dy <= reach * reach:
        return False
    ca, sa = math.cos(ayaw), math.sin(ayaw)
    cb, sb = math.cos(byaw), math.sin(byaw)
    la, wa = al / 2, aw / 2
    lb, wb = bl / 2, bw / 2
    cab = abs(ca * cb + sa * sb)  # |cos(yb - ya)|
    sab = abs(sa * cb - ca * sb)  # |sin(yb - ya)|
    # on a's axes (u_a, v_a): a's half extents are la, wa; b's are lb*cab + wb*sab, lb*sab + wb*cab
    if abs(dx * ca + dy * sa) > la + lb * cab + wb * sab:
        return False
    if abs(-dx * sa + dy * ca) > wa + lb * sab + wb * cab:
        return False
    if abs(dx * cb + dy * sb) > lb + la * cab + wa * sab:
        return False
    return not abs(-dx * sb + dy * cb) > wb + la * sab + wa * cab


@njit(cache=True)
def corners_one(cx, cy, yaw, length, width, out):
    """Corners (4, 2) front-left, front-right, rear-right, rear-left."""
    c, s_ = math.cos(yaw), math.sin(yaw)
    hl, hw = length / 2.0, width / 2.0
    for q in range(4):
        lx, ly = hl * (1.0 if q < 2 else -1.0), hw * (1.0 if q == 0 or q == 3 else -1.0)
        out[q, 0] = cx + c * lx - s_ * ly
        out[q, 1] = cy + s_ * lx + c * ly


# ---------------------------------------------------------------- the fused observation


@njit(cache=True)
def observe_geometry(
    idx,
    x,
    prev_accel,
    yaw0,
    t,
    prev_s,
    prev_lat,
    time_out,
    data,
    n,
    last,
    ds,
    offsets,
    window_lo,
    window_hi,
    p,
    states,
    present,
    sizes,
    first,
    offroad_safe,
    starts,
    obs,
    s_out,
    lat_out,
    head_err,
    d_long,
    d_lat,
    collision,
    near_edge,
    corners,
):
    """The geometry of one observation of the envs ``idx``: the centre pose, its projection on
    the path (updates ``last``, ``prev_s``, ``prev_lat``), the 129 observation values into
    ``obs`` (E', 129) float32, the advancement, collision with a present target, and the
    footprint corners of the envs near the road boundary (``near_edge``) for the off-road test.

    ``starts`` holds where the blocks ego, path, goal, road and targets_now begin in ``obs``, read
    from env/task/observation.py's LAYOUT by the caller (the target blocks follow one another from
    targets_now on); the kernel writes each block's values in the layout's order within it.
    """
    at = np.empty((offsets.size, data.shape[2]))
    blocks = np.empty((states.shape[1], N_TARGETS, TARGET_FIELDS))
    d2 = np.empty(states.shape[2])
    b, length, width = p[P_B], p[P_LENGTH], p[P_WIDTH]
    full = any_reset(last, idx)
    ego, path, goal, road, targets = starts[0], starts[1], starts[2], starts[3], starts[4]
    for r in range(idx.size):
        e = idx[r]
        yaw = x[e, 4]
        c, s_ = math.cos(yaw), math.sin(yaw)
        cx, cy = x[e, 0] + b * c, x[e, 1] + b * s_
        s, lat, last[e] = project_one(data, n, last, ds, e, cx, cy, window_lo, window_hi, full)
        for q in range(offsets.size):
            sample_one(data, n, ds, e, s + offsets[q], at[q])
        herr = wrap(yaw - at[0, F_HEAD])
        if first:
            dl, dt_ = 0.0, 0.0
        else:
            dl, dt_ = s - prev_s[e], abs(prev_lat[e]) - abs(lat)
        prev_s[e], prev_lat[e] = s, lat
        s_out[r], lat_out[r], head_err[r], d_long[r], d_lat[r] = s, lat, herr, dl, dt_
        o = obs[r]
        o[ego], o[ego + 1], o[ego + 2], o[ego + 3] = x[e, 3], prev_accel[e], x[e, 2], wrap(yaw - yaw0[e])
        for q in range(1, offsets.size):
            dx, dy = at[q, F_X] - cx, at[q, F_Y] - cy
            w = path + 3 * (q - 1)
            o[w] = c * dx + s_ * dy
            o[w + 1] = -s_ * dx + c * dy
            o[w + 2] = wrap(at[q, F_HEAD] - yaw)
        half = at[0, F_HALF]
        o[goal], o[goal + 1], o[goal + 2], o[goal + 3] = herr, dl, dt_, time_out - t[e]
        o[road], o[road + 1], o[road + 2] = at[0, F_CURV], lat, at[0, F_CL] - lat
        o[road + 3], o[road + 4], o[road + 5] = at[0, F_CR] + lat, half - lat, half + lat
        target_block_one(cx, cy, yaw, states[r], present[r], blocks, d2)
        k = targets
        for h in range(blocks.shape[0]):
            for j in range(N_TARGETS):
                for f in range(TARGET_FIELDS):
                    o[k] = blocks[h, j, f]
                    k += 1
        hit = False
        for j in range(states.shape[2]):
            if present[r, 0, j] and overlap_one(
                cx,
                cy,
                yaw,
                length,
                width,
                states[r, 0, j, 0],
                states[r, 0, j, 1],
                states[r, 0, j, 3],
                sizes[r, j, 0],
                sizes[r, j, 1],
            ):
                hit = True
                break
        collision[r] = hit
        near_edge[r] = at[0, F_BOUND] - abs(lat) <= offroad_safe
        if near_edge[r]:
            corners_one(cx, cy, yaw, length, width, corners[r])
