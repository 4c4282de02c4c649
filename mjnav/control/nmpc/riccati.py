"""A structured QP solver for the NMPC's SQP: a primal-dual interior point method (Mehrotra's
predictor-corrector) whose Newton systems are solved by a Riccati recursion over the stages,
the algorithm of HPIPM (Frison & Diehl 2020), in numba.

The QP, in the SQP's step d = (dx_0, du_0, ..., dx_N):

    min  sum_k 1/2 [dx;du]' [Q S'; S R] [dx;du] + [q; r]' [dx;du]  + 1/2 dx_N' Q_N dx_N + q_N' dx_N
    s.t. dx_{k+1} = A_k dx_k + B_k du_k + c_k,   dx_0 given,
         lg_k <= C_k dx_k + D_k du_k <= ug_k,   lbu_k <= du_k <= ubu_k

(infinite bounds are absent rows; a control with lbu = ubu is held there by a penalty of
``FIX_WEIGHT``). `qp_step` takes the blocks straight from the SQP's CasADi buffer, solves the
QP and returns the new iterate and the multipliers of the NLP's rows (CasADi's sign: L = f +
lam' g). The Hessian may be indefinite: if a Riccati factorisation meets a reduced Hessian that
is not positive definite, the stage Hessians' diagonals are shifted (inertia correction) for
the rest of the QP (making each stage block positive definite first instead, a modified
Cholesky, was tried: large shifts and slower SQP convergence). A warm start (``warm`` > 0)
begins from the slacks and multipliers of ``t_io``, ``lam_io`` (the previous QP's), at least
``warm`` from the boundary.

Per interior-point iteration the Riccati factorisation is done once and used for both the
predictor and the corrector (two back-substitutions); the rows' nonzeros are listed once per
QP (a keep-out row touches x, y and a slack, a wheel row v and omega) and the rows kept are
compacted per stage; A and B are read at their structural nonzeros in the factorisation; every
workspace is allocated once per QP, not per iteration. The stage sizes nx and nu come in as
the lengths of two tuples (`stage_sizes`): a tuple's length is part of its numba type, so the
solver is compiled for each (nx, nu) with the sizes as constants, and LLVM can unroll the stage
loops and sizes the stage workspaces at compile time (the NMPC's nx = 5, nu = 4: its SQP
solves about 1.3x faster than with the sizes read from the arrays' shapes).
"""

from __future__ import annotations

import numpy as np
from numba import njit

FIX_WEIGHT = 1e10  # penalty that holds a control with equal bounds
STEP_TO_BOUNDARY = 0.995
DROP = 10.0  # a row this far from binding at the start is left out (the SQP's KKT test sees it)
# LLVM may reassociate and contract (vectorised reductions); no assumption about inf or nan
FAST = {"nsz", "arcp", "contract", "reassoc"}


def stage_sizes(nx: int, nu: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The (sx, su) of `qp_step` for nx states and nu controls per stage."""
    return (0,) * nx, (0,) * nu


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _chol(a, n, low):
    """Cholesky of a[:n, :n] into low; False if a pivot is not positive."""
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= low[j, k] * low[j, k]
        if not s > 1e-14 * (abs(a[j, j]) + 1e-300) or not s > 0.0:
            return False
        d = np.sqrt(s)
        low[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            low[i, j] = s * inv
    return True


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _factor(Qm, Sm, Rm, A, B, a_nz, b_nz, P, L, K, sx, su):
    """The Riccati factorisation of the LQ with stage Hessians Qm, Sm, Rm: cost-to-go Hessians
    P (N+1), the Cholesky factors L of the reduced input Hessians and the gains K (N). A and B
    are read at their structural nonzeros a_nz, b_nz (rows of (i, j)) only: the unicycle's
    A has 5 of 25, B 5 of 20. ``sx``, ``su``: the stage sizes as tuple types (`qp_step`)."""
    n = A.shape[0]
    nx = len(sx)
    nu = len(su)
    PA = np.empty((nx, nx))
    PB = np.empty((nx, nu))
    Rb = np.empty((nu, nu))
    Sb = np.empty((nu, nx))
    for i in range(nx):
        for j in range(nx):
            P[n, i, j] = Qm[n, i, j]
    for k in range(n - 1, -1, -1):
        Pk = P[k + 1]
        PA[:, :] = 0.0
        PB[:, :] = 0.0
        for e in range(a_nz.shape[0]):
            q = a_nz[e, 0]
            j = a_nz[e, 1]
            v = A[k, q, j]
            for i in range(nx):
                PA[i, j] += Pk[i, q] * v
        for e in range(b_nz.shape[0]):
            q = b_nz[e, 0]
            j = b_nz[e, 1]
            v = B[k, q, j]
            for i in range(nx):
                PB[i, j] += Pk[i, q] * v
        for i in range(nu):
            for j in range(nu):
                Rb[i, j] = Rm[k, i, j]
            for j in range(nx):
                Sb[i, j] = Sm[k, i, j]
        for e in range(b_nz.shape[0]):
            q = b_nz[e, 0]
            i = b_nz[e, 1]
            v = B[k, q, i]
            for j in range(nu):
                Rb[i, j] += v * PB[q, j]
            for j in range(nx):
                Sb[i, j] += v * PA[q, j]
        Lk = L[k]
        if not _chol(Rb, nu, Lk):
            return False
        # K = -Rb^-1 Sb, column by column
        for c in range(nx):
            for i in range(nu):
                s = Sb[i, c]
                for q in range(i):
                    s -= Lk[i, q] * K[k, q, c]
                K[k, i, c] = s / Lk[i, i]
            for i in range(nu - 1, -1, -1):
                s = K[k, i, c]
                for q in range(i + 1, nu):
                    s -= Lk[q, i] * K[k, q, c]
                K[k, i, c] = s / Lk[i, i]
            for i in range(nu):
                K[k, i, c] = -K[k, i, c]
        Pn = P[k]
        for i in range(nx):
            for j in range(nx):
                s = Qm[k, i, j]
                for q in range(nu):
                    s += Sb[q, i] * K[k, q, j]
                Pn[i, j] = s
        for e in range(a_nz.shape[0]):
            q = a_nz[e, 0]
            i = a_nz[e, 1]
            v = A[k, q, i]
            for j in range(nx):
                Pn[i, j] += v * PA[q, j]
        for i in range(nx):
            for j in range(i):
                s = 0.5 * (Pn[i, j] + Pn[j, i])
                Pn[i, j] = s
                Pn[j, i] = s
    return True


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _shift_diagonal(Q0, Qm, R0, Rm, hz_x, hz_u, x, u, more):
    """Add ``more`` to every stage Hessian's diagonal (the QP's own, Q0 and R0, and the Newton
    systems', Qm and Rm, of stages 0..N and 0..N-1) and the matching term to H z (hz_x, hz_u)."""
    n = Q0.shape[0] - 1
    for k in range(n + 1):
        for i in range(Q0.shape[1]):
            Q0[k, i, i] += more
            Qm[k, i, i] += more
            hz_x[k, i] += more * x[k, i]
        if k < n:
            for i in range(R0.shape[1]):
                R0[k, i, i] += more
                Rm[k, i, i] += more
                hz_u[k, i] += more * u[k, i]


@njit(cache=True, fastmath=FAST, error_model="numpy")
def _solve(P, L, K, A, B, a_nz, b_nz, qv, rv, ce, pv, kk, dx, du, pi, sx, su):
    """The LQ's step for gradients qv, rv and dynamics residuals ce with the factorisation
    (P, L, K), from dx_0 = 0; pi[k] (N) the costates of dx_{k+1} = ..., as the multipliers of
    x_{k+1} - F = 0, i.e. -(P dx + p)."""
    n = A.shape[0]
    nx = len(sx)
    nu = len(su)
    pc = np.empty(nx)
    rr = np.empty(nu)
    for i in range(nx):
        pv[n, i] = qv[n, i]
    for k in range(n - 1, -1, -1):
        Pk = P[k + 1]
        for i in range(nx):
            s = pv[k + 1, i]
            for j in range(nx):
                s += Pk[i, j] * ce[k, j]
            pc[i] = s
        for i in range(nu):
            s = rv[k, i]
            for q in range(nx):
                s += B[k, q, i] * pc[q]
            rr[i] = s
        for i in range(nx):
            s = qv[k, i]
            for q in range(nx):
                s += A[k, q, i] * pc[q]
            for q in range(nu):
                s += K[k, q, i] * rr[q]
            pv[k, i] = s
        Lk = L[k]
        for i in range(nu):  # kk = -Rb^-1 rr
            s = rr[i]
            for q in range(i):
                s -= Lk[i, q] * kk[k, q]
            kk[k, i] = s / Lk[i, i]
        for i in range(nu - 1, -1, -1):
            s = kk[k, i]
            for q in range(i + 1, nu):
                s -= Lk[q, i] * kk[k, q]
            kk[k, i] = s / Lk[i, i]
        for i in range(nu):
            kk[k, i] = -kk[k, i]
    for i in range(nx):
        dx[0, i] = 0.0
    for k in range(n):
        for i in range(nu):
            s = kk[k, i]
            for j in range(nx):
                s += K[k, i, j] * dx[k, j]
            du[k, i] = s
        for i in range(nx):
            s = ce[k, i]
            for j in range(nx):
                s += A[k, i, j] * dx[k, j]
            for j in range(nu):
                s += B[k, i, j] * du[k, j]
            dx[k + 1, i] = s
        for i in range(nx):
            s = pv[k + 1, i]
            for j in range(nx):
                s += P[k + 1, i, j] * dx[k + 1, j]
            pi[k, i] = -s


@njit(cache=True, fastmath=FAST, error_model="numpy")
def qp_step(Hxx, Hux, Huu, qx, qu, A, B, c, C, D, gv, w, lbx, ubx, lbg, ubg,
            x_cols, u_cols, init_rows, con_rows, gap_rows, kind, idx, sgn, nrows, fixed,
            a_nz, b_nz, sx, su, w_new, lam_g, lam_u, t_io, lam_io, warm, max_iter, tol,
            reg):  # fmt: skip
    """One SQP step: the QP at w (blocks from the CasADi buffer), its solution written to
    w_new = w + d (the fixed controls exactly at their bound), the NLP rows' multipliers to
    lam_g (gaps and constraints; CasADi's sign) and the control bounds' to lam_u (N, nu),
    upper minus lower; t_io, lam_io the QP's slacks and multipliers by row (in: the warm
    start, out: this QP's). The fixed row structure: stage k's rows j < nrows[k] are kind 0
    (constraint row idx of C_k, D_k) or 1 (control idx's bound), sgn +1 for the upper bound,
    -1 for the lower. ``sx``, ``su`` tuples of nx and nu items (`stage_sizes`): a tuple's
    length is part of its type, so numba compiles the solver for each stage size with the
    sizes as constants (unrolled loops, fixed-size workspaces). Returns (status, QP
    iterations, diagonal shift used): status 0 converged, 1 iteration limit, 2 no positive
    definite factorisation."""
    n = A.shape[0]
    nx = len(sx)
    nu = len(su)
    if nx != A.shape[1] or nu != B.shape[2]:
        raise ValueError("qp_step: stage_sizes do not match the blocks' shapes")
    m = kind.shape[1]
    Q0 = np.empty((n + 1, nx, nx))
    S0 = np.zeros((n + 1, nu, nx))
    R0 = np.zeros((n + 1, nu, nu))
    shift = 0.0  # the blocks as they are: shifted only if a Newton system is not definite
    for k in range(n + 1):
        for i in range(nx):
            for j in range(nx):
                Q0[k, i, j] = Hxx[k, i, j]
        if k < n:
            for i in range(nu):
                for j in range(nx):
                    S0[k, i, j] = Hux[k, i, j]
                for j in range(nu):
                    R0[k, i, j] = Huu[k, i, j]
    r0 = np.zeros((n, nu))
    for k in range(n):
        for i in range(nu):
            r0[k, i] = qu[k, i]
            if fixed[k, i]:  # held at its bound: du = lbx - w
                col = u_cols[k, i]
                R0[k, i, i] += FIX_WEIGHT
                r0[k, i] -= FIX_WEIGHT * (lbx[col] - w[col])
    # the rows G z <= h: coefficients gx, gu with their nonzeros listed, right-hand sides h
    gx = np.zeros((n + 1, m, nx))
    gu = np.zeros((n + 1, m, nu))
    ix = np.zeros((n + 1, m, nx), dtype=np.int64)
    iu = np.zeros((n + 1, m, nu), dtype=np.int64)
    cx = np.zeros((n + 1, m), dtype=np.int64)
    cu = np.zeros((n + 1, m), dtype=np.int64)
    h = np.zeros((n + 1, m))
    x = np.zeros((n + 1, nx))
    u = np.zeros((n, nu))
    for i in range(nx):
        x[0, i] = -gv[init_rows[i]]
    t = np.ones((n + 1, m))
    lam = np.zeros((n + 1, m))
    n_act = 0
    na = np.zeros(n + 1, dtype=np.int64)  # the rows kept, compacted: slot -> row
    orig = np.zeros((n + 1, m), dtype=np.int64)
    for k in range(n + 1):
        for jr in range(nrows[k]):
            j = na[k]
            cx[k, j] = 0
            cu[k, j] = 0
            s = sgn[k, jr]
            r = idx[k, jr]
            if kind[k, jr] == 0:
                row = con_rows[k, r]
                if s > 0:
                    h[k, j] = ubg[row] - gv[row]
                else:
                    h[k, j] = gv[row] - lbg[row]
                for i in range(nx):
                    v = C[k, r, i]
                    gx[k, j, i] = 0.0
                    if v != 0.0:
                        gx[k, j, i] = s * v
                        ix[k, j, cx[k, j]] = i
                        cx[k, j] += 1
                if k < n:
                    for i in range(nu):
                        v = D[k, r, i]
                        gu[k, j, i] = 0.0
                        if v != 0.0:
                            gu[k, j, i] = s * v
                            iu[k, j, cu[k, j]] = i
                            cu[k, j] += 1
            else:
                col = u_cols[k, r]
                h[k, j] = ubx[col] - w[col] if s > 0 else w[col] - lbx[col]
                for i in range(nu):
                    gu[k, j, i] = 0.0
                gu[k, j, r] = s
                iu[k, j, 0] = r
                cu[k, j] = 1
            room = h[k, j]
            for a in range(cx[k, j]):
                room -= gx[k, j, ix[k, j, a]] * x[k, ix[k, j, a]]
            if room > DROP:  # cannot bind within a step of the SQP: left out
                continue
            orig[k, j] = jr
            na[k] += 1
            if warm > 0.0:  # from the previous QP's multipliers, pushed off the boundary
                t[k, j] = max(room, warm)
                lam[k, j] = max(lam_io[k, jr], warm)
            else:
                t[k, j] = max(room, 1.0)
                lam[k, j] = 1.0
            n_act += 1
    Qm = np.empty((n + 1, nx, nx))
    Sm = np.empty((n + 1, nu, nx))
    Rm = np.empty((n + 1, nu, nu))
    P = np.empty((n + 1, nx, nx))
    L = np.zeros((n, nu, nu))
    K = np.empty((n, nu, nx))
    pv = np.empty((n + 1, nx))
    kk = np.empty((n, nu))
    pi = np.zeros((n, nx))
    pi_n = np.zeros((n, nx))
    shrink = 1.0  # the linear residuals' factor since the start, prod(1 - alpha)
    qv = np.empty((n + 1, nx))
    rv = np.empty((n, nu))
    rp = np.zeros((n + 1, m))
    rc = np.zeros((n + 1, m))
    wt = np.zeros((n + 1, m))
    ce = np.zeros((n, nx))
    dx = np.zeros((n + 1, nx))
    du = np.zeros((n, nu))
    dt = np.zeros((n + 1, m))
    dl = np.zeros((n + 1, m))
    dta = np.zeros((n + 1, m))
    dla = np.zeros((n + 1, m))
    hz_x = np.empty((n + 1, nx))
    hz_u = np.empty((n, nu))
    status = 1
    it = 0
    for it in range(1, max_iter + 1):
        mu = 0.0
        res = 0.0
        for k in range(n + 1):
            for j in range(na[k]):
                s = t[k, j] - h[k, j]
                for a in range(cx[k, j]):
                    i = ix[k, j, a]
                    s += gx[k, j, i] * x[k, i]
                for a in range(cu[k, j]):
                    i = iu[k, j, a]
                    s += gu[k, j, i] * u[k, i]
                rp[k, j] = s
                res = max(res, abs(s))
                mu += t[k, j] * lam[k, j]
                wt[k, j] = lam[k, j] / t[k, j]
        mu = mu / max(n_act, 1)
        for k in range(n):  # the dynamics' residual
            for i in range(nx):
                s = c[k, i] - x[k + 1, i]
                for j in range(nx):
                    s += A[k, i, j] * x[k, j]
                for j in range(nu):
                    s += B[k, i, j] * u[k, j]
                ce[k, i] = s
                res = max(res, abs(s))
        if mu <= tol and res <= tol and shrink <= 1e-8:
            status = 0
            it -= 1
            break
        # H z + q, and the Newton system's Hessian H + G' W G
        for k in range(n + 1):
            for i in range(nx):
                s = qx[k, i]
                for j in range(nx):
                    s += Q0[k, i, j] * x[k, j]
                    Qm[k, i, j] = Q0[k, i, j]
                if k < n:
                    for j in range(nu):
                        s += S0[k, j, i] * u[k, j]
                hz_x[k, i] = s
            if k < n:
                for i in range(nu):
                    s = r0[k, i]
                    for j in range(nu):
                        s += R0[k, i, j] * u[k, j]
                        Rm[k, i, j] = R0[k, i, j]
                    for j in range(nx):
                        s += S0[k, i, j] * x[k, j]
                        Sm[k, i, j] = S0[k, i, j]
                    hz_u[k, i] = s
            for j in range(na[k]):
                wj = wt[k, j]
                for a_ in range(cx[k, j]):
                    a = ix[k, j, a_]
                    ga = wj * gx[k, j, a]
                    for b_ in range(cx[k, j]):
                        b = ix[k, j, b_]
                        Qm[k, a, b] += ga * gx[k, j, b]
                for a_ in range(cu[k, j]):
                    a = iu[k, j, a_]
                    ga = wj * gu[k, j, a]
                    for b_ in range(cu[k, j]):
                        b = iu[k, j, b_]
                        Rm[k, a, b] += ga * gu[k, j, b]
                    for b_ in range(cx[k, j]):
                        b = ix[k, j, b_]
                        Sm[k, a, b] += ga * gx[k, j, b]
        factored = _factor(Qm, Sm, Rm, A, B, a_nz, b_nz, P, L, K, sx, su)
        while not factored:
            # not positive definite on the dynamics' null space: shift every stage's Hessian
            # (for the rest of this QP) and factor again, up to a limit
            more = reg if shift == 0.0 else 9.0 * shift
            if shift + more > 1e6:
                break
            shift += more
            _shift_diagonal(Q0, Qm, R0, Rm, hz_x, hz_u, x, u, more)
            factored = _factor(Qm, Sm, Rm, A, B, a_nz, b_nz, P, L, K, sx, su)
        if not factored:
            status = 2
            break
        sigma_mu = 0.0
        alpha = 1.0
        for phase in range(2):  # 0: affine predictor, 1: centred corrector
            for k in range(n + 1):
                for i in range(nx):
                    qv[k, i] = hz_x[k, i]
                if k < n:
                    for i in range(nu):
                        rv[k, i] = hz_u[k, i]
                for j in range(na[k]):
                    rcj = t[k, j] * lam[k, j] - sigma_mu
                    if phase == 1:
                        rcj += dta[k, j] * dla[k, j]
                    rc[k, j] = rcj
                    # the LQ's gradient: H z + q + G' (lambda + W r_p - T^-1 r_c)
                    coef = lam[k, j] + wt[k, j] * rp[k, j] - rcj / t[k, j]
                    for a in range(cx[k, j]):
                        i = ix[k, j, a]
                        qv[k, i] += coef * gx[k, j, i]
                    for a in range(cu[k, j]):
                        i = iu[k, j, a]
                        rv[k, i] += coef * gu[k, j, i]
            _solve(P, L, K, A, B, a_nz, b_nz, qv, rv, ce, pv, kk, dx, du, pi_n, sx, su)
            alpha = 1.0
            for k in range(n + 1):
                for j in range(na[k]):
                    gd = 0.0
                    for a in range(cx[k, j]):
                        i = ix[k, j, a]
                        gd += gx[k, j, i] * dx[k, i]
                    for a in range(cu[k, j]):
                        i = iu[k, j, a]
                        gd += gu[k, j, i] * du[k, i]
                    dtj = -rp[k, j] - gd
                    dlj = wt[k, j] * (gd + rp[k, j]) - rc[k, j] / t[k, j]
                    dt[k, j] = dtj
                    dl[k, j] = dlj
                    if dtj < 0.0:
                        alpha = min(alpha, -t[k, j] / dtj)
                    if dlj < 0.0:
                        alpha = min(alpha, -lam[k, j] / dlj)
            if phase == 0:
                mu_aff = 0.0
                for k in range(n + 1):
                    for j in range(na[k]):
                        mu_aff += (t[k, j] + alpha * dt[k, j]) * (lam[k, j] + alpha * dl[k, j])
                        dta[k, j] = dt[k, j]
                        dla[k, j] = dl[k, j]
                mu_aff = mu_aff / max(n_act, 1)
                sigma = (mu_aff / mu) ** 3 if mu > 0.0 else 0.0
                sigma_mu = min(sigma, 1.0) * mu
        alpha = STEP_TO_BOUNDARY * alpha if alpha < 1.0 else 1.0
        for k in range(n + 1):
            for i in range(nx):
                x[k, i] += alpha * dx[k, i]
            if k < n:
                for i in range(nu):
                    u[k, i] += alpha * du[k, i]
            for j in range(na[k]):
                t[k, j] = max(t[k, j] + alpha * dt[k, j], 1e-300)
                lam[k, j] = max(lam[k, j] + alpha * dl[k, j], 1e-300)
        for k in range(n):  # the Newton system's costates are the full step's
            for i in range(nx):
                pi[k, i] += alpha * (pi_n[k, i] - pi[k, i])
        shrink *= 1.0 - alpha
    # the new iterate and the multipliers
    for i in range(w.shape[0]):
        w_new[i] = w[i]
    for k in range(n + 1):
        for i in range(nx):
            w_new[x_cols[k, i]] += x[k, i]
        if k < n:
            for i in range(nu):
                col = u_cols[k, i]
                w_new[col] = lbx[col] if fixed[k, i] else w_new[col] + u[k, i]
                lam_u[k, i] = 0.0
    for i in range(lam_g.shape[0]):
        lam_g[i] = 0.0
    for k in range(n + 1):
        for j in range(m):
            t_io[k, j] = 1.0
            lam_io[k, j] = 0.0
        for j in range(na[k]):
            t_io[k, orig[k, j]] = t[k, j]
            lam_io[k, orig[k, j]] = lam[k, j]
    for k in range(n):
        for i in range(nx):
            lam_g[gap_rows[k, i]] = pi[k, i]
    for k in range(n + 1):
        for j in range(na[k]):
            jr = orig[k, j]
            if kind[k, jr] == 0:
                lam_g[con_rows[k, idx[k, jr]]] += sgn[k, jr] * lam[k, j]
            else:
                lam_u[k, idx[k, jr]] += sgn[k, jr] * lam[k, j]
    return status, it, shift


@njit(cache=True, fastmath=FAST, error_model="numpy")
def kkt_error(gradL, gv, w, lbx, ubx, lbg, ubg, lam_g, lam_u, u_cols, x_cols, fixed, free_g):
    """(primal infeasibility, stationarity, complementarity) of the NLP at (w, lam_g, lam_u),
    max-norms; gradL = grad f + J_g' lam_g at w. The initial state's columns (fixed by rows
    whose multipliers are not tracked) and the fixed controls are left out of stationarity;
    free_g marks the rows that are equalities (no complementarity)."""
    n = u_cols.shape[0]
    nu = u_cols.shape[1]
    nx = x_cols.shape[1]
    pr = 0.0
    for i in range(gv.shape[0]):
        pr = max(pr, lbg[i] - gv[i], gv[i] - ubg[i])
    for i in range(w.shape[0]):
        pr = max(pr, lbx[i] - w[i], w[i] - ubx[i])
    du = 0.0
    co = 0.0
    for k in range(1, n + 1):
        for i in range(nx):
            du = max(du, abs(gradL[x_cols[k, i]]))
    for k in range(n):
        for i in range(nu):
            if fixed[k, i]:
                continue
            col = u_cols[k, i]
            lu = lam_u[k, i]
            du = max(du, abs(gradL[col] + lu))
            if lu > 0.0:
                co = max(co, lu * abs(ubx[col] - w[col]))
            elif lu < 0.0:
                co = max(co, -lu * abs(w[col] - lbx[col]))
    for i in range(gv.shape[0]):
        if free_g[i]:
            continue
        lg = lam_g[i]
        if lg > 0.0:
            co = max(co, lg * abs(ubg[i] - gv[i]))
        elif lg < 0.0:
            co = max(co, -lg * abs(gv[i] - lbg[i]))
    return pr, du, co


@njit(cache=True, fastmath=FAST, error_model="numpy")
def l1_violation(gv, lbg, ubg, free_g):
    """The l1 norm of the constraints' violation (the bounds on w hold along a QP step)."""
    v = 0.0
    for i in range(gv.shape[0]):
        if free_g[i]:
            v += abs(gv[i] - lbg[i])
        else:
            v += max(lbg[i] - gv[i], 0.0) + max(gv[i] - ubg[i], 0.0)
    return v
