"""EKF training of the RFNN weights, eqs. 12-16 with the r_k adaptation of eq. 41.

The weights ``a`` (flattened, n = 32) are the filter state and ``P`` its covariance. With
``O = d o^T / d a`` (n x m, eq. 16) and ``e = o - o_d`` (eq. 13):

    eq. 14  K = P O [R + O^T P O]^-1
    eq. 12  a <- a - K e
    eq. 15  P <- Q + [I - K O^T] P
    eq. 41  R = r I,  r = 1/2 (|e|^2 / (64 m) + 3 tr(O^T P O) / m)

Batched over ``S`` weight sets; observation rows may be inactive (``mask`` False): their
column of ``O`` and their residual are zero and they do not count in ``m``, which leaves the
update exactly that of the active rows alone (R is diagonal).
"""

from __future__ import annotations

import numpy as np

R_FLOOR = 1e-12  # smallest r_k, so that [R + O^T P O] is always invertible


def adapt_r(e: np.ndarray, O: np.ndarray, P: np.ndarray, m: np.ndarray) -> np.ndarray:
    """r_k of eq. 41, shape (S,). ``e`` (S, M), ``O`` (S, n, M), ``P`` (S, n, n)."""
    OPO = np.einsum("snm,snk,skl->sml", O, P, O)
    trace = np.einsum("smm->s", OPO)
    m = np.maximum(m, 1)
    return 0.5 * (np.sum(e * e, axis=1) / (64.0 * m) + 3.0 * trace / m)


def ekf_update(
    a: np.ndarray, P: np.ndarray, O: np.ndarray, e: np.ndarray, mask: np.ndarray, q: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of eqs. 12-15 for each of ``S`` filters.

    ``a`` (S, n), ``P`` (S, n, n), ``O`` (S, n, M), ``e`` (S, M), ``mask`` (S, M) bool.
    Returns the new ``a``, ``P`` and ``r`` (S,).
    """
    O = O * mask[:, None, :]
    e = np.where(mask, e, 0.0)  # an inactive row's o may be inf (no obstacle): never inf*0
    m = mask.sum(axis=1)
    r = adapt_r(e, O, P, m)
    M = O.shape[2]
    PO = P @ O  # (S, n, M)
    # R + O^T P O; an inactive row gets 1 on its diagonal (it is decoupled: zero column of O),
    # and r is kept off 0 so that H stays invertible when O and e both vanish
    diag = np.where(mask, np.maximum(r, R_FLOOR)[:, None], 1.0)
    H = np.einsum("snm,snk->smk", O, PO) + diag[:, :, None] * np.eye(M)
    K = np.linalg.solve(H, PO.transpose(0, 2, 1)).transpose(0, 2, 1)  # P O H^-1 (H symmetric)
    a_new = a - np.einsum("snm,sm->sn", K, e)  # eq. 12
    n = P.shape[1]
    P_new = q * np.eye(n) + P - K @ np.transpose(PO, (0, 2, 1))  # eq. 15: (I - K O^T) P
    P_new = 0.5 * (P_new + np.transpose(P_new, (0, 2, 1)))  # keep it symmetric in floating point
    return a_new, P_new, r


def ekf_update_factored(
    a: np.ndarray,
    P: np.ndarray,
    G: np.ndarray,
    Jv: np.ndarray,
    e: np.ndarray,
    mask: np.ndarray,
    q: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`ekf_update` for ``O = G^T Jv^T``, the chain rule of eq. 38 with ``G = d v / d a``
    (S, 2, n) and ``Jv = d o / d v`` (S, M, 2): the same eqs. 12-15, computed through the
    2-dimensional command space (``O^T P O = Jv (G P G^T) Jv^T``), which is several times
    cheaper than forming ``O``. Tested against `ekf_update`.
    """
    Jv = Jv * mask[:, :, None]
    e = np.where(mask, e, 0.0)  # an inactive row's o may be inf (no obstacle): never inf*0
    m = np.maximum(mask.sum(axis=1), 1)
    PG = P @ np.transpose(G, (0, 2, 1))  # (S, n, 2)
    A = G @ PG  # (S, 2, 2) = G P G^T
    OPO = Jv @ A @ np.transpose(Jv, (0, 2, 1))  # (S, M, M)
    trace = np.trace(OPO, axis1=1, axis2=2)
    r = 0.5 * (np.sum(e * e, axis=1) / (64.0 * m) + 3.0 * trace / m)  # eq. 41
    diag = np.where(mask, np.maximum(r, R_FLOOR)[:, None], 1.0)
    H = OPO + diag[:, :, None] * np.eye(OPO.shape[1])
    Hinv_e = np.linalg.solve(H, e[:, :, None])  # (S, M, 1)
    step = PG @ (np.transpose(Jv, (0, 2, 1)) @ Hinv_e)  # K e = P O H^-1 e, (S, n, 1)
    a_new = a - step[:, :, 0]  # eq. 12
    Hinv_Jv = np.linalg.solve(H, Jv)  # (S, M, 2)
    Mid = np.transpose(Jv, (0, 2, 1)) @ Hinv_Jv  # (S, 2, 2)
    P_new = P - PG @ Mid @ np.transpose(PG, (0, 2, 1))  # eq. 15 (before Q)
    P_new = 0.5 * (P_new + np.transpose(P_new, (0, 2, 1)))
    P_new += q * np.eye(P.shape[1])
    return a_new, P_new, r
