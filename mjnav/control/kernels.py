"""The NMPC tracker's per-step arithmetic outside the solver, compiled with numba: the plan over
the horizon (`horizon_reference`), the previous solution re-timed (`shifted_trajectories`), the
decision vector of a guess (`pack_guess`), the static world's half-planes (`half_planes`) and
the learner's window (`window_terms`).

Each kernel does the floating-point operations of the NumPy code it replaces, in the same
order (no fastmath: no contraction into fused multiply-adds, no reassociation), so that a run
is the same to the bit; that NumPy code is kept as the reference (`mjnav.types.Plan.states_at`
/ `commands_at`, `NMPCTracker._shifted_reference`, `NMPCProblem.initial_guess`,
`NMPCTracker._planes_reference`, `IterativeLearner.window_error`), and the tests hold each
kernel to it exactly on random inputs. What the kernels leave to NumPy: the learner's matrix
products (BLAS: its summation order is its own).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mjnav.maps.field import FieldArrays, ShapeArrays
from mjnav.maps.kernels import field_clearance, field_surfaces

TWO_PI = 2 * np.pi  # as `mjnav.types.wrap_angle` computes it


@njit(cache=True)
def wrap(a):
    """`mjnav.types.wrap_angle` of one angle: ``pi - mod(pi - a, 2 pi)``, with NumPy's float
    ``mod`` (C fmod, moved onto the divisor's sign; an exact zero is +0)."""
    x = np.pi - a
    m = np.fmod(x, TWO_PI)
    if m != 0.0:
        if m < 0.0:
            m += TWO_PI
    else:
        m = 0.0
    return np.pi - m


@njit(cache=True)
def horizon_reference(times, states, commands, t, dt, z_out, v_out):
    """`Plan.states_at` (into ``z_out``, (N+1, 3)) and `Plan.commands_at` (into ``v_out``,
    (N, 2)) at the times ``t + dt k``, k = 0..N, of a plan with at least two times."""
    n_t = times.size
    lo_t, hi_t = times[0], times[n_t - 1]
    for k in range(z_out.shape[0]):
        ts = t + dt * k
        tt = min(max(ts, lo_t), hi_t)  # np.clip
        lo, hi = 0, n_t  # searchsorted(times, tt, side="right")
        while lo < hi:
            mid = (lo + hi) // 2
            if times[mid] <= tt:
                lo = mid + 1
            else:
                hi = mid
        i = min(max(lo - 1, 0), n_t - 2)
        span = times[i + 1] - times[i]
        a = (tt - times[i]) / span if span > 0 else 0.0
        z0, z1 = states[i], states[i + 1]
        z_out[k, 0] = z0[0] + a * (z1[0] - z0[0])
        z_out[k, 1] = z0[1] + a * (z1[1] - z0[1])
        z_out[k, 2] = wrap(z0[2] + a * wrap(z1[2] - z0[2]))
        if k < v_out.shape[0]:
            done = ts >= hi_t
            v_out[k, 0] = 0.0 if done else commands[i, 0]
            v_out[k, 1] = 0.0 if done else commands[i, 1]


@njit(cache=True)
def _interp_grid(s, fp):
    """``np.interp(s, arange(len(fp)), fp)`` at one point: NumPy's arithmetic (the slope of
    the interval, times the offset, plus its left value; a node's own value at a node)."""
    last = fp.size - 1
    if s < 0.0:
        return fp[0]
    if s >= last:
        return fp[last]
    j = int(np.floor(s))
    if j == s:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / ((j + 1.0) - j)
    out = slope * (s - j) + fp[j]
    if math.isnan(out):
        out = slope * (s - (j + 1.0)) + fp[j + 1]
        if math.isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return out


@njit(cache=True)
def shifted_trajectories(states, inputs, shift, s_out, u_out):
    """`NMPCTracker._shifted_reference`: a solution's states (N+1, 3) and inputs (N, 2)
    re-timed by ``shift`` steps (held at their ends) into ``s_out`` and ``u_out``."""
    n = inputs.shape[0]
    col = np.empty(n + 1)
    for c in range(3):
        for k in range(n + 1):
            col[k] = states[k, c]
        for k in range(n + 1):
            s_out[k, c] = _interp_grid(shift + k, col)
    for k in range(n):
        idx = min(max(int(np.floor((shift + k) + 1e-9)), 0), n - 1)
        u_out[k, 0] = inputs[idx, 0]
        u_out[k, 1] = inputs[idx, 1]


@njit(cache=True)
def pack_guess(x0, u_prev, states, inputs, nx, nw, out):
    """`NMPCProblem.initial_guess` into ``out`` (zeroed here; N stages, ``out.size = N (nx +
    nw) + nx``, read from the first N+1 rows of ``states`` and N of ``inputs``): stage k's
    state [x, y, theta, the input before it] at ``k (nx + nw)``, its controls [v, omega, 0, 0]
    after."""
    out[:] = 0.0
    stride = nx + nw
    n = (out.size - nx) // stride
    for k in range(n + 1):
        at = k * stride
        if k == 0:
            out[0], out[1], out[2] = x0[0], x0[1], x0[2]
            out[3], out[4] = u_prev[0], u_prev[1]
        else:
            out[at], out[at + 1], out[at + 2] = states[k, 0], states[k, 1], states[k, 2]
            out[at + 3], out[at + 4] = inputs[k - 1, 0], inputs[k - 1, 1]
        if k < n:
            out[at + nx], out[at + nx + 1] = inputs[k, 0], inputs[k, 1]


@njit(cache=True)
def _half_planes(F, S, px, py, pose_x, pose_y, floor, out):
    n = px.size
    d = np.empty(n)
    nrm = np.empty((n, 2))
    field_surfaces(F, S, px, py, d, nrm)
    here = field_clearance(F, pose_x, pose_y)
    shift = floor - here
    if not shift > 0.0:  # Python's max(0.0, shift)
        shift = 0.0
    for k in range(n):
        out[k, 0] = nrm[k, 0]
        out[k, 1] = nrm[k, 1]
        out[k, 2] = (nrm[k, 0] * px[k] + nrm[k, 1] * py[k]) - d[k] - shift
    return shift


@njit(cache=True)
def half_planes_flat(values, grad, x0, y0, res, bounds, labels, c, is_box, r, h, cos, sin,
                     px, py, pose_x, pose_y, floor, out):  # fmt: skip
    """`half_planes` with the field's and the shapes' arrays one by one (a named tuple costs
    numba's dispatcher more to type than the step's whole arithmetic)."""
    F = FieldArrays(values, grad, x0, y0, res, bounds, labels)
    S = ShapeArrays(c, is_box, r, h, cos, sin)
    return _half_planes(F, S, px, py, pose_x, pose_y, floor, out)


def half_planes(
    field_arrays: FieldArrays,
    shape_arrays: ShapeArrays,
    px: np.ndarray,
    py: np.ndarray,
    pose: np.ndarray,
    floor: float,
    out: np.ndarray,
) -> float:
    """`NMPCTracker._planes_reference`: into ``out`` (N, 3) the half-plane (nx, ny, c) of the
    surface nearest each point (px, py) (`DistanceField.surface`), moved back by the floor's
    shift ``max(0, floor - clearance at the pose)``, which it returns."""
    F, S = field_arrays, shape_arrays
    return half_planes_flat(F.values, F.grad, F.x0, F.y0, F.res, F.bounds, F.labels,
                            S.c, S.is_box, S.r, S.h, S.cos, S.sin,
                            px, py, float(pose[0]), float(pose[1]), floor, out)  # fmt: skip


@njit(cache=True)
def window_terms(poses, inputs, n, dt, velocity, scale, b, g, known):
    """The NumPy-free part of `IterativeLearner.window_error` ("prediction" error) and of the
    projection G, for a window of ``n`` transitions (``poses`` (n+1, 3), ``inputs`` (n, 2)):
    B into ``b`` (3n x m n, `lifted_b`), G into ``g`` (m n x 3n, `projection` with ``scale``
    = s / dt^2), and into ``known`` (n, 3) the measured minus the modelled displacement
    without the estimate (``cumsum(steps) - cumsum(nominal)``)."""
    m = 2 if velocity else 3
    b[:, :] = 0.0
    g[:, :] = 0.0
    blk = np.zeros((n, 3, m))
    for j in range(n):
        th = poses[j, 2]
        if velocity:
            blk[j, 0, 0] = dt * math.cos(th)
            blk[j, 1, 0] = dt * math.sin(th)
            blk[j, 2, 1] = dt
        else:
            for a in range(3):
                blk[j, a, a] = dt * 1.0
    for i in range(n):  # B: lower[i, j] * block j (an upper block is 0 * block, as einsum's)
        for j in range(n):
            one = 1.0 if i >= j else 0.0
            for a in range(3):
                for c in range(m):
                    b[3 * i + a, m * j + c] = one * blk[j, a, c]
        for a in range(3):  # G: scale * B_ii' on the diagonal
            for c in range(m):
                g[m * i + c, 3 * i + a] = scale * blk[i, a, c]
    moved0 = moved1 = moved2 = 0.0
    nom0 = nom1 = nom2 = 0.0
    for j in range(n):
        th = poses[j, 2]
        s0 = poses[j + 1, 0] - poses[j, 0]
        s1 = poses[j + 1, 1] - poses[j, 1]
        s2 = wrap(poses[j + 1, 2] - poses[j, 2])
        u0, u1 = inputs[j, 0], inputs[j, 1]
        if j == 0:
            moved0, moved1, moved2 = s0, s1, s2
            nom0 = (dt * math.cos(th)) * u0
            nom1 = (dt * math.sin(th)) * u0
            nom2 = dt * u1
        else:
            moved0 += s0
            moved1 += s1
            moved2 += s2
            nom0 += (dt * math.cos(th)) * u0
            nom1 += (dt * math.sin(th)) * u0
            nom2 += dt * u1
        known[j, 0] = moved0 - nom0
        known[j, 1] = moved1 - nom1
        known[j, 2] = moved2 - nom2


@njit(cache=True)
def all_finite(a):
    """``np.all(np.isfinite(a))`` of a vector."""
    finite = True
    for i in range(a.size):
        if not math.isfinite(a[i]):
            finite = False
            break
    return finite


@njit(cache=True)
def _shortfall(lo, x):
    """``np.max(np.maximum(lo - x, 0.0), initial=0.0)``: NaN once a difference is NaN."""
    out = 0.0
    for i in range(x.size):
        d = lo[i] - x[i]
        if math.isnan(d) or math.isnan(out):
            out = math.nan
        elif d > out:
            out = d
    return out


@njit(cache=True)
def violation(lbg, g, ubg, lbx, w, ubx):
    """`mjnav.control.nmpc.problem.violation_reference`: the largest violation of
    ``lbg <= g <= ubg`` and ``lbx <= w <= ubx``, the four maxima taken in Python's ``max``
    order (a later one replaces the first only when greater: a NaN first stays)."""
    out = _shortfall(lbg, g)
    for v in (_shortfall(g, ubg), _shortfall(lbx, w), _shortfall(w, ubx)):
        if v > out:
            out = v
    return out


@njit(cache=True)
def _block_sum(a, lo, n):
    """NumPy's pairwise summation of ``a[lo:lo + n]`` for n <= 128: 8 running sums."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r = np.empty(8)
    for j in range(8):
        r[j] = a[lo + j]
    i = 8
    while i < n - (n % 8):
        for j in range(8):
            r[j] += a[lo + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def pairwise_sum(a, lo, n):
    """``np.sum`` of ``a[lo:lo + n]`` (a float64 vector) in NumPy's order: its pairwise
    summation (8 running sums over blocks of up to 128; beyond, the sum of the two halves,
    the first a multiple of 8), from 0. The halving runs on an explicit stack (numba's cache
    does not keep a recursive function safely)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    depth = 64
    los = np.empty(depth, dtype=np.int64)
    ns = np.empty(depth, dtype=np.int64)
    stage = np.zeros(depth, dtype=np.int64)  # 0: left half to do, 1: right half to do
    left = np.empty(depth)
    los[0], ns[0], stage[0], top = lo, n, 0, 0
    value = 0.0
    while True:
        if ns[top] <= 128:  # a leaf: its value goes up until a node still needs its right half
            value = _block_sum(a, los[top], ns[top])
            top -= 1
            while top >= 0 and stage[top] == 1:
                value = left[top] + value
                top -= 1
            if top < 0:
                return value
            left[top] = value  # that node's left half is done: its right half next
            stage[top] = 1
            n2 = ns[top] // 2
            n2 -= n2 % 8
            los[top + 1], ns[top + 1], stage[top + 1] = los[top] + n2, ns[top] - n2, 0
            top += 1
        else:  # split: the left half first
            n2 = ns[top] // 2
            n2 -= n2 % 8
            los[top + 1], ns[top + 1], stage[top + 1] = los[top], n2, 0
            top += 1


@njit(cache=True)
def slack_sums(controls, col, linear):
    """``np.sum(s**2 + linear * s)`` for the slack columns ``s = controls[:, col]`` and
    ``controls[:, col + 1]`` (`NMPCProblem.solve`'s price of the margins given up): each term
    as NumPy rounds it, summed in NumPy's order (`pairwise_sum`)."""
    n = controls.shape[0]
    terms = np.empty(n)
    out = np.empty(2)
    for c in range(2):
        for k in range(n):
            s = controls[k, col + c]
            terms[k] = s * s + linear * s
        out[c] = pairwise_sum(terms, 0, n)
    return out[0], out[1]


def warm_up() -> None:
    """Load every kernel of the tracker's step (numba caches them on disk) on the argument
    types the tracker passes, once per process, when the tracker is built rather than inside
    a run's first steps (about 30 ms of loading that the run's clock would count)."""
    if slack_sums.signatures:
        return
    from mjnav.maps.field import DistanceField
    from mjnav.world import Shape

    one = np.zeros(1)
    wrap(0.0)
    all_finite(one)
    violation(one, one, one, one, one, one)
    slack_sums(np.zeros((2, 4)), 2, 0.01)
    horizon_reference(np.arange(2.0), np.zeros((2, 3)), np.zeros((1, 2)), 0.0, 0.1,
                      np.zeros((2, 3)), np.zeros((1, 2)))  # fmt: skip
    shifted_trajectories(np.zeros((2, 3)), np.zeros((1, 2)), 0.0, np.zeros((2, 3)),
                         np.zeros((1, 2)))  # fmt: skip
    pack_guess(np.zeros(3), np.zeros(2), np.zeros((2, 3)), np.zeros((1, 2)), 5, 4, np.zeros(14))
    window_terms(np.zeros((2, 3)), np.zeros((1, 2)), 1, 0.1, True, 1.0, np.zeros((3, 2)),
                 np.zeros((2, 3)), np.zeros((1, 3)))  # fmt: skip
    field = DistanceField.from_shapes(
        (0.0, 2.0, 0.0, 2.0), [Shape("circle", 1.0, 1.0, radius=0.2)], 0.5
    )
    half_planes(field._kernel_arrays(), field._shape_arrays(), one, one, np.zeros(3), 0.1,
                np.zeros((1, 3)))  # fmt: skip
