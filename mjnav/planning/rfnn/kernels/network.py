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
