"""The SQP's iterations in one numba call: `solve` runs what `mjnav.control.nmpc.sqp.SQP`'s
Python loop runs (the warm start's stage shift, the QP data's evaluations, the QPs of
`mjnav.control.nmpc.riccati`, the KKT test and the l1-merit back-tracking), step for step in
the same order with the same arithmetic, so a solve gives the same iterates (on the recorded
problems bit for bit; the merit's directional derivative is a plain loop here, a BLAS dot
product there, so they may differ in round-off).

The QP data are evaluated by calling the C function that CasADi generated and `compiled`
built into a shared library, through its C entry point

    int name(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)

(casadi_real double, casadi_int int64): `_call` is a numba intrinsic that casts the entry
point's address (from ctypes) to that function type and calls it. ``arg`` and ``res`` are
arrays of pointers to the SQP's own buffers (w, p, lam in; the flat block vector out), set up
once by the SQP, so an evaluation is one indirect call, with no Python, no boxing and no
allocation. The addresses are arguments, not constants, so numba's cache holds the kernel.

Why one call: the Python loop spends about 100 us a solve in the interpreter and about 35 us
a QP in numba's dispatch (type checks, unboxing 37 arguments, the result tuple); here that is
paid once a solve. Without a C compiler (or ``codegen = false``) there is no entry point and
the SQP runs its Python loop around CasADi's virtual machine instead (same results).

numba's disk cache of `solve` is keyed by this file alone, and the QP kernels of
`mjnav.control.nmpc.riccati` are compiled into it: after changing riccati.py, clear the cache
(``find mjnav -name "*.nb[ic]" -delete``), or the cached `solve` keeps running the old QP while
the Python loop runs the new one (the tests that compare the two loops then fail).
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from mjnav.control.nmpc.riccati import kkt_error, l1_violation, qp_step

# the statuses `solve` returns, by code (the SQP's stats name them)
STATUS = ("converged", "max_iter", "qp_failed", "qp_max_iter")


@intrinsic
def _call(typingctx, fn, arg, res, iw, w):
    """``fn(arg, res, iw, w, 0)`` for a CasADi-generated C function at address ``fn``; every
    argument an address (int64); returns the function's int (0: success)."""
    sig = types.int32(types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.IntType(32), [ptr, ptr, ptr, ptr, ir.IntType(32)])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        ptrs = [builder.inttoptr(a, ptr) for a in args[1:]]
        return builder.call(f, [*ptrs, ir.Constant(ir.IntType(32), 0)])

    return sig, codegen


@njit(cache=True)
def _larger(a, b):
    """Python's ``max(a, b)``: a unless b > a."""
    return b if b > a else a


@njit(cache=True)
def _smaller(a, b):
    """Python's ``min(a, b)``: a unless b < a."""
    return b if b < a else a


@njit(cache=True)
def solve(x0, p, warm_start, ev, w, p_buf, lam, blocks, lbx, ubx, lbg, ubg, structure, free_g,
          w_new, lam_new, lam_u, t_qp, lam_qp, w0, lam0, gv0, gf0, shift_g, shift_qp, max_iter,
          opts):  # fmt: skip
    """One SQP solve from x0 with parameters p; returns (status code (`STATUS`), SQP
    iterations, QP iterations, largest diagonal shift, back-tracking steps).

    ``ev`` the evaluation's addresses (function, arg, res, iw, w; see the module's text), which
    read w, p_buf and lam and write ``blocks``: the tuple (Hxx, Hux, Huu, qx, qu, A, B, c, C, D,
    gv, f, gradL, gradf) of views into the result buffer. ``structure`` the QP's fixed row
    structure (`SQP._rows`); the rest the SQP's buffers, written in place as its Python loop
    writes them. ``warm_start``: start from the last solve's multipliers, a stage on
    (lam_new, t_qp, lam_qp shifted by shift_g, shift_qp). ``opts``: (WARM, ADAPT, QP_TOL,
    QP_TOL_LOOSE, QP_MAX_ITER, CONVEXIFY, LINE_SEARCH, KKT_ACCEPT, MAX_BACKTRACK, TOL_PR,
    TOL_DU, TOL_CO) of `mjnav.control.nmpc.sqp`."""
    (warm, adapt, qp_tol_min, qp_tol_max, qp_max_iter, reg, line_search, kkt_accept,
     max_backtrack, tol_pr, tol_du, tol_co) = opts  # fmt: skip
    Hxx, Hux, Huu, qx, qu, A, B, c, C, D, gv, f, gradL, gradf = blocks
    (x_cols, u_cols, init_rows, con_rows, gap_rows, kind, idx, sgn, nrows, fixed, a_nz,
     b_nz, sx, su) = structure  # fmt: skip
    fn, arg, res, iw, wk = ev
    kkt_args = (gradL, gv, w, lbx, ubx, lbg, ubg, lam, lam_u, u_cols, x_cols, fixed, free_g)
    w[:] = x0
    p_buf[:] = p
    warm0 = 0.0
    if warm_start:  # the last solve's multipliers, a stage on
        for i in range(lam.shape[0]):
            lam[i] = lam_new[shift_g[i]]
        t_old = t_qp.copy()
        l_old = lam_qp.copy()
        for k in range(t_qp.shape[0]):
            t_qp[k, :] = t_old[shift_qp[k]]
            lam_qp[k, :] = l_old[shift_qp[k]]
        warm0 = warm
    else:
        lam[:] = 0.0
    _call(fn, arg, res, iw, wk)
    status, qp_iters, it, shift = 1, 0, 0, 0.0
    rho, backtracks = 0.0, 0
    kkt = 1.0
    if adapt > 0.0:
        pr, du, co = kkt_error(*kkt_args)
        kkt = _larger(_larger(pr, du), co)
    f0 = 0.0
    for it in range(1, max_iter + 1):
        # an inexact QP far from the solution, an exact one near it
        qp_tol = _smaller(_larger(adapt * kkt, qp_tol_min), qp_tol_max)
        qp_warm = warm if it > 1 else warm0
        qst, qit, sh = qp_step(Hxx, Hux, Huu, qx, qu, A, B, c, C, D, gv, w, lbx, ubx, lbg, ubg,
                               x_cols, u_cols, init_rows, con_rows, gap_rows, kind, idx, sgn,
                               nrows, fixed, a_nz, b_nz, sx, su, w_new, lam_new, lam_u, t_qp,
                               lam_qp, qp_warm, qp_max_iter, qp_tol, reg)  # fmt: skip
        qp_iters += qit
        shift = _larger(shift, sh)
        if qst != 0:
            status = 2 if qst == 2 else 3
            break
        if line_search:  # what the l1 merit at w needs, kept for a back-tracking
            f0 = f[0, 0]
            w0[:] = w
            lam0[:] = lam
            gv0[:] = gv
            gf0[:] = gradf
        w[:] = w_new
        lam[:] = lam_new
        _call(fn, arg, res, iw, wk)
        pr, du, co = kkt_error(*kkt_args)
        if pr <= tol_pr and du <= tol_du and co <= tol_co:
            status = 0
            break
        if line_search and _larger(_larger(pr, du), co) > kkt_accept * kkt:
            # the full step did not cut the KKT error: back-track on the l1 merit
            v0 = l1_violation(gv0, lbg, ubg, free_g)
            big = 0.0  # np.max(np.abs(lam_new), initial=0.0)
            for i in range(lam_new.shape[0]):
                a = abs(lam_new[i])
                if big == big and not a <= big:  # nan stays
                    big = a
            rho = _larger(rho, 1.1 * big)
            phi0 = f0 + rho * v0
            slope = 0.0
            for i in range(w.shape[0]):
                slope += gf0[i] * (w_new[i] - w0[i])
            dphi = slope - rho * v0
            alpha = 1.0
            for _ in range(int(max_backtrack)):
                phi = f[0, 0] + rho * l1_violation(gv, lbg, ubg, free_g)
                if phi <= phi0 + 1e-4 * alpha * _smaller(dphi, 0.0):
                    break
                alpha *= 0.5
                for i in range(w.shape[0]):
                    w[i] = (w_new[i] - w0[i]) * alpha + w0[i]
                for i in range(lam.shape[0]):
                    lam[i] = (lam_new[i] - lam0[i]) * alpha + lam0[i]
                _call(fn, arg, res, iw, wk)
                backtracks += 1
            pr, du, co = kkt_error(*kkt_args)
            if pr <= tol_pr and du <= tol_du and co <= tol_co:
                status = 0
                break
        kkt = _larger(_larger(pr, du), co)
    return status, it, qp_iters, shift, backtracks
