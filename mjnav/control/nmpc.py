"""Tube NMPC tracker (section 3.2.1, eqs. 20-25; section 4.2, eqs. 43-48) with the learned
disturbance of `mjnav.control.ilc` in its prediction model.

The optimal control problem is stated once (`NMPCProblem`, a CasADi ``nlpsol``) and re-solved
every control step with new parameters: the initial state, the previous input, the reference
states and commands over the horizon (the plan interpolated at the NMPC step with
`Plan.state_at` / `Plan.command_at`, the "tightened Z, V" of section 3.2.1), the disturbance
estimate and the nearest obstacles.

Model (eq. 52 plus the estimate, eq. 26): with ``A(theta) = [[cos, 0], [sin, 0], [0, 1]]``,

    x_{k+1} = x_k + dt * (A(theta_k) (u_k + w_hat_vel) + w_hat_state)

``w_hat_vel`` [m/s, rad/s] or ``w_hat_state`` [m/s, m/s, rad/s] is the learner's estimate
(whichever space it learns in; the other is zero). The state is augmented with the previous
input so that the acceleration bounds are stage-wise (fatrop's structure needs every
constraint to touch one stage only).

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

Obstacles: the ``obstacles`` nearest circles (centre and radius plus the robot radius and
``obstacle_margin``) constrain x_1..x_N; unused slots sit 100 m away. Boxes are skipped by
default (the plan's inflation keeps the robot clear of them) or replaced by their bounding
circle (``boxes = "bounding_circle"``). Moving obstacles are extrapolated along their
velocity (measured from the last two looks) over the horizon (``predict_obstacles``), or
taken where they are now.

Failure ladder (never raises out of `track`): a solution is applied only if the solver
reports success AND the largest violation of g and of the input bounds, computed here from the
returned point, is within ``violation_tol``; otherwise the last feasible solution's input for
this time is applied (event ``nmpc_fallback``); when that runs out, or after ``max_failures``
consecutive failures, the robot stops (``Control.brake``) and asks for a new plan
(``Control.replan``, event ``nmpc_safe_stop``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mjnav.config import LearningConfig, NMPCConfig, RobotConfig
from mjnav.control.ilc import IterativeLearner
from mjnav.types import Control, Plan, wrap_angle
from mjnav.world import Shape

NX = 5  # [x, y, theta, v_prev, omega_prev]
NU = 2  # [v, omega]
N_DIST = 5  # [w_v, w_omega, w_x, w_y, w_theta]
FAR = 100.0  # [m] where unused obstacle slots are put, relative to the robot
OBS_ROW = 5  # obstacle parameter row: cx, cy, keep-out radius, vx, vy


def resolve_solver(name: str) -> str:
    """``auto`` -> fatrop when this CasADi build has it, else ipopt."""
    import casadi as ca

    if name == "auto":
        return "fatrop" if ca.has_nlpsol("fatrop") else "ipopt"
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
    """One solve: ``ok`` = solver success and violation within tolerance."""

    ok: bool
    success: bool
    status: str
    cost: float  # J_min of eq. 24 (nan when the solver raised)
    violation: float  # largest violation of g and of the bounds
    iterations: int
    solve_ms: float  # wall time of the solver call
    states: np.ndarray  # (N+1, 3)
    inputs: np.ndarray  # (N, 2)
    error: str = ""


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
                self.u_idx.append(slice(i, i + NU))
                i += NU
        self.size = i


class NMPCProblem:
    """The OCP of eqs. 22-23, built once; `solve` takes the parameters of one step."""

    def __init__(
        self, cfg: NMPCConfig, robot: RobotConfig, dt: float, solver: str | None = None
    ) -> None:
        import casadi as ca

        self.cfg, self.robot, self.dt = cfg, robot, dt
        self.n = cfg.horizon
        self.n_obs = cfg.obstacles
        self.solver_name = resolve_solver(solver or cfg.solver)
        self.P, self.K = terminal_matrix(cfg, dt)
        n, m = self.n, self.n_obs
        lay = self.layout = _Layout(n)

        w = ca.SX.sym("w", lay.size)
        xs = [w[s] for s in lay.x_idx]
        us = [w[s] for s in lay.u_idx]
        x_init = ca.SX.sym("x_init", 3)
        u_prev = ca.SX.sym("u_prev", NU)
        z = ca.SX.sym("z", 3, n + 1)
        v = ca.SX.sym("v", NU, n)
        dist = ca.SX.sym("dist", N_DIST)
        obs = ca.SX.sym("obs", OBS_ROW, max(m, 1))  # cx, cy, keep-out radius, vx, vy
        params = [x_init, u_prev, ca.vec(z), ca.vec(v), dist, ca.vec(obs)]
        self._p_sizes = [p.numel() for p in params]
        p = ca.vertcat(*params)

        def step(x: Any, u: Any) -> Any:  # eq. 52 + the estimate (eq. 26)
            th = x[2]
            vel = u[0] + dist[0]
            return ca.vertcat(
                x[0] + dt * (vel * ca.cos(th) + dist[2]),
                x[1] + dt * (vel * ca.sin(th) + dist[3]),
                x[2] + dt * (u[1] + dist[1] + dist[4]),
                u,
            )

        b = robot.half_track
        g, lbg, ubg, eq = [], [], [], []

        def add(expr: Any, lo: Sequence[float], hi: Sequence[float], equality: bool) -> None:
            g.append(expr)
            lbg.extend(lo)
            ubg.extend(hi)
            eq.extend([equality] * len(lo))

        def keep_out(x: Any, k: int) -> None:
            for j in range(m):  # a moving obstacle extrapolated along its velocity (stage k)
                cx = obs[0, j] + k * dt * obs[3, j]
                cy = obs[1, j] + k * dt * obs[4, j]
                d2 = (x[0] - cx) ** 2 + (x[1] - cy) ** 2 - obs[2, j] ** 2
                add(d2, [0.0], [math.inf], False)

        c = self.cfg
        da, dw = c.accel_max * dt, c.alpha_max * dt
        wmax = robot.wheel_speed_max
        f = 0
        for k in range(n):
            xk, uk = xs[k], us[k]
            add(xs[k + 1] - step(xk, uk), [0.0] * NX, [0.0] * NX, True)  # gap first (fatrop)
            if k == 0:
                add(xk - ca.vertcat(x_init, u_prev), [0.0] * NX, [0.0] * NX, True)
            else:
                keep_out(xk, k)
            # wheel limits |v +- b omega| <= wheel_speed_max (eqs. 49-50), linear
            add(ca.vertcat(uk[0] + b * uk[1], uk[0] - b * uk[1]), [-wmax] * 2, [wmax] * 2, False)
            add(uk - xk[3:5], [-da, -dw], [da, dw], False)  # acceleration bounds
            e = xk[0:2] - z[0:2, k]
            f += c.q_position * ca.sumsqr(e)  # eq. 22
            f += c.q_heading * 2.0 * (1.0 - ca.cos(xk[2] - z[2, k]))
            # R weighs the effective body velocity u + w_hat_vel against the plan's: with a
            # learned bias, tracking the plan exactly costs nothing, as without one
            du = uk + dist[0:2] - v[:, k]
            f += c.r_linear * du[0] ** 2 + c.r_angular * du[1] ** 2
        keep_out(xs[n], n)
        th_f = z[2, n]
        dx, dy = xs[n][0] - z[0, n], xs[n][1] - z[1, n]
        e_f = ca.vertcat(
            ca.cos(th_f) * dx + ca.sin(th_f) * dy,
            -ca.sin(th_f) * dx + ca.cos(th_f) * dy,
            ca.sin(xs[n][2] - th_f),
        )
        f += c.terminal_scale * ca.bilin(ca.DM(self.P), e_f, e_f)  # (d/alpha) Q_f = c P (eq. 25)

        self.lbg = np.array(lbg, dtype=float)
        self.ubg = np.array(ubg, dtype=float)
        self.lbx = np.full(lay.size, -np.inf)
        self.ubx = np.full(lay.size, np.inf)
        v_lo = -robot.v_max if c.allow_reverse else 0.0
        for s in lay.u_idx:
            self.lbx[s] = [v_lo, -robot.omega_max]
            self.ubx[s] = [robot.v_max, robot.omega_max]
        nlp = {"x": w, "f": f, "g": ca.vertcat(*g), "p": p}
        self._solver = ca.nlpsol("nmpc", self.solver_name, nlp, self._options(eq))
        self.tube_level = self._tube_level()

    def _options(self, equality: list[bool]) -> dict[str, Any]:
        c = self.cfg
        if self.solver_name == "fatrop":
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
    ) -> np.ndarray:
        """Stack one step's parameters; ``obstacles`` (M, 3) rows (cx, cy, keep-out radius) or
        (M, 5) rows with the velocity (vx, vy) too, M <= cfg.obstacles (missing rows are put
        far away, still)."""
        obs = np.zeros((max(self.n_obs, 1), OBS_ROW))
        obs[:, 0], obs[:, 1] = x0[0] + FAR, x0[1]
        obstacles = np.asarray(obstacles, dtype=float)
        width = obstacles.shape[1] if obstacles.ndim == 2 and obstacles.size else 3
        obstacles = obstacles.reshape(-1, width)[: self.n_obs]
        obs[: len(obstacles), :width] = obstacles
        parts = [
            np.asarray(x0, float)[:3],
            np.asarray(u_prev, float),
            np.asarray(z, float).ravel(),  # (N+1, 3) row-major = casadi vec of (3, N+1)
            np.asarray(v, float).ravel(),
            np.asarray(dist, float),
            obs.ravel(),
        ]
        out = np.concatenate(parts)
        assert out.size == sum(self._p_sizes)  # internal consistency, not user input
        return out

    def unpack(self, p: np.ndarray) -> dict[str, np.ndarray]:
        """The inverse of `params`: x0, u_prev, z (N+1, 3), v (N, 2), dist (5,), obs (M, 3)."""
        names = ("x0", "u_prev", "z", "v", "dist", "obs")
        out, i = {}, 0
        for name, size in zip(names, self._p_sizes, strict=True):
            out[name] = np.asarray(p[i : i + size], dtype=float)
            i += size
        out["z"] = out["z"].reshape(self.n + 1, 3)
        out["v"] = out["v"].reshape(self.n, NU)
        out["obs"] = out["obs"].reshape(-1, OBS_ROW)
        return out

    def initial_guess(
        self, x0: np.ndarray, u_prev: np.ndarray, states: np.ndarray, inputs: np.ndarray
    ) -> np.ndarray:
        """Decision vector from a state (N+1, 3) and input (N, 2) trajectory guess."""
        out = np.zeros(self.layout.size)
        prev = np.asarray(u_prev, float)
        for k in range(self.n + 1):
            s = self.layout.x_idx[k]
            out[s] = [*states[k], *prev]
            if k < self.n:
                out[self.layout.u_idx[k]] = inputs[k]
                prev = inputs[k]
        out[self.layout.x_idx[0]] = [*x0[:3], *u_prev]
        return out

    # ------------------------------------------------------------------ solving
    def solve(self, p: np.ndarray, guess: np.ndarray) -> Solution:
        """Solve once; never raises (a CasADi exception becomes a failed `Solution`)."""
        n = self.n
        tic = time.perf_counter()
        try:
            res = self._solver(
                x0=guess, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg
            )
            ms = 1e3 * (time.perf_counter() - tic)
            stats = self._solver.stats()
        except Exception as exc:  # casadi raises RuntimeError; anything else must not escape
            ms = 1e3 * (time.perf_counter() - tic)
            return Solution(
                False,
                False,
                "exception",
                math.nan,
                math.inf,
                0,
                ms,
                np.zeros((n + 1, 3)),
                np.zeros((n, NU)),
                f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1][:200]}",
            )
        wopt = np.asarray(res["x"], dtype=float).ravel()
        gval = np.asarray(res["g"], dtype=float).ravel()
        cost = float(res["f"])
        viol = max(
            float(np.max(np.maximum(self.lbg - gval, 0.0), initial=0.0)),
            float(np.max(np.maximum(gval - self.ubg, 0.0), initial=0.0)),
            float(np.max(np.maximum(self.lbx - wopt, 0.0), initial=0.0)),
            float(np.max(np.maximum(wopt - self.ubx, 0.0), initial=0.0)),
        )
        if not (np.all(np.isfinite(wopt)) and math.isfinite(cost)):
            viol = math.inf
        success = bool(stats.get("success", False))
        states = np.array([wopt[s][:3] for s in self.layout.x_idx])
        inputs = np.array([wopt[s] for s in self.layout.u_idx])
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
        )

    def _tube_level(self) -> float:
        """d of eq. 24: ``e_r' P e_r`` for a lateral offset ``e_r = [0, tube_radius, 0]``, the
        LQ value of that state, i.e. its J_min for the linearised, unconstrained problem about
        a straight reference at ``design_speed`` (tests compare it with the NMPC's J_min)."""
        e_r = np.array([0.0, self.cfg.tube_radius, 0.0])
        return float(e_r @ self.P @ e_r)


def obstacle_rows(
    shapes: Sequence[Shape],
    pose: np.ndarray,
    count: int,
    keep_out: float,
    boxes: str,
    velocities: np.ndarray | None = None,
) -> np.ndarray:
    """(M, 5) rows (cx, cy, radius + keep_out, vx, vy) of the ``count`` obstacles nearest
    ``pose``; the velocity is zero unless ``velocities`` (one row per shape) is given."""
    vel = np.zeros((len(shapes), 2)) if velocities is None else np.asarray(velocities, float)
    rows = []
    for sh, (vx, vy) in zip(shapes, vel, strict=True):
        if sh.kind == "circle":
            r = sh.radius
        elif boxes == "bounding_circle":
            r = math.hypot(sh.hx, sh.hy)
        else:
            continue
        gap = math.hypot(pose[0] - sh.cx, pose[1] - sh.cy) - r
        rows.append((gap, sh.cx, sh.cy, r + keep_out, vx, vy))
    rows.sort()
    return np.array([r[1:] for r in rows[:count]], dtype=float).reshape(-1, OBS_ROW)


class NMPCTracker:
    """Tube NMPC + iterative learning behind the `Tracker` verb.

    ``obstacles(t)`` gives the obstacle shapes the constraints are built from (the loop hands a
    tracker only the pose and the plan); with truth sensing that is the world itself.
    """

    name = "nmpc"

    def __init__(
        self,
        cfg: NMPCConfig,
        learning: LearningConfig,
        robot: RobotConfig,
        control_period: float,
        obstacles: Callable[[float], Sequence[Shape]] | None = None,
    ) -> None:
        self.cfg, self.robot = cfg, robot
        self.period = control_period
        self.dt = cfg.dt if cfg.dt > 0 else control_period
        self.problem = NMPCProblem(cfg, robot, self.dt)
        # the learner sees one transition per control period, whatever the NMPC step
        self.learner = IterativeLearner(learning, control_period) if learning.enabled else None
        self.obstacles = obstacles if cfg.obstacles > 0 else None
        self._keep_out = robot.radius + cfg.obstacle_margin
        self._last: Solution | None = None  # last applied (feasible) solution
        self._last_t = -math.inf  # [s] when it was computed
        self._guess: Solution | None = None
        self._failures = 0
        self._u_prev = np.zeros(2)  # [m/s, rad/s] last command the plant applied
        self._t_prev: float | None = None
        self._pose_prev: np.ndarray | None = None
        self._braked = False  # the last period was a brake: no disturbance acted, skip it

    def reset(self, plan: Plan) -> None:
        self._failures = 0

    # ------------------------------------------------------------------ helpers
    def _reference(self, t: float, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
        ts = t + self.dt * np.arange(self.cfg.horizon + 1)
        z = np.array([plan.state_at(s) for s in ts])
        v = np.array([plan.command_at(s) for s in ts[:-1]])
        return z, v

    def _shifted(self, sol: Solution, t_sol: float, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``sol``'s trajectories re-timed to start at ``t`` (held at their ends)."""
        n = self.cfg.horizon
        s = (t - t_sol) / self.dt + np.arange(n + 1)
        grid = np.arange(n + 1)
        states = np.column_stack([np.interp(s, grid, sol.states[:, i]) for i in range(3)])
        idx = np.clip(np.floor(s[:-1] + 1e-9).astype(int), 0, n - 1)
        return states, sol.inputs[idx]

    def _guess_vector(self, pose: np.ndarray, t: float, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        if self.cfg.warm_start and self._guess is not None:
            states, inputs = self._shifted(self._guess, self._last_t, t)
            # the measured heading is wrapped; keep the guess on the same branch
            states[:, 2] += pose[2] - states[0, 2] - wrap_angle(pose[2] - states[0, 2])
        else:
            states, inputs = z.copy(), v.copy()
            states[:, 2] = pose[2] + np.unwrap(wrap_angle(z[:, 2] - pose[2]))
        return self.problem.initial_guess(pose, self._u_prev, states, inputs)

    def _observe(self, pose: np.ndarray, t: float, z_now: np.ndarray) -> list[dict[str, Any]]:
        """Feed the learner the transition that ended at ``pose``."""
        if self.learner is None:
            return []
        contiguous = (
            self._t_prev is not None
            and self._pose_prev is not None
            and not self._braked
            and abs(t - self._t_prev - self.period) <= 1e-6
        )
        if not contiguous or self._pose_prev is None:
            self.learner.interrupt()
            return []
        return self.learner.observe(self._pose_prev, self._u_prev, pose, z_now)

    # ------------------------------------------------------------------ the verb
    def track(self, pose: np.ndarray, t: float, plan: Plan) -> Control:
        try:
            return self._track(np.asarray(pose, dtype=float), float(t), plan)
        except Exception as exc:  # the loop must never see a tracker exception
            self._failures += 1
            self._last = None
            self._remember(pose, t, np.zeros(2), braked=True)
            return Control(
                np.zeros(2),
                {"status": "exception", "rung": "safe_stop", "error": str(exc)[:200]},
                brake=True,
                replan=True,
                events=(
                    {"event": "nmpc_safe_stop", "reason": "exception", "error": str(exc)[:200]},
                ),
            )

    def _remember(
        self, pose: np.ndarray, t: float, u_applied: np.ndarray, braked: bool = False
    ) -> None:
        self._pose_prev = np.asarray(pose, dtype=float).copy()
        self._t_prev = float(t)
        self._u_prev = np.asarray(u_applied, dtype=float).copy()
        self._braked = braked

    def _track(self, pose: np.ndarray, t: float, plan: Plan) -> Control:
        if self._t_prev is not None and abs(t - self._t_prev - self.period) > 1e-6:
            self._u_prev = np.zeros(2)  # the loop stopped the robot in between
        z, v = self._reference(t, plan)
        events = self._observe(pose, t, z[0])
        dist = self.learner.model_disturbance() if self.learner else np.zeros(N_DIST)
        obs = np.zeros((0, OBS_ROW))
        if self.obstacles is not None:
            shapes = self.obstacles(t)
            vel = None
            if self.cfg.predict_obstacles and t > 0:  # velocity from the last two looks
                before = self.obstacles(max(t - self.period, 0.0))
                span = t - max(t - self.period, 0.0)
                if len(before) == len(shapes):  # else the scene changed: no velocity yet
                    vel = np.array(
                        [
                            [(a.cx - b.cx) / span, (a.cy - b.cy) / span]
                            for a, b in zip(shapes, before, strict=True)
                        ]
                    ).reshape(-1, 2)
            obs = obstacle_rows(
                shapes, pose, self.cfg.obstacles, self._keep_out, self.cfg.boxes, vel
            )
        p = self.problem.params(pose, self._u_prev, z, v, dist, obs)
        sol = self.problem.solve(p, self._guess_vector(pose, t, z, v))
        info: dict[str, Any] = {
            "solve_ms": sol.solve_ms,
            "status": sol.status,
            "success": sol.success,
            "iterations": sol.iterations,
            "violation": sol.violation if math.isfinite(sol.violation) else None,
            "J_min": sol.cost if math.isfinite(sol.cost) else None,
            "tube_level": self.problem.tube_level,
            # eq. 24; unknown (None) when no solution was accepted
            "in_tube": bool(sol.cost <= self.problem.tube_level) if sol.ok else None,
            "estimate": dist[:2].tolist() if self._space() == "velocity" else dist[2:].tolist(),
        }
        if self.learner is not None:
            info.update(self.learner.info())
        brake = replan = False
        if sol.ok:
            self._failures = 0
            self._last, self._guess, self._last_t = sol, sol, t
            u = sol.inputs[0].copy()
            info["rung"] = "solution"
        else:
            self._failures += 1
            fallback = self._fallback_input(t)
            ev = {
                "status": sol.status,
                "violation": info["violation"],
                "failures": self._failures,
                "error": sol.error,
            }
            if fallback is None or self._failures >= self.cfg.max_failures:
                u, brake, replan = np.zeros(2), True, True
                self._last = None  # it assumed motion: no fallback once the robot stopped
                info["rung"] = "safe_stop"
                events.append({"event": "nmpc_safe_stop", **ev})
            else:
                u = fallback
                info["rung"] = "fallback"
                events.append({"event": "nmpc_fallback", **ev})
        self._remember(pose, t, np.zeros(2) if brake else u, braked=brake)
        return Control(u, info, brake=brake, replan=replan, events=tuple(events))

    def _space(self) -> str:
        return self.learner.cfg.space if self.learner is not None else "velocity"

    def _fallback_input(self, t: float) -> np.ndarray | None:
        """The last feasible solution's input for time ``t``, None once it has run out."""
        if self._last is None:
            return None
        j = math.floor((t - self._last_t) / self.dt + 1e-9)
        if j >= self.cfg.horizon:
            return None
        return self._last.inputs[j].copy()
