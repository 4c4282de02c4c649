"""The tube NMPC's optimal control problem (eqs. 20-25), stated once in CasADi (`NMPCProblem`)
and re-solved every control step with new parameters: by default (``solver = "auto"``, that
is ``"sqp"``) by mjnav's SQP, `mjnav.control.nmpc.sqp`, with fatrop's ``nlpsol`` for the steps
it does not finish; with ``solver = "fatrop"`` or ``"ipopt"`` by that ``nlpsol`` alone.

Model (eq. 52 plus the estimate, eq. 26): with ``A(theta) = [[cos, 0], [sin, 0], [0, 1]]``,

    x_{k+1} = x_k + dt * (A(theta_k) (u_k + w_hat_vel) + w_hat_state)

``w_hat_vel`` [m/s, rad/s] or ``w_hat_state`` [m/s, m/s, rad/s] is the learner's estimate
(whichever space it learns in; the other is zero). The state is augmented with the previous
input so that the acceleration bounds are stage-wise (fatrop's structure needs every
constraint to touch one stage only). Each stage's controls carry two slacks: s, of the safety
margin towards the static world (`mjnav.control.nmpc.tracker` says how its half-planes are
made), and s_o, of the margin towards the obstacle circles; J_min, the reported optimum, is
eq. 22's cost without the slacks' price.

Obstacle circles (cx, cy, R = radius + robot radius + obstacle_margin, velocity vx, vy) are
extrapolated along their velocity to each stage k, and kept out twice: hard, ``|p_k - c_k| >=
R``; soft, ``|p_k - c_k| >= R + (soft - hard) + g_k - s_o``, where ``g_k = min(rho |v| k dt,
GROWTH_MAX)`` grows the keep-out with the prediction's age (``rho`` =
``obstacle_speed_uncertainty``: the obstacle may be that fraction faster, slower or turned
than measured). A robot passing in front of a mover thus keeps more room the later it passes;
giving it up costs margin_weight, as the static margin does.

Cost (eq. 22), Q:R = 25:15:1 on position error : linear-velocity deviation : angular-velocity
deviation (section 5.2):

    J = sum_{k<N} [ q_pos |p_k - z_k|^2 + q_head 2 (1 - cos(theta_k - theta_ref_k))
                    + (u_k + w_hat_vel - v_ref_k)' diag(r_v, r_w) (u_k + w_hat_vel - v_ref_k) ]
        + (d/alpha) e_N' Q_f e_N

R weighs the effective body velocity (command plus the learned velocity bias) against the
plan's command, so that x = z, u + w_hat = v gives J = 0 as the paper requires of eq. 22.

The heading error enters as ``2 (1 - cos e)`` (= e^2 near 0, and wrap-free); ``q_head`` is ours
(the paper names no heading weight). ``e_N = [along, lateral, sin(theta_N - theta_f)]`` is the
terminal error in the frame of the terminal reference ``z_f``.

Terminal cost and eq. 25. Eq. 25 asks that the terminal cost be a control Lyapunov function on
its level set: ``J_f(f(x, u)) - J_f(x) <= -l(x, u)`` for some u (the paper's right-hand side
``J'_f(f(x, u))`` is a misprint for ``J'_f(x)``). We linearise the error dynamics about a straight
reference at ``design_speed`` v_r (``e+ = A e + B (u - v_ref)``, ``A = [[1,0,0],[0,1,v_r dt],
[0,0,1]]``, ``B = [[dt,0],[0,0],[0,dt]]``), solve the discrete Riccati equation with the stage
weights ``Q_e = diag(q_pos, q_pos, q_head)``, ``R = diag(r_v, r_w)``, and take its solution P, the
LQ cost-to-go: with ``u = v_ref + K e`` it satisfies ``P = Q_e + K'RK + (A+BK)'P(A+BK)``, i.e.
eq. 25 with equality on the linearisation. We set ``alpha = 1`` and ``(d/alpha) Q_f = c P``
(``terminal_scale`` c >= 1: scaling a CLF up keeps the decrease), so the terminal set
``{J'_f <= alpha}`` is the tube ``{J_f <= d}``. `tests/test_nmpc.py` checks the decrease on the
nonlinear model.

On the linearisation c = 1 suffices; on the nonlinear model (sin/cos of the heading error)
sampling the terminal set needs c >= 1.28 (tube_radius 0.1 m, default weights): the default
c = 1.5 keeps eq. 25 with margin.

Tube (eq. 24): ``S_d = {x : J_min(x) <= d}``, J_min the optimal cost of each step. The level d
is ``e_r' P e_r`` for a lateral offset ``e_r = [0, tube_radius, 0]``: the J_min of a state
displaced laterally by ``tube_radius`` from a straight reference at ``design_speed`` (exactly,
for the linearised unconstrained problem), so "in the tube" reads as "no worse than a
tube_radius offset". Steps with J_min > d count as tube exits (``tube_exits``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from mjnav.config import NMPCConfig, RobotConfig
from mjnav.control.kernels import all_finite, pack_guess, slack_sums, violation
from mjnav.errors import interrupt_mark, raise_if_interrupted_since, watch_interrupts

NX = 5  # [x, y, theta, v_prev, omega_prev]
NU = 2  # [v, omega]
NW = NU + 2  # a stage's controls: [v, omega, s, s_o], the slacks of the two margins
N_DIST = 5  # [w_v, w_omega, w_x, w_y, w_theta]
FAR = 100.0  # [m] where unused obstacle slots are put, relative to the robot
OBS_ROW = 5  # obstacle parameter row: cx, cy, keep-out radius, vx, vy
PLANE_ROW = 3  # a stage's static-world half-plane: nx, ny, c
SLACK_LINEAR = 0.01  # [m] the margin's price is margin_weight (s^2 + SLACK_LINEAR s)
GROWTH_MAX = 0.2  # [m] the most the soft keep-out of a moving obstacle grows over the horizon
REACH_SLACK = 0.1  # [m] beyond the farthest an obstacle's keep-out can reach (`within_reach`)


def _vec(a: np.ndarray, size: int) -> np.ndarray:
    """A float64 vector whose first ``size`` entries are those of ``a`` (``a`` itself when it
    is one)."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1 and a.size >= size:
        return a
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)[:size])


def _rows(a: np.ndarray, rows: int, cols: int) -> np.ndarray | None:
    """A float64 array whose leading (rows, cols) block is that of ``a`` (``a`` itself when it
    is one), None when ``a`` has fewer."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 2:
        return a if a.shape[0] >= rows and a.shape[1] >= cols else None
    out = np.ascontiguousarray(np.asarray(a, dtype=np.float64)[:rows, :cols])
    return out if out.shape == (rows, cols) else None


def violation_reference(lbg, g, ubg, lbx, w, ubx) -> float:
    """The largest violation of ``lbg <= g <= ubg`` and of ``lbx <= w <= ubx`` in NumPy (what
    `mjnav.control.kernels.violation` computes for `NMPCProblem.solve`)."""
    return max(
        float(np.max(np.maximum(lbg - g, 0.0), initial=0.0)),
        float(np.max(np.maximum(g - ubg, 0.0), initial=0.0)),
        float(np.max(np.maximum(lbx - w, 0.0), initial=0.0)),
        float(np.max(np.maximum(w - ubx, 0.0), initial=0.0)),
    )


class SolveStatus(StrEnum):
    """mjnav's verdict on a solve (the solvers' own return statuses differ)."""

    SOLVED = "solved"  # converged, constraints within violation_tol: applied
    VIOLATION = "violation"  # converged, but a constraint is violated by more: not applied
    NOT_CONVERGED = "not_converged"  # the solver reports failure (iterations, infeasible)
    ERROR = "error"  # the solver raised


def interior_point() -> str:
    """fatrop when this CasADi build has it, else ipopt: the NLP solver that takes over a step
    the SQP does not finish."""
    import casadi as ca

    return "fatrop" if ca.has_nlpsol("fatrop") else "ipopt"


def resolve_solver(name: str) -> str:
    """``auto`` -> ``sqp`` (mjnav's own, numba's QPs; a step it does not finish goes to
    `interior_point`); ``fatrop`` and ``ipopt`` through CasADi's nlpsol when it has them."""
    import casadi as ca

    if name in ("auto", "sqp"):
        return "sqp"
    if not ca.has_nlpsol(name):
        raise ValueError(f"tracker.nmpc.solver = {name!r}: this CasADi build has no {name}")
    return name


def terminal_matrix(
    cfg: NMPCConfig, dt: float, iters: int = 10000
) -> tuple[np.ndarray, np.ndarray]:
    """(P, K): the discrete Riccati solution of the linearised error dynamics (eq. 25).

    Error ``e = [along, lateral, heading]`` about a straight reference at ``design_speed``;
    ``u - v_ref = K e`` is the LQ policy and ``e' P e`` its cost-to-go.
    """
    a = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, cfg.design_speed * dt], [0.0, 0.0, 1.0]])
    b = np.array([[dt, 0.0], [0.0, 0.0], [0.0, dt]])
    q = np.diag([cfg.q_position, cfg.q_position, cfg.q_heading])
    r = np.diag([cfg.r_linear, cfg.r_angular])
    p = q.copy()
    for _ in range(iters):
        k = -np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p_next = q + a.T @ p @ a + a.T @ p @ b @ k
        if np.max(np.abs(p_next - p)) <= 1e-12 * max(1.0, np.max(np.abs(p))):
            p = p_next
            break
        p = p_next
    k = -np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    return 0.5 * (p + p.T), k


@dataclass(frozen=True)
class Solution:
    """One solve: ``ok`` = solver success and violation within tolerance; ``status`` is the
    solver's own return status (fatrop: an integer, ipopt: a word), ``verdict`` mjnav's."""

    ok: bool
    success: bool
    status: str
    cost: float  # J_min of eq. 24: eq. 22's cost, the margin's price left out (nan: raised)
    violation: float  # largest violation of g and of the bounds
    iterations: int
    solve_ms: float  # wall time of the solver call
    states: np.ndarray  # (N+1, 3)
    inputs: np.ndarray  # (N, 2)
    error: str = ""
    slack: np.ndarray | None = None  # [m] (N,) static margin given up per stage
    obstacle_slack: np.ndarray | None = None  # [m] (N,) obstacle margin given up per stage

    @property
    def verdict(self) -> SolveStatus:
        if self.error:
            return SolveStatus.ERROR
        if not self.success:
            return SolveStatus.NOT_CONVERGED
        return SolveStatus.SOLVED if self.ok else SolveStatus.VIOLATION


@dataclass
class _Layout:
    """Indices of the stage-wise decision vector [x0, u0, x1, u1, ..., x_N]."""

    n: int
    x_idx: list[slice] = field(default_factory=list)
    u_idx: list[slice] = field(default_factory=list)

    def __post_init__(self) -> None:
        i = 0
        for k in range(self.n + 1):
            self.x_idx.append(slice(i, i + NX))
            i += NX
            if k < self.n:
                self.u_idx.append(slice(i, i + NW))
                i += NW
        self.size = i


class _Variant:
    """One compiled ``nlpsol``: the OCP with the first ``m`` obstacle slots stated (the slots
    beyond ``m`` are in the parameters but constrain nothing), called through CasADi's buffer
    interface so that a solve copies two arrays in and reads three out (no DM conversions)."""

    def __init__(self, m: int, solver: Any, lbg: np.ndarray, ubg: np.ndarray, size: int,
                 n_p: int, lbx: np.ndarray, ubx: np.ndarray) -> None:  # fmt: skip
        self.m, self.solver, self.lbg, self.ubg = m, solver, lbg, ubg
        self.x0, self.p = np.zeros(size), np.zeros(n_p)
        self.x, self.f, self.g = np.zeros(size), np.zeros(1), np.zeros(lbg.size)
        # the buffer keeps pointers: every array it reads or writes lives as long as it does
        self._in = [self.x0, self.p, lbx, ubx, lbg, ubg, np.zeros(size), np.zeros(lbg.size)]
        self._buffer, self._trigger = solver.buffer()
        for i, a in enumerate(self._in):
            self._buffer.set_arg(i, memoryview(a))
        for i, a in enumerate((self.x, self.f, self.g)):  # x, f, g; the multipliers unread
            self._buffer.set_res(i, memoryview(a))

    def __call__(self, p: np.ndarray, guess: np.ndarray) -> None:
        np.copyto(self.x0, guess)
        np.copyto(self.p, p)
        self._trigger()

    def stats(self) -> dict[str, Any]:
        """The last call's statistics (the buffer's own memory, not the Function's first)."""
        return self._buffer.stats()


@dataclass(frozen=True)
class OCPStructure:
    """The NLP's stage layout, for the SQP's QPs: horizon, state and control sizes, each
    stage's constraints after its dynamics gap (N + 1 entries), which rows of g are equalities."""

    n: int
    nx: int
    nu: int
    stage_ng: list[int]
    equality: np.ndarray


class _SQPVariant:
    """``solver = "sqp"``: the SQP (`mjnav.control.nmpc.sqp.SQP`) for the first ``m`` obstacle
    slots, and for a step it does not finish (no convergence within ``sqp_max_iter``, a QP it
    cannot solve) the interior-point solver of the same OCP from the same guess; the step's
    status then names both ("sqp max_iter; fatrop ..."), so a record says who solved it."""

    def __init__(self, m: int, sqp: Any, fallback: _Variant, fallback_name: str,
                 lbx: np.ndarray, ubx: np.ndarray) -> None:  # fmt: skip
        self.m, self.sqp, self.fallback, self.fallback_name = m, sqp, fallback, fallback_name
        self.lbg, self.ubg, self.lbx, self.ubx = fallback.lbg, fallback.ubg, lbx, ubx
        self.x, self.f, self.g = np.zeros_like(fallback.x), np.zeros(1), np.zeros_like(fallback.g)
        self._stats: dict[str, Any] = {}
        self.handed_over = 0  # steps the fallback solved

    def __call__(self, p: np.ndarray, guess: np.ndarray) -> None:
        try:
            out = self.sqp(x0=guess, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
            st = self.sqp.stats()
        except (ArithmeticError, ValueError, RuntimeError) as exc:  # numba's and CasADi's
            self.sqp.reset()
            out, st = {}, {"success": False, "return_status": f"error ({type(exc).__name__})"}
        if st.get("success", False):
            np.copyto(self.x, out["x"])
            self.f[0] = out["f"]
            np.copyto(self.g, out["g"])
            self._stats = {**st, "return_status": f"sqp {st['return_status']}"}
            return
        self.handed_over += 1
        self.fallback(p, guess)
        fst = self.fallback.stats()
        np.copyto(self.x, self.fallback.x)
        self.f[0] = self.fallback.f[0]
        np.copyto(self.g, self.fallback.g)
        self._stats = {
            **fst,
            "return_status": f"sqp {st.get('return_status', '')}; {self.fallback_name} "
            f"{fst.get('return_status', '')}",
            "iter_count": int(st.get("iter_count", 0)) + int(fst.get("iter_count", 0)),
        }

    def stats(self) -> dict[str, Any]:
        return self._stats


class NMPCProblem:
    """The OCP of eqs. 22-23, built once; `solve` takes the parameters of one step.

    With ``obstacle_rows = "within_reach"`` two solvers are built, one with every obstacle slot
    stated and one with none; an obstacle that cannot come within reach of the robot over the
    horizon (`within_reach`, from the speeds) is left out of the parameters, so a step with no
    obstacle near solves the smaller problem: the same optimum (inactive constraints), without
    their rows in every iteration, but not the same interior-point iterates (the barrier's
    update counts every row), which in closed loop near a surface is another trajectory. With
    ``"all"`` (the default) only the first is built and every slot is stated, as before.
    """

    def __init__(
        self, cfg: NMPCConfig, robot: RobotConfig, dt: float, solver: str | None = None
    ) -> None:
        self.cfg, self.robot, self.dt = cfg, robot, dt
        watch_interrupts()  # CasADi's solvers swallow a Ctrl-C; `solve` raises it again
        self.n = cfg.horizon
        self.n_obs = cfg.obstacles
        self.solver_name = resolve_solver(solver or cfg.solver)
        self.P, self.K = terminal_matrix(cfg, dt)
        self.layout = _Layout(self.n)
        c = self.cfg
        # the footprint keeps robot.safety_margin from the static world where it can (soft, its
        # slack priced by margin_weight) and never less than obstacle_margin (hard)
        self.hard = robot.radius + c.obstacle_margin
        self.soft = robot.radius + max(robot.safety_margin, c.obstacle_margin)
        lay = self.layout
        self.lbx = np.full(lay.size, -np.inf)
        self.ubx = np.full(lay.size, np.inf)
        v_lo = -robot.v_max if c.allow_reverse else 0.0
        for k, s in enumerate(lay.u_idx):  # stage 0 has no surface constraint: no slack
            give = 0.0 if k == 0 else self.soft - self.hard
            self.lbx[s] = [v_lo, -robot.omega_max, 0.0, 0.0]
            self.ubx[s] = [robot.v_max, robot.omega_max, give, 0.0 if k == 0 else give + GROWTH_MAX]
        self._x_all = np.array([np.arange(s.start, s.stop) for s in lay.x_idx])
        self._x_at = self._x_all[:, :3]  # the states (x, y, theta) of the solution
        self._u_at = np.array([np.arange(s.start, s.stop) for s in lay.u_idx])
        self.reach_only = cfg.obstacle_rows == "within_reach"
        counts = {0, self.n_obs} if self.reach_only else {self.n_obs}
        self._variants = [self._variant(m) for m in sorted(counts)]
        self.tube_level = self._tube_level()
        if self.solver_name == "sqp":
            self._warm_up()

    def _variant(self, m: int) -> _Variant:
        """The OCP with constraints for the first ``m`` obstacle slots (``m <= n_obs``)."""
        import casadi as ca

        cfg, robot, dt = self.cfg, self.robot, self.dt
        n = self.n
        lay = self.layout
        w = ca.SX.sym("w", lay.size)
        xs = [w[s] for s in lay.x_idx]
        us = [w[s] for s in lay.u_idx]
        x_init = ca.SX.sym("x_init", 3)
        u_prev = ca.SX.sym("u_prev", NU)
        z = ca.SX.sym("z", 3, n + 1)
        v = ca.SX.sym("v", NU, n)
        dist = ca.SX.sym("dist", N_DIST)
        obs = ca.SX.sym("obs", OBS_ROW, max(self.n_obs, 1))  # cx, cy, keep-out radius, vx, vy
        planes = ca.SX.sym("planes", PLANE_ROW, n)  # stage k: nx, ny, c with nx x + ny y >= c
        params = [x_init, u_prev, ca.vec(z), ca.vec(v), dist, ca.vec(obs), ca.vec(planes)]
        self._p_sizes = [p.numel() for p in params]
        self._p_cuts = [0, *np.cumsum(self._p_sizes).tolist()]  # where each part starts, ends
        self._p_total = self._p_cuts[-1]
        p = ca.vertcat(*params)

        def step(x: Any, u: Any) -> Any:  # eq. 52 + the estimate (eq. 26)
            th = x[2]
            vel = u[0] + dist[0]
            return ca.vertcat(
                x[0] + dt * (vel * ca.cos(th) + dist[2]),
                x[1] + dt * (vel * ca.sin(th) + dist[3]),
                x[2] + dt * (u[1] + dist[1] + dist[4]),
                u[0:NU],
            )

        b = robot.half_track
        g, lbg, ubg, eq = [], [], [], []

        def add(expr: Any, lo: Sequence[float], hi: Sequence[float], equality: bool) -> None:
            g.append(expr)
            lbg.extend(lo)
            ubg.extend(hi)
            eq.extend([equality] * len(lo))

        rho = cfg.obstacle_speed_uncertainty

        def keep_out(x: Any, k: int, slack: Any) -> None:
            for j in range(m):  # a moving obstacle extrapolated along its velocity (stage k)
                cx = obs[0, j] + k * dt * obs[3, j]
                cy = obs[1, j] + k * dt * obs[4, j]
                r2 = (x[0] - cx) ** 2 + (x[1] - cy) ** 2
                add(r2 - obs[2, j] ** 2, [0.0], [math.inf], False)  # hard
                if slack is not None and (self.soft > self.hard or rho > 0):
                    speed = ca.sqrt(obs[3, j] ** 2 + obs[4, j] ** 2 + 1e-12)
                    grow = ca.fmin(rho * speed * k * dt, GROWTH_MAX)
                    reach = ca.fmax(obs[2, j] + self.soft - self.hard + grow - slack, 0.0)
                    add(r2 - reach**2, [0.0], [math.inf], False)  # soft

        def keep_off_surfaces(x: Any, k: int, slack: Any) -> None:
            """The static world (walls included) as the half-plane that the distance field
            gives at stage k's guess: at least the margin, short of it by the slack."""
            h = planes[0, k - 1] * x[0] + planes[1, k - 1] * x[1] - planes[2, k - 1]
            if slack is None:  # the last stage has no controls: the hard floor only
                add(h, [self.hard], [math.inf], False)
            else:
                add(h + slack, [self.soft], [math.inf], False)

        c = self.cfg
        da, dw = c.accel_max * dt, c.alpha_max * dt
        wmax = robot.wheel_speed_max
        f = 0
        stage_ng: list[int] = []  # each stage's constraints after its gap (the SQP's layout)
        for k in range(n):
            xk, uk = xs[k], us[k]
            add(xs[k + 1] - step(xk, uk), [0.0] * NX, [0.0] * NX, True)  # gap first (fatrop)
            before = len(lbg)
            if k == 0:
                add(xk - ca.vertcat(x_init, u_prev), [0.0] * NX, [0.0] * NX, True)
            else:
                keep_out(xk, k, uk[NU + 1])
                keep_off_surfaces(xk, k, uk[NU])
            # wheel limits |v +- b omega| <= wheel_speed_max (eqs. 49-50), linear
            add(ca.vertcat(uk[0] + b * uk[1], uk[0] - b * uk[1]), [-wmax] * 2, [wmax] * 2, False)
            add(uk[0:NU] - xk[3:5], [-da, -dw], [da, dw], False)  # acceleration bounds
            stage_ng.append(len(lbg) - before)
            e = xk[0:2] - z[0:2, k]
            f += c.q_position * ca.sumsqr(e)  # eq. 22
            f += c.q_heading * 2.0 * (1.0 - ca.cos(xk[2] - z[2, k]))
            # R weighs the effective body velocity u + w_hat_vel against the plan's: with a
            # learned bias, tracking the plan exactly costs nothing, as without one
            du = uk[0:NU] + dist[0:2] - v[:, k]
            f += c.r_linear * du[0] ** 2 + c.r_angular * du[1] ** 2
            # the margin given up at this stage; the linear part makes s = 0 a strict optimum
            # (a purely quadratic price leaves an interior-point solver's s off its bound)
            for s_k in (uk[NU], uk[NU + 1]):
                f += c.margin_weight * (s_k**2 + SLACK_LINEAR * s_k)
        before = len(lbg)
        keep_out(xs[n], n, None)
        keep_off_surfaces(xs[n], n, None)
        stage_ng.append(len(lbg) - before)
        th_f = z[2, n]
        dx, dy = xs[n][0] - z[0, n], xs[n][1] - z[1, n]
        e_f = ca.vertcat(
            ca.cos(th_f) * dx + ca.sin(th_f) * dy,
            -ca.sin(th_f) * dx + ca.cos(th_f) * dy,
            ca.sin(xs[n][2] - th_f),
        )
        f += c.terminal_scale * ca.bilin(ca.DM(self.P), e_f, e_f)  # (d/alpha) Q_f = c P (eq. 25)

        nlp = {"x": w, "f": f, "g": ca.vertcat(*g), "p": p}
        lo, hi = np.array(lbg, dtype=float), np.array(ubg, dtype=float)
        if self.solver_name != "sqp":
            solver = ca.nlpsol(f"nmpc_{m}", self.solver_name, nlp, self._options(eq))
            return _Variant(m, solver, lo, hi, lay.size, p.numel(), self.lbx, self.ubx)
        from mjnav.control.nmpc.sqp import SQP

        name = interior_point()
        fallback = ca.nlpsol(f"nmpc_{m}", name, nlp, self._options(eq, name))
        structure = OCPStructure(n, NX, NW, stage_ng, np.array(eq, dtype=bool))
        return _SQPVariant(m, SQP(nlp, structure, cfg),
                           _Variant(m, fallback, lo, hi, lay.size, p.numel(), self.lbx, self.ubx),
                           name, self.lbx, self.ubx)  # fmt: skip

    def _warm_up(self) -> None:
        """Compile the SQP's numba kernels now (or load them from numba's cache: about 30 s
        the first time on a machine), not in the loop's first control step: one solve of a
        robot at rest on a straight reference, then the SQP is reset to a fresh solver's state
        (no warm start from it)."""
        n = self.n
        z = np.zeros((n + 1, 3))
        z[:, 0] = 0.05 * np.arange(n + 1)
        v = np.tile([0.5, 0.0], (n, 1))
        p = self.params(np.zeros(3), np.zeros(2), z, v, np.zeros(N_DIST), np.zeros((0, 3)))
        guess = self.initial_guess(np.zeros(3), np.zeros(2), z, v)
        for var in self._variants:
            var.sqp(x0=guess, p=p, lbx=var.lbx, ubx=var.ubx, lbg=var.lbg, ubg=var.ubg)
            var.sqp.reset()

    def _options(self, equality: list[bool], name: str | None = None) -> dict[str, Any]:
        c = self.cfg
        if (name or self.solver_name) == "fatrop":
            # fatrop has no time limit option: max_iter caps it
            return {
                "expand": True,
                "structure_detection": "auto",
                "equality": equality,
                "print_time": False,
                "fatrop": {
                    "print_level": 0,
                    "max_iter": c.max_iter,
                    "tol": c.tolerance,
                    "mu_init": 1e-1,
                },
            }
        ipopt: dict[str, Any] = {
            "print_level": 0,
            "sb": "yes",
            "max_iter": c.max_iter,
            "tol": c.tolerance,
            "warm_start_init_point": "yes" if c.warm_start else "no",
        }
        if c.max_cpu_time > 0:
            ipopt["max_cpu_time"] = c.max_cpu_time
        return {"expand": True, "print_time": False, "ipopt": ipopt}

    # ------------------------------------------------------------------ parameters
    def params(
        self,
        x0: np.ndarray,
        u_prev: np.ndarray,
        z: np.ndarray,
        v: np.ndarray,
        dist: np.ndarray,
        obstacles: np.ndarray,
        planes: np.ndarray | None = None,
    ) -> np.ndarray:
        """Stack one step's parameters; ``obstacles`` (M, 3) rows (cx, cy, keep-out radius) or
        (M, 5) rows with the velocity (vx, vy) too, M <= cfg.obstacles (missing rows are put
        far away, still, with radius 0; with ``obstacle_rows = "within_reach"`` so are the rows
        `within_reach` leaves out); ``planes`` (N, 3) rows (nx, ny, c) of stages 1..N: the
        footprint keeps ``nx x + ny y - c`` [m] at least the margin (None: no static surface
        near)."""
        # the parts written in place into one vector (x0, u_prev, z, v, dist, obstacles,
        # planes: the order and sizes of `_p_sizes`), the obstacle rows' block a view of it
        out = np.empty(self._p_total)
        cut = self._p_cuts
        obs = out[cut[5] : cut[6]].reshape(max(self.n_obs, 1), OBS_ROW)
        obs[:] = 0.0
        obs[:, 0], obs[:, 1] = x0[0] + FAR, x0[1]
        obstacles = np.asarray(obstacles, dtype=float)
        width = obstacles.shape[1] if obstacles.ndim == 2 and obstacles.size else 3
        obstacles = obstacles.reshape(-1, width)
        if self.reach_only:
            obstacles = self.within_reach(x0, dist, obstacles)
        obstacles = obstacles[: self.n_obs]
        obs[: len(obstacles), :width] = obstacles
        if planes is None:  # a plane far behind the robot: always satisfied
            planes = np.tile([1.0, 0.0, x0[0] - FAR], (self.n, 1))
        parts = (
            np.asarray(x0, float)[:3],
            np.asarray(u_prev, float),
            np.asarray(z, float).ravel(),  # (N+1, 3) row-major = casadi vec of (3, N+1)
            np.asarray(v, float).ravel(),
            np.asarray(dist, float),
        )
        for k, part in enumerate(parts):
            # internal consistency, not user input
            assert part.size == self._p_sizes[k], (k, part.size, self._p_sizes[k])
            out[cut[k] : cut[k + 1]] = part
        out[cut[6] : cut[7]] = np.asarray(planes, float).reshape(self.n, PLANE_ROW).ravel()
        return out

    def within_reach(self, x0: np.ndarray, dist: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The obstacle rows whose keep-outs the robot could touch within the horizon: the
        robot moves at most ``v_max`` plus the learned bias, an obstacle at its own speed, and
        the soft keep-out reaches ``radius + (soft - hard) + GROWTH_MAX``; a row farther than
        both can travel in ``N dt`` (plus `REACH_SLACK`) constrains no stage of any solution."""
        if rows.size == 0:
            return rows
        d = np.asarray(dist, float)
        span = self.n * self.dt
        robot_speed = self.robot.v_max + abs(d[0]) + math.hypot(d[2], d[3])
        speed = np.hypot(rows[:, 3], rows[:, 4]) if rows.shape[1] >= OBS_ROW else 0.0
        reach = rows[:, 2] + (self.soft - self.hard) + GROWTH_MAX + REACH_SLACK
        reach = reach + (robot_speed + speed) * span
        gap = np.hypot(rows[:, 0] - x0[0], rows[:, 1] - x0[1])
        return rows[gap <= reach]

    def unpack(self, p: np.ndarray) -> dict[str, np.ndarray]:
        """The inverse of `params`: x0, u_prev, z (N+1, 3), v (N, 2), dist (5,), obs (M, 5),
        planes (N, 3)."""
        names = ("x0", "u_prev", "z", "v", "dist", "obs", "planes")
        out, i = {}, 0
        for name, size in zip(names, self._p_sizes, strict=True):
            out[name] = np.asarray(p[i : i + size], dtype=float)
            i += size
        out["z"] = out["z"].reshape(self.n + 1, 3)
        out["v"] = out["v"].reshape(self.n, NU)
        out["obs"] = out["obs"].reshape(-1, OBS_ROW)
        out["planes"] = out["planes"].reshape(self.n, PLANE_ROW)
        return out

    def initial_guess(
        self, x0: np.ndarray, u_prev: np.ndarray, states: np.ndarray, inputs: np.ndarray
    ) -> np.ndarray:
        """Decision vector from a state (N+1, 3) and input (N, 2) trajectory guess: each
        stage's state carries the input before it, no margin is given up. Compiled
        (`mjnav.control.kernels.pack_guess`), equal to `initial_guess_reference`."""
        n = self.n
        xs, us = _rows(states, n + 1, 3), _rows(inputs, n, NU)
        if xs is None or us is None:  # broadcast (or refused) as NumPy does it
            return self.initial_guess_reference(x0, u_prev, states, inputs)
        out = np.empty(self.layout.size)
        pack_guess(_vec(x0, 3), _vec(u_prev, NU), xs, us, NX, NW, out)
        return out

    def initial_guess_reference(
        self, x0: np.ndarray, u_prev: np.ndarray, states: np.ndarray, inputs: np.ndarray
    ) -> np.ndarray:
        """`initial_guess` in NumPy."""
        n = self.n
        u = np.asarray(inputs, float)[:n, :NU]
        x = np.empty((n + 1, NX))
        x[:, :3] = np.asarray(states, float)[: n + 1, :3]
        x[0, :3] = np.asarray(x0, float)[:3]
        x[0, 3:] = np.asarray(u_prev, float)
        x[1:, 3:] = u
        out = np.zeros(self.layout.size)
        out[self._x_all] = x
        out[self._u_at[:, :NU]] = u
        return out

    def states_of(self, w: np.ndarray) -> np.ndarray:
        """(N+1, 3) the states (x, y, theta) of a decision vector, stage by stage."""
        return np.asarray(w, dtype=float)[self._x_at]

    def positions_of(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The x (N,) and the y (N,) of a decision vector's stages 1..N."""
        w = np.asarray(w, dtype=float)
        return w[self._x_at[1:, 0]], w[self._x_at[1:, 1]]

    # ------------------------------------------------------------------ solving
    def solve(self, p: np.ndarray, guess: np.ndarray) -> Solution:
        """Solve once; never raises (a CasADi exception becomes a failed `Solution`, and so do
        non-finite parameters, which the solver is not given: fatrop iterates on NaN until its
        iteration limit, printing a warning per evaluation)."""
        tic = time.perf_counter()
        p = np.asarray(p, dtype=float).ravel()
        guess = np.asarray(guess, dtype=float).ravel()
        if not (all_finite(p) and all_finite(guess)):
            bad = [k for k, a in self.unpack(p).items() if not np.all(np.isfinite(a))]
            what = ", ".join(bad) if bad else "initial guess"
            return self._failed(f"ValueError: non-finite {what}: not solved", tic)
        var = self._variant_for(p)
        seen = interrupt_mark()
        try:
            var(p, guess)
            ms = 1e3 * (time.perf_counter() - tic)
            stats = var.stats()
        except RuntimeError as exc:  # CasADi's own errors; anything else is a bug (tracker)
            raise_if_interrupted_since(seen)
            return self._failed(
                f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1][:200]}", tic
            )
        raise_if_interrupted_since(seen)  # a Ctrl-C CasADi took for a failed solve
        wopt = var.x.copy()
        gval = var.g
        cost = float(var.f[0])
        viol = violation(var.lbg, gval, var.ubg, self.lbx, wopt, self.ubx)
        if not (all_finite(wopt) and math.isfinite(cost)):
            viol = math.inf
        success = bool(stats.get("success", False))
        states = self.states_of(wopt)
        controls = wopt[self._u_at]
        inputs, slack, slack_o = controls[:, :NU], controls[:, NU], controls[:, NU + 1]
        # J_min of eq. 24 is eq. 22's cost: the price of the margins given up is not in it
        # (`slack_sums`: np.sum(sl**2 + SLACK_LINEAR * sl) of each slack column, to the bit)
        for total in slack_sums(controls, NU, SLACK_LINEAR):
            cost -= self.cfg.margin_weight * total
        return Solution(
            success and viol <= self.cfg.violation_tol,
            success,
            str(stats.get("return_status", "")),
            cost,
            viol,
            int(stats.get("iter_count", -1)),
            ms,
            states,
            inputs,
            slack=slack,
            obstacle_slack=slack_o,
        )

    def _failed(self, error: str, tic: float) -> Solution:
        n = self.n
        ms = 1e3 * (time.perf_counter() - tic)
        return Solution(False, False, "exception", math.nan, math.inf, 0, ms,
                        np.zeros((n + 1, 3)), np.zeros((n, NU)), error)  # fmt: skip

    def _variant_for(self, p: np.ndarray) -> _Variant:
        """The smallest solver that states every obstacle slot in use (keep-out radius > 0;
        `params` puts the ones in use first)."""
        if len(self._variants) == 1:  # every slot stated
            return self._variants[0]
        start = sum(self._p_sizes[:5])
        radii = p[start + 2 : start + 2 + OBS_ROW * max(self.n_obs, 1) : OBS_ROW]
        used = np.flatnonzero(radii > 0.0)
        need = int(used[-1]) + 1 if used.size else 0
        return next(v for v in self._variants if v.m >= need)

    def _tube_level(self) -> float:
        """d of eq. 24: ``e_r' P e_r`` for a lateral offset ``e_r = [0, tube_radius, 0]``, the
        LQ value of that state, i.e. its J_min for the linearised, unconstrained problem about
        a straight reference at ``design_speed`` (tests compare it with the NMPC's J_min)."""
        e_r = np.array([0.0, self.cfg.tube_radius, 0.0])
        return float(e_r @ self.P @ e_r)
