"""The RFNN and its EKF training compiled with numba: the scalar twins of
`mjnav.planning.rfnn.network` (eqs. 6-11) and `mjnav.planning.rfnn.ekf` (eqs. 12-15, 41, in
the command space), for one weight set at a time.

The network's fixed structure crosses into numba as a `NetworkArrays` named tuple.
Only plain loops are used (no np.linalg, no BLAS), so numba needs nothing beyond itself.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mjnav.planning.rfnn.network import FIRING_FLOOR, N_IN, N_OUT, N_RULES, N_W, RULES

CONSEQUENT = {"sum": 0, "sum_abs": 1, "constant": 2}  # the factor of eq. 9, as an integer


class NetworkArrays(NamedTuple):
    """The fixed structure of one `mjnav.planning.rfnn.network.RFNN`."""

    centers: np.ndarray  # (2, 4) membership centres, columns in eq. 53's order
    sigma: np.ndarray  # (4,) membership widths
    lo: np.ndarray  # (4,) inputs are saturated to [lo, hi]
    hi: np.ndarray  # (4,)
    eta: np.ndarray  # (2,) output bounds of eq. 11
    rules: np.ndarray  # (16, 4) membership index of each input in each rule
    consequent: int  # `CONSEQUENT` code
    normalised: bool  # eq. 7's firing strengths normalised to sum to one


def network_arrays(rfnn) -> NetworkArrays:
    """`NetworkArrays` of a `mjnav.planning.rfnn.network.RFNN`."""
    return NetworkArrays(
        rfnn.centers,
        rfnn.sigma,
        rfnn.lo,
        rfnn.hi,
        rfnn.eta,
        RULES,
        CONSEQUENT[rfnn.consequent],
        rfnn.normalised,
    )


@njit(cache=True)
def forward(y, a, s3_prev, net, gamma, s3, out, gain):
    """eqs. 6-11 for one start; fills s3 (16), out (2) and gain (2) = total / (1+eta|s4|)^2."""
    centers, sigma, lo, hi, eta, rules, consequent, normalised = net
    x = np.empty(4)
    total = 0.0
    for i in range(N_IN):
        x[i] = min(max(y[i], lo[i]), hi[i])
        if consequent == 0:
            total += x[i]
        elif consequent == 1:
            total += abs(x[i])
    if consequent == 2:
        total = 1.0
    mem = np.empty((N_IN, 2))
    for i in range(N_IN):
        for m in range(2):
            mem[i, m] = math.exp(-((x[i] - centers[m, i]) ** 2) / sigma[i] ** 2)
    s2 = np.ones(N_RULES)
    for r in range(N_RULES):
        for i in range(N_IN):
            s2[r] *= mem[i, rules[r, i]]
    if normalised:
        norm = max(s2.sum(), FIRING_FLOOR)
        for r in range(N_RULES):
            s2[r] /= norm
    s4 = np.zeros(2)
    for r in range(N_RULES):
        s3[r] = (1.0 - gamma) * s2[r] + gamma * s3_prev[r]
        for o in range(N_OUT):
            s4[o] += a[r * N_OUT + o] * s3[r]
    for o in range(N_OUT):
        s4[o] *= total
        out[o] = s4[o] / (1.0 + eta[o] * abs(s4[o]))
        gain[o] = total / (1.0 + eta[o] * abs(s4[o])) ** 2


@njit(cache=True)
def solve_spd3(H, b, m):
    """Solve the SPD system H x = b (m x m, m <= 3) by Cholesky; b may have several columns."""
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = H[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(max(s, 1e-300))
            else:
                L[i, j] = s / L[j, j]
    x = b.copy()
    for c in range(b.shape[1]):
        for i in range(m):
            s = x[i, c]
            for k in range(i):
                s -= L[i, k] * x[k, c]
            x[i, c] = s / L[i, i]
        for i in range(m - 1, -1, -1):
            s = x[i, c]
            for k in range(i + 1, m):
                s -= L[k, i] * x[k, c]
            x[i, c] = s / L[i, i]
    return x


@njit(cache=True)
def ekf_update(a, P, Gm, Jv, e, mask, q):
    """eqs. 12-15 and 41 through the command space (as ekf.ekf_update_factored)."""
    M = 3
    Jm = np.zeros((M, 2))
    em = np.zeros(M)
    m = 0
    for i in range(M):
        if mask[i]:
            m += 1
            em[i] = e[i]
            Jm[i, 0], Jm[i, 1] = Jv[i, 0], Jv[i, 1]
    m = max(m, 1)
    PG = np.zeros((N_W, 2))
    for i in range(N_W):
        for c in range(2):
            s = 0.0
            for k in range(N_W):
                s += P[i, k] * Gm[c, k]
            PG[i, c] = s
    A = np.zeros((2, 2))
    for c in range(2):
        for d in range(2):
            s = 0.0
            for k in range(N_W):
                s += Gm[c, k] * PG[k, d]
            A[c, d] = s
    OPO = np.zeros((M, M))
    for i in range(M):
        for j in range(M):
            s = 0.0
            for c in range(2):
                for d in range(2):
                    s += Jm[i, c] * A[c, d] * Jm[j, d]
            OPO[i, j] = s
    trace = OPO[0, 0] + OPO[1, 1] + OPO[2, 2]
    r = 0.5 * ((em[0] ** 2 + em[1] ** 2 + em[2] ** 2) / (64.0 * m) + 3.0 * trace / m)
    H = OPO.copy()
    for i in range(M):
        H[i, i] += max(r, 1e-12) if mask[i] else 1.0
    rhs = np.zeros((M, 3))
    for i in range(M):
        rhs[i, 0] = em[i]
        rhs[i, 1] = Jm[i, 0]
        rhs[i, 2] = Jm[i, 1]
    sol = solve_spd3(H, rhs, M)
    w = np.zeros(2)  # Jv^T H^-1 e
    Mid = np.zeros((2, 2))  # Jv^T H^-1 Jv
    for c in range(2):
        for i in range(M):
            w[c] += Jm[i, c] * sol[i, 0]
            Mid[c, 0] += Jm[i, c] * sol[i, 1]
            Mid[c, 1] += Jm[i, c] * sol[i, 2]
    for i in range(N_W):
        a[i] -= PG[i, 0] * w[0] + PG[i, 1] * w[1]
    T = np.zeros((N_W, 2))  # PG Mid
    for i in range(N_W):
        for d in range(2):
            T[i, d] = PG[i, 0] * Mid[0, d] + PG[i, 1] * Mid[1, d]
    for i in range(N_W):
        for j in range(i, N_W):
            v = P[i, j] - (T[i, 0] * PG[j, 0] + T[i, 1] * PG[j, 1])
            v2 = P[j, i] - (T[j, 0] * PG[i, 0] + T[j, 1] * PG[i, 1])
            avg = 0.5 * (v + v2)
            P[i, j] = avg
            P[j, i] = avg
    for i in range(N_W):
        P[i, i] += q


@njit(cache=True)
def forward_ws(y, a, s3_prev, net, gamma, s3, out, gain, ws):
    """`forward` without heap allocations: `firing_ws` then `output_ws`; ``ws`` (>= 28
    floats) holds the temporaries. The same operations in the same order, so the same bits
    (`tests/test_rfnn_kernels.py`)."""
    total = firing_ws(y, s3_prev, net, gamma, s3, ws)
    output_ws(a, s3, total, net.eta, out, gain)


@njit(cache=True)
def firing_ws(y, s3_prev, net, gamma, s3, ws):
    """The part of `forward_ws` that does not read the weights ``a``: eqs. 6-8 into ``s3``
    (16); returns eq. 9's factor (the sum of the saturated inputs). Within a rollout step the
    network's input and recurrent state are fixed, so this is the same for every EKF update
    of the step and for the step taken: computed once per step, and `output_ws` gives each
    forward pass from it. The same operations in the same order as `forward_ws`, so
    ``firing_ws`` then `output_ws` is `forward_ws` to the bit (`tests/test_rfnn_kernels.py`).
    ``ws``: >= 28 floats of temporaries."""
    centers, sigma, lo, hi, _, rules, consequent, normalised = net
    x = ws[0:4]
    mem = ws[4:12]  # mem[2 i + m]
    s2 = ws[12:28]
    total = 0.0
    for i in range(N_IN):
        x[i] = min(max(y[i], lo[i]), hi[i])
        if consequent == 0:
            total += x[i]
        elif consequent == 1:
            total += abs(x[i])
    if consequent == 2:
        total = 1.0
    for i in range(N_IN):
        for m in range(2):
            mem[2 * i + m] = math.exp(-((x[i] - centers[m, i]) ** 2) / sigma[i] ** 2)
    for r in range(N_RULES):
        s2[r] = 1.0
        for i in range(N_IN):
            s2[r] *= mem[2 * i + rules[r, i]]
    if normalised:
        norm = max(s2.sum(), FIRING_FLOOR)
        for r in range(N_RULES):
            s2[r] /= norm
    for r in range(N_RULES):
        s3[r] = (1.0 - gamma) * s2[r] + gamma * s3_prev[r]
    return total


@njit(cache=True, inline="always")
def output_ws(a, s3, total, eta, out, gain):
    """The rest of `forward_ws`: eqs. 9-11 for the weights ``a`` from the recurrent layer
    ``s3`` and eq. 9's factor ``total`` of `firing_ws`; fills ``out`` (2) and ``gain`` (2)."""
    s40 = 0.0
    s41 = 0.0
    for r in range(N_RULES):
        s40 += a[r * N_OUT] * s3[r]
        s41 += a[r * N_OUT + 1] * s3[r]
    s40 *= total
    s41 *= total
    out[0] = s40 / (1.0 + eta[0] * abs(s40))
    gain[0] = total / (1.0 + eta[0] * abs(s40)) ** 2
    out[1] = s41 / (1.0 + eta[1] * abs(s41))
    gain[1] = total / (1.0 + eta[1] * abs(s41)) ** 2


class EKFWork(NamedTuple):
    """Preallocated temporaries of `ekf_update_split` (one set per rollout)."""

    PG0: np.ndarray  # (32,) P G^T, column 0
    PG1: np.ndarray  # (32,) column 1
    T0: np.ndarray  # (32,) PG Mid, column 0
    T1: np.ndarray  # (32,)


@njit(cache=True)
def ekf_work():
    return EKFWork(np.zeros(N_W), np.zeros(N_W), np.zeros(N_W), np.zeros(N_W))


@njit(cache=True)
def _opo(ji0, ji1, jj0, jj1, a00, a01, a10, a11):
    """OPO[i, j] of `ekf_update`: sum over (c, d) of Jm[i, c] A[c, d] Jm[j, d], from +0.0."""
    s = 0.0
    s += ji0 * a00 * jj0
    s += ji0 * a01 * jj1
    s += ji1 * a10 * jj0
    s += ji1 * a11 * jj1
    return s


@njit(cache=True)
def _solve3(L00, L10, L11, L20, L21, L22, b0, b1, b2):
    """One column of `solve_spd3`'s two substitutions with its factor L (3 x 3)."""
    x0 = b0 / L00
    s = b1
    s -= L10 * x0
    x1 = s / L11
    s = b2
    s -= L20 * x0
    s -= L21 * x1
    x2 = s / L22
    x2 = x2 / L22
    s = x1
    s -= L21 * x2
    x1 = s / L11
    s = x0
    s -= L10 * x1
    s -= L20 * x2
    x0 = s / L00
    return x0, x1, x2


@njit(cache=True)
def ekf_update_split(a, P, g0, g1, Jv, e, mask, q, W):
    """`ekf_update` for the G of one rollout step, given as its two nonzero halves: row 0 of
    G is ``g0[r]`` at index ``2 r`` and zero at odd ones, row 1 ``g1[r]`` at ``2 r + 1`` and
    zero at even ones (the consequent weight ``a[2 r + o]`` drives only output ``o``). The
    products with those exact zeros are left out of the sums; a finite sum that starts at
    +0.0 is never -0.0, so adding a +-0.0 product leaves it unchanged, and what is left are
    the same operations in the same order: the same bits as `ekf_update` (P finite; it is
    tested). P is symmetric to the bit (every update writes one value to both P[i, j] and
    P[j, i]), so its rows stand for its columns. No heap allocations (``W``: `EKFWork`)."""
    PG0, PG1, T0, T1 = W
    # the masked rows (an inactive row's Jacobian and error are zero, as in `ekf_update`)
    m = 0
    e0, j00, j01 = 0.0, 0.0, 0.0
    e1, j10, j11 = 0.0, 0.0, 0.0
    e2, j20, j21 = 0.0, 0.0, 0.0
    if mask[0]:
        m += 1
        e0, j00, j01 = e[0], Jv[0, 0], Jv[0, 1]
    if mask[1]:
        m += 1
        e1, j10, j11 = e[1], Jv[1, 0], Jv[1, 1]
    if mask[2]:
        m += 1
        e2, j20, j21 = e[2], Jv[2, 0], Jv[2, 1]
    m = max(m, 1)
    # PG[i, c] = sum_k P[i, k] G[c, k], over the k where G[c, k] may be nonzero, k ascending
    for i in range(N_W):
        PG0[i] = 0.0
        PG1[i] = 0.0
    for r in range(N_RULES):
        Pe = P[2 * r]  # = P[:, 2 r]
        Po = P[2 * r + 1]
        ge, go = g0[r], g1[r]
        for i in range(N_W):
            PG0[i] += Pe[i] * ge
            PG1[i] += Po[i] * go
    a00 = 0.0
    a01 = 0.0
    a10 = 0.0
    a11 = 0.0
    for r in range(N_RULES):
        a00 += g0[r] * PG0[2 * r]
        a01 += g0[r] * PG1[2 * r]
        a10 += g1[r] * PG0[2 * r + 1]
        a11 += g1[r] * PG1[2 * r + 1]
    # the 3 x 3 algebra of `ekf_update` in scalars, each sum in its order from +0.0; the
    # solve reads H's lower triangle only, so OPO's upper one is not formed
    o00 = _opo(j00, j01, j00, j01, a00, a01, a10, a11)
    o10 = _opo(j10, j11, j00, j01, a00, a01, a10, a11)
    o11 = _opo(j10, j11, j10, j11, a00, a01, a10, a11)
    o20 = _opo(j20, j21, j00, j01, a00, a01, a10, a11)
    o21 = _opo(j20, j21, j10, j11, a00, a01, a10, a11)
    o22 = _opo(j20, j21, j20, j21, a00, a01, a10, a11)
    trace = o00 + o11 + o22
    r = 0.5 * ((e0**2 + e1**2 + e2**2) / (64.0 * m) + 3.0 * trace / m)
    h00 = o00 + (max(r, 1e-12) if mask[0] else 1.0)
    h11 = o11 + (max(r, 1e-12) if mask[1] else 1.0)
    h22 = o22 + (max(r, 1e-12) if mask[2] else 1.0)
    # solve_spd3's Cholesky factor
    L00 = math.sqrt(max(h00, 1e-300))
    L10 = o10 / L00
    s = h11
    s -= L10 * L10
    L11 = math.sqrt(max(s, 1e-300))
    L20 = o20 / L00
    s = o21
    s -= L20 * L10
    L21 = s / L11
    s = h22
    s -= L20 * L20
    s -= L21 * L21
    L22 = math.sqrt(max(s, 1e-300))
    x00, x10, x20 = _solve3(L00, L10, L11, L20, L21, L22, e0, e1, e2)  # H^-1 e
    x01, x11, x21 = _solve3(L00, L10, L11, L20, L21, L22, j00, j10, j20)  # H^-1 Jv[:, 0]
    x02, x12, x22 = _solve3(L00, L10, L11, L20, L21, L22, j01, j11, j21)  # H^-1 Jv[:, 1]
    w0 = 0.0  # Jv^T H^-1 e
    w0 += j00 * x00
    w0 += j10 * x10
    w0 += j20 * x20
    w1 = 0.0
    w1 += j01 * x00
    w1 += j11 * x10
    w1 += j21 * x20
    m00 = 0.0  # Jv^T H^-1 Jv
    m00 += j00 * x01
    m00 += j10 * x11
    m00 += j20 * x21
    m01 = 0.0
    m01 += j00 * x02
    m01 += j10 * x12
    m01 += j20 * x22
    m10 = 0.0
    m10 += j01 * x01
    m10 += j11 * x11
    m10 += j21 * x21
    m11 = 0.0
    m11 += j01 * x02
    m11 += j11 * x12
    m11 += j21 * x22
    for i in range(N_W):
        a[i] -= PG0[i] * w0 + PG1[i] * w1
    for i in range(N_W):
        T0[i] = PG0[i] * m00 + PG1[i] * m10
        T1[i] = PG0[i] * m01 + PG1[i] * m11
    # P[i, j] = (U[i, j] + U[j, i]) / 2, U = P - T PG^T; U[j, i] from row i (P symmetric)
    for i in range(N_W):
        t0, t1, p0, p1 = T0[i], T1[i], PG0[i], PG1[i]
        Pi = P[i]
        for j in range(N_W):
            u = Pi[j] - (t0 * PG0[j] + t1 * PG1[j])  # U[i, j]
            v = Pi[j] - (T0[j] * p0 + T1[j] * p1)  # U[j, i]
            Pi[j] = 0.5 * (u + v)
    for i in range(N_W):
        P[i, i] += q
