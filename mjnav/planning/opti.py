"""OPTI: the paper's numerical-optimisation baseline planner (section 5.4, Table 3).

One nonlinear program over the whole path from the current pose to the target, solved by
CasADi ``Opti`` + ipopt (the paper used Matlab's OPTI toolbox; the solver is ours):

    minimise   sum_k |p_{k+1} - p_k|^2 / dt  +  w_s sum_k |u_{k+1} - u_k|^2
    subject to z_{k+1} = z_k + dt [v_k cos th_k, v_k sin th_k, omega_k]      (eq. 52)
               z_0 = pose,  |p_N - target| <= terminal_tolerance
               0 <= v_k <= v_max (or -v_max with ``forward_only = false``),
               |omega_k| <= omega_max,  |v_k +- b omega_k| <= wheel_speed_max
               every state and every chord midpoint at least robot radius + ``margin`` from
               each obstacle surface and inside the arena walls

Choices (ours, the paper gives none):
- Fixed step count, not free final time: N = ceil(``steps_scale`` * the A* warm start's step
  count), i.e. the A* path timed at its cruise speed (turn-in-place steps included). With N
  fixed the quadratic path term is minimised by the shortest path at uniform speed.
- Circles are constrained exactly (squared centre distance >= (r + R)^2); a box is replaced by
  its bounding circle (conservative; it can close gaps a box leaves open).
- Moving obstacles are extrapolated at the scene's velocities over the plan's times
  (``predict_moving``); the planner still sees one snapshot, like A*.
- Warm start: the A* timed path (`mjnav.planning.astar`), headings unwrapped.

Failures are typed `PlanningFailure` subclasses: `OptiInfeasible` (ipopt reports an infeasible
problem, or the returned iterate violates a constraint by more than ``violation_tol``) and
`OptiSolveFailed` (any other solver stop: iteration or time limit, restoration failure). An
A* failure of the warm start propagates with its own type. The plan's wall time covers the
warm start and the NLP; both are in ``Plan.info``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from mjnav.config import OptiConfig, RobotConfig
from mjnav.errors import (
    PlanningFailure,
    interrupt_mark,
    raise_if_interrupted_since,
    watch_interrupts,
)
from mjnav.planning.astar import AStarPlanner
from mjnav.planning.base import make_plan
from mjnav.types import Plan, Scene, wrap_angle


class OptiFailure(PlanningFailure):
    """The OPTI nonlinear program gave no usable solution."""


class OptiInfeasible(OptiFailure):
    """ipopt found the program infeasible, or its answer violates a constraint."""


class OptiSolveFailed(OptiFailure):
    """ipopt stopped without a solution (iteration or time limit, restoration failure)."""


def _circles(scene: Scene) -> list[tuple[float, float, float, float, float]]:
    """(cx, cy, radius, vx, vy) per obstacle; a box by its bounding circle."""
    out = []
    vel = scene.velocities if scene.velocities is not None else np.zeros((len(scene.obstacles), 2))
    for sh, v in zip(scene.obstacles, vel, strict=True):
        r = sh.radius if sh.kind == "circle" else math.hypot(sh.hx, sh.hy)
        out.append((sh.cx, sh.cy, r, float(v[0]), float(v[1])))
    return out


class OptiPlanner:
    """Whole-path NLP (CasADi Opti + ipopt), warm-started from A*."""

    name = "opti"

    def __init__(
        self,
        cfg: OptiConfig,
        robot: RobotConfig,
        dt: float,
        max_range: float,
        astar: AStarPlanner,
    ) -> None:
        watch_interrupts()  # ipopt swallows a Ctrl-C; `plan` raises it again
        self.cfg = cfg
        self.robot = robot
        self.dt = dt
        self.max_range = max_range
        self.astar = astar

    def plan(self, pose: np.ndarray, t: float, scene: Scene) -> Plan:
        tic = time.perf_counter()
        warm = self.astar.plan(pose, t, scene)  # raises its own typed failures
        t_astar = time.perf_counter() - tic
        z, u, stats = self._solve(pose, scene, warm.states, warm.commands)
        wall = time.perf_counter() - tic
        n = len(u)
        times = t + self.dt * np.arange(n + 1)
        states = z.copy()
        states[:, 2] = wrap_angle(states[:, 2])
        return make_plan(
            self.name,
            times,
            states,
            u,
            scene,
            self.max_range,
            wall,
            astar_time_s=t_astar,
            nlp_time_s=wall - t_astar,
            iterations=int(stats.get("iter_count", -1)),
            warm_start_distance_m=warm.length_m,
            warm_start_steps=warm.steps,
        )

    def _solve(
        self, pose: np.ndarray, scene: Scene, z_warm: np.ndarray, u_warm: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        import casadi as ca

        c, rb, dt = self.cfg, self.robot, self.dt
        n = max(2, math.ceil(c.steps_scale * len(u_warm) - 1e-9))
        # resample the warm start onto n steps (identity when steps_scale = 1)
        s_old = np.linspace(0.0, 1.0, len(z_warm))
        s_new = np.linspace(0.0, 1.0, n + 1)
        th = np.unwrap(z_warm[:, 2])
        zw = np.column_stack([np.interp(s_new, s_old, z_warm[:, i]) for i in (0, 1)])
        zw = np.column_stack([zw, np.interp(s_new, s_old, th)])
        uw = np.column_stack(
            [
                np.hypot(*np.diff(zw[:, :2], axis=0).T) / dt,
                np.diff(zw[:, 2]) / dt,
            ]
        )
        opti = ca.Opti()
        Z = opti.variable(3, n + 1)
        U = opti.variable(2, n)
        x, y, h = Z[0, :], Z[1, :], Z[2, :]
        v, w = U[0, :], U[1, :]
        opti.subject_to(Z[:, 0] == ca.DM(np.asarray(pose, float)))
        nxt = ca.vertcat(
            x[:-1] + dt * v * ca.cos(h[:-1]),
            y[:-1] + dt * v * ca.sin(h[:-1]),
            h[:-1] + dt * w,
        )
        opti.subject_to(Z[:, 1:] == nxt)
        target = np.asarray(scene.target, float)
        opti.subject_to(
            (x[-1] - target[0]) ** 2 + (y[-1] - target[1]) ** 2 <= c.terminal_tolerance**2
        )
        opti.subject_to(opti.bounded(-rb.v_max if not c.forward_only else 0.0, v, rb.v_max))
        opti.subject_to(opti.bounded(-rb.omega_max, w, rb.omega_max))
        b = rb.half_track
        opti.subject_to(opti.bounded(-rb.wheel_speed_max, v + b * w, rb.wheel_speed_max))
        opti.subject_to(opti.bounded(-rb.wheel_speed_max, v - b * w, rb.wheel_speed_max))
        keep = rb.radius + c.margin
        xmin, xmax, ymin, ymax = scene.bounds
        opti.subject_to(opti.bounded(xmin + keep, x[1:], xmax - keep))
        opti.subject_to(opti.bounded(ymin + keep, y[1:], ymax - keep))
        xm, ym = (x[:-1] + x[1:]) / 2, (y[:-1] + y[1:]) / 2
        tk = dt * np.arange(n + 1)
        tm = (tk[:-1] + tk[1:]) / 2
        for cx, cy, r, vx, vy in _circles(scene):
            move = c.predict_moving and (vx != 0.0 or vy != 0.0)
            for px, py, ts in ((x[1:], y[1:], tk[1:]), (xm, ym, tm)):
                ox = ca.DM(cx + vx * ts).T if move else cx
                oy = ca.DM(cy + vy * ts).T if move else cy
                opti.subject_to((px - ox) ** 2 + (py - oy) ** 2 >= (r + keep) ** 2)
        dp = ca.diff(Z[:2, :], 1, 1)
        du = ca.diff(U, 1, 1)
        opti.minimize(ca.sumsqr(dp) / dt + c.smooth_weight * ca.sumsqr(du))
        opti.set_initial(Z, zw.T)
        opti.set_initial(U, uw.T)
        ipopt = {
            "print_level": 0,
            "max_iter": c.max_iter,
            "tol": c.tolerance,
            "sb": "yes",
        }
        if c.max_cpu_time > 0:
            ipopt["max_cpu_time"] = c.max_cpu_time
        opti.solver("ipopt", {"expand": True, "print_time": False}, ipopt)
        seen = interrupt_mark()
        try:
            sol = opti.solve()
        except RuntimeError as exc:  # opti.solve raises on any unsuccessful return
            raise_if_interrupted_since(seen)  # a Ctrl-C ipopt ended the solve for
            status = str(opti.stats().get("return_status", "unknown"))
            kind = OptiInfeasible if "Infeasible" in status else OptiSolveFailed
            raise kind(f"OPTI NLP ({n} steps): ipopt {status}: {exc}") from None
        stats = dict(sol.stats())
        z = np.array(sol.value(Z)).T.reshape(n + 1, 3)
        u = np.array(sol.value(U)).T.reshape(n, 2)
        self._check(z, u, scene, keep, target, n)
        return z, u, stats

    def _check(
        self, z: np.ndarray, u: np.ndarray, scene: Scene, keep: float, target: np.ndarray, n: int
    ) -> None:
        """Never hand out an iterate that violates the program (field notes, CasADi)."""
        tol = self.cfg.violation_tol
        dt = self.dt
        pts = np.vstack([z[1:, :2], (z[:-1, :2] + z[1:, :2]) / 2])
        ts = np.concatenate([dt * np.arange(1, n + 1), dt * (np.arange(n) + 0.5)])
        worst = np.inf
        for cx, cy, r, vx, vy in _circles(scene):
            if not self.cfg.predict_moving:
                vx = vy = 0.0
            d = np.hypot(pts[:, 0] - cx - vx * ts, pts[:, 1] - cy - vy * ts) - r - keep
            worst = min(worst, float(d.min()))
        end = float(np.hypot(*(z[-1, :2] - target))) - self.cfg.terminal_tolerance
        rb = self.robot
        vmin = 0.0 if self.cfg.forward_only else -rb.v_max
        bound = max(
            float(np.max(u[:, 0] - rb.v_max)),
            float(np.max(vmin - u[:, 0])),
            float(np.max(np.abs(u[:, 1]) - rb.omega_max)),
        )
        if worst < -tol or end > tol or bound > tol:
            raise OptiInfeasible(
                f"OPTI solution violates its constraints: clearance {worst:.2e} m, terminal "
                f"{end:.2e} m, input bound {bound:.2e}"
            )
