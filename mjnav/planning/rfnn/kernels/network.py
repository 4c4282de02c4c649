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
    """`forward` without heap allocations: ``ws`` (>= 28 floats) holds its temporaries.
    The same operations in the same order, so the same bits (`tests/test_rfnn.py`)."""
    centers, sigma, lo, hi, eta, rules, consequent, normalised = net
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
    s40 = 0.0
    s41 = 0.0
    for r in range(N_RULES):
        s3[r] = (1.0 - gamma) * s2[r] + gamma * s3_prev[r]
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
    small: np.ndarray  # (64,) the 3 x 3 algebra


@njit(cache=True)
def ekf_work():
    return EKFWork(np.zeros(N_W), np.zeros(N_W), np.zeros(N_W), np.zeros(N_W), np.zeros(64))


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
    M = 3
    PG0, PG1, T0, T1, sm = W
    Jm = sm[0:6]  # Jm[2 i + c]
    em = sm[6:9]
    A = sm[9:13]  # A[2 c + d]
    OPO = sm[13:22]  # OPO[3 i + j]
    H = sm[22:31]
    rhs = sm[31:40]  # rhs[3 i + c]
    L = sm[40:49]
    x = sm[49:58]
    m = 0
    for i in range(M):
        if mask[i]:
            m += 1
            em[i] = e[i]
            Jm[2 * i], Jm[2 * i + 1] = Jv[i, 0], Jv[i, 1]
        else:
            em[i] = 0.0
            Jm[2 * i], Jm[2 * i + 1] = 0.0, 0.0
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
    A[0], A[1], A[2], A[3] = a00, a01, a10, a11
    for i in range(M):
        for j in range(M):
            s = 0.0
            for c in range(2):
                for d in range(2):
                    s += Jm[2 * i + c] * A[2 * c + d] * Jm[2 * j + d]
            OPO[3 * i + j] = s
    trace = OPO[0] + OPO[4] + OPO[8]
    r = 0.5 * ((em[0] ** 2 + em[1] ** 2 + em[2] ** 2) / (64.0 * m) + 3.0 * trace / m)
    for i in range(9):
        H[i] = OPO[i]
    for i in range(M):
        H[4 * i] += max(r, 1e-12) if mask[i] else 1.0
    for i in range(M):
        rhs[3 * i] = em[i]
        rhs[3 * i + 1] = Jm[2 * i]
        rhs[3 * i + 2] = Jm[2 * i + 1]
    # solve_spd3(H, rhs, 3), its loops on the flat arrays
    for i in range(9):
        L[i] = 0.0
    for i in range(M):
        for j in range(i + 1):
            s = H[3 * i + j]
            for k in range(j):
                s -= L[3 * i + k] * L[3 * j + k]
            if i == j:
                L[4 * i] = math.sqrt(max(s, 1e-300))
            else:
                L[3 * i + j] = s / L[4 * j]
    for i in range(9):
        x[i] = rhs[i]
    for c in range(3):
        for i in range(M):
            s = x[3 * i + c]
            for k in range(i):
                s -= L[3 * i + k] * x[3 * k + c]
            x[3 * i + c] = s / L[4 * i]
        for i in range(M - 1, -1, -1):
            s = x[3 * i + c]
            for k in range(i + 1, M):
                s -= L[3 * k + i] * x[3 * k + c]
            x[3 * i + c] = s / L[4 * i]
    w0 = 0.0  # Jv^T H^-1 e
    w1 = 0.0
    m00 = 0.0  # Jv^T H^-1 Jv
    m01 = 0.0
    m10 = 0.0
    m11 = 0.0
    for i in range(M):
        w0 += Jm[2 * i] * x[3 * i]
        m00 += Jm[2 * i] * x[3 * i + 1]
        m01 += Jm[2 * i] * x[3 * i + 2]
    for i in range(M):
        w1 += Jm[2 * i + 1] * x[3 * i]
        m10 += Jm[2 * i + 1] * x[3 * i + 1]
        m11 += Jm[2 * i + 1] * x[3 * i + 2]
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
