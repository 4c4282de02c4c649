"""The NMPC's problem stated in a peer's tool, to time mjnav's solver against it on the same
work (``pip install mjnav[peers]``; `mjnav bench`).

`DoMpcNMPC` is `mjnav.control.nmpc.NMPCProblem`'s OCP in do-mpc 5 (a discrete model; its
``make_step``, ipopt underneath): the same model (eq. 52 with the learned estimate, the previous
input as state), cost (eq. 22's stage cost; the terminal cost c e_N' P e_N in the terminal
reference's frame), wheel and acceleration bounds, the static world's half-plane per stage
with its slack, and the moving obstacles' hard and soft keep-outs. Where do-mpc's form differs
from mjnav's the optimum does not, as long as the constraint involved is not active: do-mpc
applies a stage's constraints at stage 0 too (mjnav: from stage 1; the robot's own stage is
fixed), it has no terminal constraint (mjnav: the hard floor at stage N), and its slack bounds
are the same at every stage (mjnav fixes stage 0's at 0; nothing there uses them, so their
price keeps them at 0). `tests/test_peers.py` checks the first input against mjnav's on
recorded problems.

acados (``acados_template``) needs a built acados and has no regular wheel: `acados_status`
says whether it imports here.
"""

from __future__ import annotations

import time

import numpy as np

from mjnav.config import NMPCConfig, RobotConfig
from mjnav.control.nmpc.problem import GROWTH_MAX, SLACK_LINEAR


def acados_status() -> str:
    """'available' or why not."""
    try:
        import acados_template  # noqa: F401
    except ImportError as exc:
        return f"not available here ({type(exc).__name__}: {exc})"
    return "available"


class DoMpcNMPC:
    """``solve(par) -> (wall ms, success, first input)`` of one step's problem (``par``:
    `NMPCProblem.unpack` of its parameters), warm-started by do-mpc from its last solution."""

    def __init__(self, cfg: NMPCConfig, robot: RobotConfig, dt: float, p_mat: np.ndarray):
        import warnings

        import casadi as ca

        with warnings.catch_warnings():  # do-mpc announces its optional features on import
            warnings.simplefilter("ignore")
            import do_mpc

        n, m = cfg.horizon, max(cfg.obstacles, 1)
        self.n, self.m = n, m
        model = do_mpc.model.Model("discrete", "SX")
        x = model.set_variable("_x", "x", (5, 1))  # x, y, theta, v_prev, omega_prev
        u = model.set_variable("_u", "u", (4, 1))  # v, omega, s (static margin), s_o
        zr = model.set_variable("_tvp", "z", (3, 1))  # the reference state of this stage
        vr = model.set_variable("_tvp", "v", (2, 1))  # its command
        pl = model.set_variable("_tvp", "plane", (3, 1))  # the static world's half-plane
        ob = model.set_variable("_tvp", "obs", (5, m))  # cx, cy, keep-out, vx, vy
        kk = model.set_variable("_tvp", "k", (1, 1))  # the stage's index (obstacle motion)
        d = model.set_variable("_p", "dist", (5, 1))
        zf = model.set_variable("_p", "z_final", (3, 1))
        th = x[2]
        vel = u[0] + d[0]
        model.set_rhs(
            "x",
            ca.vertcat(
                x[0] + dt * (vel * ca.cos(th) + d[2]),
                x[1] + dt * (vel * ca.sin(th) + d[3]),
                x[2] + dt * (u[1] + d[1] + d[4]),
                u[0],
                u[1],
            ),
        )
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = n
        mpc.settings.t_step = dt
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": 0,
            "ipopt.tol": cfg.tolerance,
        }
        mpc.settings.supress_ipopt_output()
        du = u[0:2] + d[0:2] - vr
        lterm = (
            cfg.q_position * ca.sumsqr(x[0:2] - zr[0:2])
            + cfg.q_heading * 2.0 * (1.0 - ca.cos(x[2] - zr[2]))
            + cfg.r_linear * du[0] ** 2
            + cfg.r_angular * du[1] ** 2
            + cfg.margin_weight * (u[2] ** 2 + SLACK_LINEAR * u[2])
            + cfg.margin_weight * (u[3] ** 2 + SLACK_LINEAR * u[3])
        )
        dx, dy = x[0] - zf[0], x[1] - zf[1]
        e_f = ca.vertcat(
            ca.cos(zf[2]) * dx + ca.sin(zf[2]) * dy,
            -ca.sin(zf[2]) * dx + ca.cos(zf[2]) * dy,
            ca.sin(x[2] - zf[2]),
        )
        mterm = cfg.terminal_scale * ca.bilin(ca.DM(p_mat), e_f, e_f)
        mpc.set_objective(lterm=lterm, mterm=mterm)
        hard = robot.radius + cfg.obstacle_margin
        soft = robot.radius + max(robot.safety_margin, cfg.obstacle_margin)
        v_lo = -robot.v_max if cfg.allow_reverse else 0.0
        mpc.bounds["lower", "_u", "u"] = np.array([v_lo, -robot.omega_max, 0.0, 0.0])
        mpc.bounds["upper", "_u", "u"] = np.array(
            [robot.v_max, robot.omega_max, soft - hard, soft - hard + GROWTH_MAX]
        )
        b, wmax = robot.half_track, robot.wheel_speed_max
        da, dw = cfg.accel_max * dt, cfg.alpha_max * dt
        mpc.set_nl_cons("wheel_r", u[0] + b * u[1], ub=wmax)
        mpc.set_nl_cons("wheel_r_lo", -(u[0] + b * u[1]), ub=wmax)
        mpc.set_nl_cons("wheel_l", u[0] - b * u[1], ub=wmax)
        mpc.set_nl_cons("wheel_l_lo", -(u[0] - b * u[1]), ub=wmax)
        mpc.set_nl_cons("accel", u[0] - x[3], ub=da)
        mpc.set_nl_cons("accel_lo", -(u[0] - x[3]), ub=da)
        mpc.set_nl_cons("alpha", u[1] - x[4], ub=dw)
        mpc.set_nl_cons("alpha_lo", -(u[1] - x[4]), ub=dw)
        h = pl[0] * x[0] + pl[1] * x[1] - pl[2]
        mpc.set_nl_cons("surface", soft - (h + u[2]), ub=0.0)
        rho = cfg.obstacle_speed_uncertainty
        for j in range(m):
            cx = ob[0, j] + kk[0] * dt * ob[3, j]
            cy = ob[1, j] + kk[0] * dt * ob[4, j]
            r2 = (x[0] - cx) ** 2 + (x[1] - cy) ** 2
            mpc.set_nl_cons(f"obs_hard_{j}", ob[2, j] ** 2 - r2, ub=0.0)
            speed = ca.sqrt(ob[3, j] ** 2 + ob[4, j] ** 2 + 1e-12)
            grow = ca.fmin(rho * speed * kk[0] * dt, GROWTH_MAX)
            reach = ca.fmax(ob[2, j] + soft - hard + grow - u[3], 0.0)
            mpc.set_nl_cons(f"obs_soft_{j}", reach**2 - r2, ub=0.0)
        self._tvp = mpc.get_tvp_template()
        self._p = mpc.get_p_template(1)
        mpc.set_tvp_fun(lambda _t: self._tvp)
        mpc.set_p_fun(lambda _t: self._p)
        mpc.setup()
        self.mpc = mpc
        self._started = False

    def solve(self, par: dict[str, np.ndarray]) -> tuple[float, bool, np.ndarray]:
        n = self.n
        for k in range(n + 1):
            self._tvp["_tvp", k, "z"] = par["z"][k]
            self._tvp["_tvp", k, "v"] = par["v"][min(k, n - 1)]
            self._tvp["_tvp", k, "plane"] = par["planes"][max(k - 1, 0)]  # stage k >= 1
            self._tvp["_tvp", k, "obs"] = par["obs"].T
            self._tvp["_tvp", k, "k"] = float(k)
        self._p["_p", 0, "dist"] = par["dist"]
        self._p["_p", 0, "z_final"] = par["z"][n]
        x0 = np.concatenate([par["x0"][:3], par["u_prev"]]).reshape(-1, 1)
        if not self._started:
            self.mpc.x0 = x0
            self.mpc.set_initial_guess()
            self._started = True
        tic = time.perf_counter()
        u0 = self.mpc.make_step(x0)
        ms = 1e3 * (time.perf_counter() - tic)
        ok = bool(self.mpc.solver_stats.get("success", False))
        u0 = np.asarray(u0, dtype=float).ravel()[:2]
        return ms, ok and bool(np.all(np.isfinite(u0))), u0

    @staticmethod
    def available() -> bool:
        try:
            import do_mpc  # noqa: F401
        except ImportError:
            return False
        return True


__all__ = ["DoMpcNMPC", "acados_status"]
