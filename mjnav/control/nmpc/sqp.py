"""An SQP for the NMPC's OCP with the exact Hessian of the Lagrangian, its QPs solved by a
Riccati-based interior point method in numba (`mjnav.control.nmpc.riccati`, HPIPM's
algorithm), the acados way.

Each iteration linearises the constraints g at the iterate w and solves the QP

    min_d  1/2 d' H d + grad f' d    s.t.  lbg - g(w) <= J_g d <= ubg - g(w),
                                           lbx - w <= d <= ubx - w,

``H`` the Hessian of ``f + lam' g`` at (w, lam) (the heading's 2 (1 - cos e), the terminal
cost, the dynamics' and the keep-outs' curvature; lam the previous QP's multipliers, at the
first iteration the last solve's, shifted a stage), plus ``REGULARISATION`` on the diagonal.
H need not be positive definite: the QP's interior point only needs its Riccati recursions'
reduced Hessians positive definite (the barrier terms of the active keep-outs make them so)
and shifts the diagonal for the rest of a QP when one is not. A full step is taken when it
cuts the KKT error; otherwise the step is halved (at most ``MAX_BACKTRACK`` times) until the
l1 merit function falls. The new multipliers are the QP's, so the SQP converges quadratically
near the optimum, to a KKT point of the NLP itself. It stops on the NLP's KKT conditions at the new
iterate (``TOL_PR``, ``TOL_DU``, ``TOL_CO``), each QP solved to 1e-3 of the KKT error at its
point (within ``QP_TOL``, ``QP_TOL_LOOSE``); a QP that fails or no convergence within
``sqp_max_iter`` iterations is reported as not converged, and the caller
(`NMPCProblem.solve`) then solves the same problem with fatrop (or ipopt) from the same guess.

The QP data come from one CasADi function of (w, p, lam), called through its buffer
interface. `compiled` generates C code for it and compiles it once with the system compiler
into a cache directory (keyed by the code's hash); without a compiler it stays interpreted
(CasADi's virtual machine), with the same results. The variables are ordered [x0 u0 x1 u1 ...
xN] and the constraints [gap0 con0 gap1 con1 ... conN] (`NMPCProblem` states them so); the
gaps read ``x_{k+1} - F``, negated here to ``dx_{k+1} = A dx_k + B du_k + c``.

Two loops run these iterations, with the same results (to round-off): when the QP data are
compiled, `mjnav.control.nmpc.sqp_loop.solve` runs the whole solve in one numba call, which
calls the generated C function through its entry point (loaded with ctypes; `SQP._c_entry`)
on this solver's own buffers, so a solve pays numba's dispatch once, not per QP, and no
interpreter between the steps; interpreted (no compiler, ``codegen = false``, or a library
that does not load), `SQP._python_loop` calls the function through CasADi's buffer interface
and numba's kernels one by one. The two are kept step for step alike (tests compare them).

The solver keeps the last converged solve's multipliers and QP slacks to start the next
solve from, a stage on (`WARM_SOLVES`): a run's solves depend on the ones before, as a
warm-started MPC's do (the same run gives the same solves).
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

REGULARISATION = 1e-8  # [-] added to the Hessian's diagonal (u_{k-1}'s copies in x_k have none)
CONVEXIFY = 1e-4  # [-] the first diagonal shift tried where a Riccati factorisation fails
QP_TOL = 1e-10  # the QP's complementarity and residual tolerance
QP_MAX_ITER = 40  # interior-point iterations per QP
WARM = 1e-8  # a warm-started QP's slacks and multipliers start at least this far from 0
WARM_SOLVES = True  # start from the last solve's multipliers (a stage on)
ADAPT = 1e-3  # a QP's tolerance: this times the KKT error at its point (0: always QP_TOL)
QP_TOL_LOOSE = 1e-6  # the loosest a QP's tolerance gets
LINE_SEARCH = True  # back-track on the l1 merit when a full step does not cut the KKT error
KKT_ACCEPT = 1.0  # a full step is taken if it cuts the KKT error below this times the last
MAX_BACKTRACK = 6  # step halvings at most
TOL_PR = 1e-6  # NLP constraint violation at convergence
TOL_DU = 1e-5  # NLP stationarity (max-norm of the Lagrangian's gradient) at convergence
TOL_CO = 1e-6  # NLP complementarity at convergence


def cache_dir() -> Path:
    """Where compiled QP-data functions are kept: $MJNAV_CACHE or ~/.cache/mjnav."""
    root = os.environ.get("MJNAV_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "mjnav"
    )
    return Path(root) / "casadi"


def compiled(fn: Any) -> tuple[Any, str, Path | None]:
    """(function, how, library): ``fn`` compiled to a shared library once (cached by the
    generated code's hash) and that library's path, or ``fn`` itself and None when no C
    compiler is found or compiling fails."""
    import casadi as ca

    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        return fn, "interpreted (no C compiler)", None
    with tempfile.TemporaryDirectory() as tmp:
        name = fn.name()
        src = Path(tmp) / f"{name}.c"
        # into the temporary directory (Function.generate writes into the working directory,
        # which parallel workers share and a user's may not be writable)
        gen = ca.CodeGenerator(src.name, {"with_header": False, "mex": False})
        gen.add(fn)
        gen.generate(str(tmp) + os.sep)
        code = src.read_bytes()
        digest = hashlib.sha256(code + ca.__version__.encode()).hexdigest()[:16]
        lib = cache_dir() / f"{name}-{digest}.so"
        if not lib.exists():
            lib.parent.mkdir(parents=True, exist_ok=True)
            part = lib.with_suffix(f".{os.getpid()}.tmp")
            cmd = [cc, "-O2", "-fPIC", "-shared", str(src), "-o", str(part), "-lm"]
            try:
                subprocess.run(cmd, check=True, capture_output=True, timeout=300)
                os.replace(part, lib)  # atomic: parallel workers never load half a file
            except (OSError, subprocess.SubprocessError) as exc:
                part.unlink(missing_ok=True)
                log.warning("compiling %s failed (%s): interpreted", name, exc)
                return fn, f"interpreted (compiling failed: {type(exc).__name__})", None
    return ca.external(name, str(lib)), f"compiled ({lib.name})", lib


class SQP:
    """Called like a CasADi ``nlpsol``: ``solver(x0=, p=, lbx=, ubx=, lbg=, ubg=)`` returns
    ``{"x", "f", "g"}`` and ``stats()`` gives ``success``, ``iter_count``, ``return_status``
    and the QP iterations.

    The Hessian is the exact Hessian of the Lagrangian (see the module's text); it stops on the
    NLP's KKT conditions at the new iterate (no QP spent to see a zero step). It keeps the last
    converged solve's multipliers and QP slacks to start the next solve from (a stage on): the
    solver is stateful, as a warm-started MPC is. ``structure``: `mjnav.control.nmpc.problem.
    OCPStructure`; ``cfg``: `mjnav.config.NMPCConfig` (``sqp_max_iter``, ``codegen``)."""

    def __init__(self, nlp: dict[str, Any], structure: Any, cfg: Any) -> None:
        import casadi as ca

        w, p, g = nlp["x"], nlp["p"], nlp["g"]
        st = structure
        self.cfg, self.n, self.nx, self.nu = cfg, st.n, st.nx, st.nu
        n, nx, nu = st.n, st.nx, st.nu
        ng = g.numel()
        gap_rows, con_rows, i = [], [], 0
        for k in range(n + 1):
            if k < n:
                gap_rows.append(list(range(i, i + nx)))
                i += nx
            rows = list(range(i, i + st.stage_ng[k]))
            i += st.stage_ng[k]
            if k == 0:
                self.init_rows = np.array(rows[:nx])
                rows = rows[nx:]
            con_rows.append(rows)
        self.gap_rows = np.array(gap_rows)
        self.mg = max(len(r) for r in con_rows)
        self.con_rows = np.full((n + 1, self.mg), -1)
        for k, rows in enumerate(con_rows):
            self.con_rows[k, : len(rows)] = rows
        self.free_g = np.asarray(st.equality, dtype=bool)
        self.x_cols = np.array([[k * (nx + nu) + j for j in range(nx)] for k in range(n + 1)])
        self.u_cols = np.array([[k * (nx + nu) + nx + j for j in range(nu)] for k in range(n)])
        lam = ca.SX.sym("lam", ng)
        f = nlp["f"]
        lag = f + ca.dot(lam, g)
        h, grad_f = ca.hessian(lag, w)
        h = h + REGULARISATION * ca.SX.eye(w.numel())
        grad_f = ca.gradient(f, w)
        grad_l = ca.gradient(lag, w)
        sign = np.ones(ng)
        sign[self.gap_rows.ravel()] = -1.0  # x_{k+1} - F  ->  F - x_{k+1}
        g_qp = ca.DM(sign) * g
        jg = ca.jacobian(g_qp, w)
        # the Hessian is block diagonal by stage (each gap is linear in x_{k+1})
        blocks = np.zeros((w.numel(), w.numel()), dtype=bool)
        for k in range(n + 1):
            cols = list(self.x_cols[k]) + (list(self.u_cols[k]) if k < n else [])
            blocks[np.ix_(cols, cols)] = True
        rr, cc = h.sparsity().get_triplet()
        assert all(blocks[a, b] for a, b in zip(rr, cc, strict=True)), "coupled stages"
        parts, self._shapes = [], []

        def put(name: str, blks: list[Any], shape: tuple[int, ...]) -> None:
            for b in blks:  # row-major
                parts.append(ca.vec(ca.densify(b).T))
            self._shapes.append((name, (len(blks), *shape)))

        xc = [list(map(int, r)) for r in self.x_cols]
        uc = [list(map(int, r)) for r in self.u_cols]
        gr = [list(map(int, r)) for r in self.gap_rows]

        def nonzeros(blks: list[Any]) -> np.ndarray:
            seen = set()
            for b in blks:
                r_, c_ = b.sparsity().get_triplet()
                seen.update(zip(r_, c_, strict=True))
            return np.array(sorted(seen), dtype=np.int64).reshape(-1, 2)

        self.a_nz = nonzeros([jg[gr[k], xc[k]] for k in range(n)])
        self.b_nz = nonzeros([jg[gr[k], uc[k]] for k in range(n)])
        put("Hxx", [h[xc[k], xc[k]] for k in range(n + 1)], (nx, nx))
        put("Hux", [h[uc[k], xc[k]] for k in range(n)], (nu, nx))
        put("Huu", [h[uc[k], uc[k]] for k in range(n)], (nu, nu))
        put("qx", [grad_f[xc[k]] for k in range(n + 1)], (nx,))
        put("qu", [grad_f[uc[k]] for k in range(n)], (nu,))
        put("A", [jg[gr[k], xc[k]] for k in range(n)], (nx, nx))
        put("B", [jg[gr[k], uc[k]] for k in range(n)], (nx, nu))
        put("c", [g_qp[gr[k]] for k in range(n)], (nx,))

        def padded(rows: list[int], cols: list[int] | None, width: int) -> Any:
            out = ca.SX.zeros(self.mg, width)
            if rows and cols is not None:
                out[: len(rows), :] = jg[rows, cols]
            return out

        put("C", [padded(con_rows[k], xc[k], nx) for k in range(n + 1)], (self.mg, nx))
        put("D", [padded(con_rows[k], uc[k] if k < n else None, nu) for k in range(n + 1)],
            (self.mg, nu))  # fmt: skip
        put("gv", [g], (ng,))
        put("f", [f], (1,))
        put("gradL", [grad_l], (w.numel(),))
        put("gradf", [grad_f], (w.numel(),))
        data = ca.Function("mjnav_nmpc_sqp_blocks", [w, p, lam], [ca.vertcat(*parts)])
        self.data, self.how, lib = compiled(data) if cfg.codegen else (data, "interpreted", None)
        self._stats: dict[str, Any] = {}
        self._rows_for: tuple[Any, ...] | None = None
        # CasADi's buffer interface: the function reads and writes these arrays in place
        self._w = np.zeros(w.numel())
        self._p = np.zeros(p.numel())
        self._lam = np.zeros(ng)
        self._w_new = np.zeros(w.numel())
        self._lam_new = np.zeros(ng)
        self._lam_u = np.zeros((n, nu))
        self._w0, self._gf0 = np.zeros(w.numel()), np.zeros(w.numel())
        self._lam0, self._gv0 = np.zeros(ng), np.zeros(ng)
        self._out = np.zeros(self.data.size1_out(0))
        self._buf, self._eval = self.data.buffer()
        self._buf.set_arg(0, memoryview(self._w))
        self._buf.set_arg(1, memoryview(self._p))
        self._buf.set_arg(2, memoryview(self._lam))
        self._buf.set_res(0, memoryview(self._out))
        b = self._unpack(self._out)
        self._b = b
        self._qp_args = (b["Hxx"], b["Hux"], b["Huu"], b["qx"], b["qu"], b["A"], b["B"], b["c"],
                         b["C"], b["D"], b["gv"][0])  # fmt: skip
        self._entry = self._c_entry(lib) if lib is not None else None

    def _c_entry(self, lib: Path) -> tuple[int, ...] | None:
        """The addresses `mjnav.control.nmpc.sqp_loop.solve` calls the compiled QP-data
        function with: its C entry point, the arg and res pointer arrays (to this SQP's w, p,
        lam and the flat block vector, which live as long as it does) and the int and real
        work arrays, sized by the library's ``_work``; None if the library does not load."""
        name = self.data.name()
        try:
            so = ctypes.CDLL(str(lib))
            entry = getattr(so, name)
            work = getattr(so, f"{name}_work")
        except (OSError, AttributeError) as exc:
            log.warning("loading %s failed (%s): the SQP's Python loop", lib.name, exc)
            return None
        sizes = [ctypes.c_longlong(0) for _ in range(4)]  # casadi_int: long long
        work.restype = ctypes.c_int
        if work(*(ctypes.byref(v) for v in sizes)) != 0:
            return None
        n_arg, n_res, n_iw, n_w = (max(int(v.value), 1) for v in sizes)
        self._so = so  # kept loaded
        self._c_arg = np.zeros(n_arg, dtype=np.uint64)
        self._c_arg[:3] = [a.ctypes.data for a in (self._w, self._p, self._lam)]
        self._c_res = np.zeros(n_res, dtype=np.uint64)
        self._c_res[0] = self._out.ctypes.data
        self._c_iw = np.zeros(n_iw, dtype=np.int64)
        self._c_w = np.zeros(n_w)
        fn = ctypes.cast(entry, ctypes.c_void_p).value
        return tuple(int(a) for a in (fn, self._c_arg.ctypes.data, self._c_res.ctypes.data,
                                      self._c_iw.ctypes.data, self._c_w.ctypes.data))  # fmt: skip

    def stats(self) -> dict[str, Any]:
        return self._stats

    def reset(self) -> None:
        """Forget the last solve: the next one starts from zero multipliers (cold), as the
        first solve of a new solver does."""
        self._have_last = False
        self._stats = {}

    def _unpack(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        out, i = {}, 0
        for name, shape in self._shapes:
            size = int(np.prod(shape))
            out[name] = flat[i : i + size].reshape(shape)
            i += size
        return out

    def _rows(self, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> None:
        """The QP's one-sided rows per stage (fixed while the bounds are): kind 0 a constraint
        row (its index in C_k), kind 1 a control bound; sign +1 upper, -1 lower."""
        from mjnav.control.nmpc.riccati import stage_sizes

        n, nu = self.n, self.nu
        rows: list[list[tuple[int, int, int]]] = []
        fixed = np.zeros((n, nu), dtype=bool)
        for k in range(n + 1):
            rk = []
            for r, row in enumerate(self.con_rows[k]):
                if row < 0:
                    continue
                if ubg[row] < np.inf:
                    rk.append((0, r, 1))
                if lbg[row] > -np.inf:
                    rk.append((0, r, -1))
            if k < n:
                for i, col in enumerate(self.u_cols[k]):
                    if ubx[col] - lbx[col] <= 1e-14:
                        fixed[k, i] = True
                        continue
                    if ubx[col] < np.inf:
                        rk.append((1, i, 1))
                    if lbx[col] > -np.inf:
                        rk.append((1, i, -1))
            rows.append(rk)
        m = max(len(r) for r in rows)
        kind = np.zeros((n + 1, m), dtype=np.int64)
        idx = np.zeros((n + 1, m), dtype=np.int64)
        sgn = np.zeros((n + 1, m))
        nrows = np.array([len(r) for r in rows], dtype=np.int64)
        for k, rk in enumerate(rows):
            for j, (a, b, s) in enumerate(rk):
                kind[k, j], idx[k, j], sgn[k, j] = a, b, s
        self._bounds = tuple(np.array(a, dtype=float) for a in (lbx, ubx, lbg, ubg))
        self._structure = (self.x_cols, self.u_cols, self.init_rows, self.con_rows,
                           self.gap_rows, kind, idx, sgn, nrows, fixed,
                           self.a_nz, self.b_nz,
                           *stage_sizes(self.nx, self.nu))  # fmt: skip
        self._fixed = fixed
        self._t_qp = np.zeros((n + 1, m))
        self._lam_qp = np.zeros((n + 1, m))
        self._have_last = False
        # the one-stage shift of the last solve's multipliers: NLP rows (gaps k+1 -> k, the
        # constraints of stages 2..N-1 -> 1..N-2; stage 0, N-1 and N keep theirs)
        shift = np.arange(self._lam.size)
        for k in range(n - 1):
            shift[self.gap_rows[k]] = self.gap_rows[k + 1]
        for k in range(1, n - 1):
            ok = (self.con_rows[k] >= 0) & (self.con_rows[k + 1] >= 0)
            shift[self.con_rows[k][ok]] = self.con_rows[k + 1][ok]
        self._shift_g = shift
        self._shift_qp = np.array([0, *range(2, n), n - 1, n])
        assert all(np.array_equal(kind[k], kind[k + 1]) and np.array_equal(sgn[k], sgn[k + 1])
                   for k in range(1, n - 1))  # fmt: skip

    def __call__(self, *, x0: Any, p: Any, lbx: Any, ubx: Any, lbg: Any, ubg: Any) -> dict:
        rows_for = self._rows_for
        if (rows_for is None or rows_for[0] is not lbx or rows_for[1] is not ubx
                or rows_for[2] is not lbg or rows_for[3] is not ubg):  # fmt: skip
            self._rows(np.asarray(lbx, float), np.asarray(ubx, float),
                       np.asarray(lbg, float), np.asarray(ubg, float))  # fmt: skip
            self._rows_for = (lbx, ubx, lbg, ubg)
            b = self._b
            self._kkt_args = (b["gradL"][0], b["gv"][0], self._w, *self._bounds, self._lam,
                              self._lam_u, self.u_cols, self.x_cols, self._fixed,
                              self.free_g)  # fmt: skip
            self._qp_all = (
                *self._qp_args,
                self._w,
                *self._bounds,
                *self._structure,
                self._w_new,
                self._lam_new,
                self._lam_u,
                self._t_qp,
                self._lam_qp,
            )
            blocks = (*self._qp_args, b["f"], b["gradL"][0], b["gradf"][0])
            self._loop_args = (
                self._entry,
                self._w,
                self._p,
                self._lam,
                blocks,
                *self._bounds,
                self._structure,
                self.free_g,
                self._w_new,
                self._lam_new,
                self._lam_u,
                self._t_qp,
                self._lam_qp,
                self._w0,
                self._lam0,
                self._gv0,
                self._gf0,
                self._shift_g,
                self._shift_qp,
            )
        x0 = np.asarray(x0, dtype=float).ravel()
        p = np.asarray(p, dtype=float).ravel()
        if self._entry is not None:  # the whole loop in numba, calling the compiled C code
            from mjnav.control.nmpc.sqp_loop import STATUS, solve

            warm_start = WARM_SOLVES and self._have_last
            opts = (WARM, ADAPT, QP_TOL, QP_TOL_LOOSE, QP_MAX_ITER, CONVEXIFY, LINE_SEARCH,
                    KKT_ACCEPT, MAX_BACKTRACK, TOL_PR, TOL_DU, TOL_CO)  # fmt: skip
            code, it, qp_iters, shift, backtracks = solve(x0, p, warm_start, *self._loop_args,
                                                          self.cfg.sqp_max_iter, opts)  # fmt: skip
            status = STATUS[code]
        else:
            status, it, qp_iters, shift, backtracks = self._python_loop(x0, p, lbg, ubg)
        self._have_last = status == "converged"
        self._stats = {
            "success": status == "converged",
            "iter_count": it,
            "return_status": status,
            "qp_iterations": qp_iters,
            "hessian_shift": shift,
            "backtracks": backtracks,
        }
        b = self._b
        return {"x": self._w.copy(), "f": float(b["f"][0, 0]), "g": b["gv"][0].copy()}

    def _python_loop(self, x0: np.ndarray, p: np.ndarray, lbg: Any, ubg: Any) -> tuple:
        """The SQP's iterations around the QP-data function called through CasADi (the
        interpreted path; `mjnav.control.nmpc.sqp_loop.solve` mirrors it step for step):
        (status, iterations, QP iterations, largest diagonal shift, back-tracking steps)."""
        from mjnav.control.nmpc.riccati import kkt_error, l1_violation, qp_step

        w, lam = self._w, self._lam
        np.copyto(w, x0)
        np.copyto(self._p, p)
        warm0 = 0.0
        if WARM_SOLVES and self._have_last:  # the last solve's multipliers, a stage on
            np.take(self._lam_new, self._shift_g, out=lam)
            self._t_qp[:] = self._t_qp[self._shift_qp]
            self._lam_qp[:] = self._lam_qp[self._shift_qp]
            warm0 = WARM
        else:
            lam[:] = 0.0
        self._eval()
        status, qp_iters, it, shift = "max_iter", 0, 0, 0.0
        rho, backtracks = 0.0, 0
        b = self._b
        f_now, gv_now, gradf_now = b["f"], b["gv"][0], b["gradf"][0]
        w0, lam0, gv0, gf0 = self._w0, self._lam0, self._gv0, self._gf0
        qp_all, kkt_args = self._qp_all, self._kkt_args
        kkt = max(kkt_error(*kkt_args)) if ADAPT > 0.0 else 1.0
        for it in range(1, self.cfg.sqp_max_iter + 1):
            # an inexact QP far from the solution, an exact one near it
            qp_tol = min(max(ADAPT * kkt, QP_TOL), QP_TOL_LOOSE)
            qst, qit, sh = qp_step(*qp_all, WARM if it > 1 else warm0, QP_MAX_ITER, qp_tol,
                                   CONVEXIFY)  # fmt: skip
            qp_iters += qit
            shift = max(shift, sh)
            if qst != 0:
                status = "qp_failed" if qst == 2 else "qp_max_iter"
                break
            if LINE_SEARCH:  # what the l1 merit at w needs, kept for a back-tracking
                f0 = float(f_now[0, 0])
                np.copyto(w0, w)
                np.copyto(lam0, lam)
                np.copyto(gv0, gv_now)
                np.copyto(gf0, gradf_now)
            np.copyto(w, self._w_new)
            np.copyto(lam, self._lam_new)
            self._eval()
            pr, du, co = kkt_error(*kkt_args)
            if pr <= TOL_PR and du <= TOL_DU and co <= TOL_CO:
                status = "converged"
                break
            if LINE_SEARCH and max(pr, du, co) > KKT_ACCEPT * kkt:
                # the full step did not cut the KKT error: back-track on the l1 merit
                d = self._w_new - w0
                v0 = l1_violation(gv0, lbg, ubg, self.free_g)
                rho = max(rho, 1.1 * float(np.max(np.abs(self._lam_new), initial=0.0)))
                phi0 = f0 + rho * v0
                dphi = float(gf0 @ d) - rho * v0
                alpha = 1.0
                for _ in range(MAX_BACKTRACK):
                    phi = float(f_now[0, 0]) + rho * l1_violation(gv_now, lbg, ubg,
                                                                  self.free_g)  # fmt: skip
                    if phi <= phi0 + 1e-4 * alpha * min(dphi, 0.0):
                        break
                    alpha *= 0.5
                    np.multiply(d, alpha, out=w)
                    w += w0
                    np.subtract(self._lam_new, lam0, out=lam)
                    lam *= alpha
                    lam += lam0
                    self._eval()
                    backtracks += 1
                pr, du, co = kkt_error(*kkt_args)
                if pr <= TOL_PR and du <= TOL_DU and co <= TOL_CO:
                    status = "converged"
                    break
            kkt = max(pr, du, co)
        return status, it, qp_iters, shift, backtracks
