"""Solve time of the tube NMPC, beside the same problem written with a plain ``casadi.Opti``.

    python experiments/bench_nmpc.py [--scenario paper-static] [--disturbance d1] [--seed 0]

Tracks the A* plan of the scenario (kinematic plant) with the NMPC tracker (``nlpsol`` built
once, fatrop where CasADi has it). At every control step the very problem the tracker just
solved (same parameters: state, previous input, reference, estimate, obstacles) is solved
again by

  * ``opti``: the same OCP stated with ``casadi.Opti`` and solved by ``opti.solve()`` with
    ipopt (default options but quiet and the same tolerance; warm started from its previous
    solution with ``set_initial``), the plain way to write it;
  * ``nlpsol+ipopt``: the tracker's own problem with ipopt instead of fatrop.

Only the tracker's solution drives the robot. Times are wall-clock around the solve call.
The machine may be shared: the load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

import casadi as ca
import numpy as np

from mjnav.build import build_navigator
from mjnav.config import NMPCConfig, RobotConfig, load_config
from mjnav.control.nmpc import NMPCProblem, NMPCTracker
from mjnav.loop import run_episode


class OptiNMPC:
    """The OCP of `NMPCProblem` (eqs. 22-25), stated with ``casadi.Opti``."""

    def __init__(self, cfg: NMPCConfig, robot: RobotConfig, dt: float, p_mat: np.ndarray):
        n, m = cfg.horizon, max(cfg.obstacles, 1)
        opti = ca.Opti()
        x = opti.variable(3, n + 1)
        u = opti.variable(2, n)
        self.x0, self.u_prev = opti.parameter(3), opti.parameter(2)
        self.z, self.v = opti.parameter(3, n + 1), opti.parameter(2, n)
        self.dist, self.obs = opti.parameter(5), opti.parameter(3, m)
        d = self.dist
        opti.subject_to(x[:, 0] == self.x0)
        cost = 0
        b, wmax = robot.half_track, robot.wheel_speed_max
        v_lo = -robot.v_max if cfg.allow_reverse else 0.0
        for k in range(n):
            th = x[2, k]
            vel = u[0, k] + d[0]
            nxt = ca.vertcat(
                x[0, k] + dt * (vel * ca.cos(th) + d[2]),
                x[1, k] + dt * (vel * ca.sin(th) + d[3]),
                x[2, k] + dt * (u[1, k] + d[1] + d[4]),
            )
            opti.subject_to(x[:, k + 1] == nxt)
            opti.subject_to(opti.bounded(v_lo, u[0, k], robot.v_max))
            opti.subject_to(opti.bounded(-robot.omega_max, u[1, k], robot.omega_max))
            opti.subject_to(opti.bounded(-wmax, u[0, k] + b * u[1, k], wmax))
            opti.subject_to(opti.bounded(-wmax, u[0, k] - b * u[1, k], wmax))
            prev = self.u_prev if k == 0 else u[:, k - 1]
            opti.subject_to(
                opti.bounded(-cfg.accel_max * dt, u[0, k] - prev[0], cfg.accel_max * dt)
            )
            opti.subject_to(
                opti.bounded(-cfg.alpha_max * dt, u[1, k] - prev[1], cfg.alpha_max * dt)
            )
            cost += cfg.q_position * ca.sumsqr(x[0:2, k] - self.z[0:2, k])
            cost += cfg.q_heading * 2 * (1 - ca.cos(x[2, k] - self.z[2, k]))
            du = u[:, k] + d[0:2] - self.v[:, k]
            cost += cfg.r_linear * du[0] ** 2 + cfg.r_angular * du[1] ** 2
        for k in range(1, n + 1):
            for j in range(cfg.obstacles):
                gap = (x[0, k] - self.obs[0, j]) ** 2 + (x[1, k] - self.obs[1, j]) ** 2
                opti.subject_to(gap >= self.obs[2, j] ** 2)
        th_f = self.z[2, n]
        dx, dy = x[0, n] - self.z[0, n], x[1, n] - self.z[1, n]
        e_f = ca.vertcat(
            ca.cos(th_f) * dx + ca.sin(th_f) * dy,
            -ca.sin(th_f) * dx + ca.cos(th_f) * dy,
            ca.sin(x[2, n] - th_f),
        )
        cost += cfg.terminal_scale * ca.bilin(ca.DM(p_mat), e_f, e_f)
        opti.minimize(cost)
        opti.solver(
            "ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": cfg.tolerance}
        )
        self.opti, self.x, self.u, self.n = opti, x, u, n
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    def solve(self, par: dict[str, np.ndarray]) -> tuple[float, bool, np.ndarray]:
        """(wall ms, success, first input)."""
        o = self.opti
        o.set_value(self.x0, par["x0"])
        o.set_value(self.u_prev, par["u_prev"])
        o.set_value(self.z, par["z"].T)
        o.set_value(self.v, par["v"].T)
        o.set_value(self.dist, par["dist"])
        o.set_value(self.obs, par["obs"].T)
        if self._prev is not None:  # warm start: the previous solution shifted by one step
            xs, us = self._prev
            o.set_initial(self.x, np.hstack([xs[:, 1:], xs[:, -1:]]))
            o.set_initial(self.u, np.hstack([us[:, 1:], us[:, -1:]]))
        else:
            o.set_initial(self.x, par["z"].T)
            o.set_initial(self.u, par["v"].T)
        tic = time.perf_counter()
        try:
            sol = o.solve()
            ms = 1e3 * (time.perf_counter() - tic)
        except RuntimeError:  # opti.solve() raises on failure
            ms = 1e3 * (time.perf_counter() - tic)
            self._prev = None
            return ms, False, np.full(2, np.nan)
        xs, us = np.atleast_2d(sol.value(self.x)), np.atleast_2d(sol.value(self.u))
        self._prev = (xs, us)
        return ms, True, us[:, 0]


def stats(ms: list[float]) -> tuple[float, float, float]:
    a = np.asarray(ms)
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-static")
    ap.add_argument("--disturbance", default="d1")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="K=V")
    args = ap.parse_args()
    cfg = load_config(
        args.scenario,
        [
            'tracker.kind="nmpc"',
            'planner.kind="astar"',
            'plant.kind="kinematic"',
            f'disturbance.model="{args.disturbance}"',
            *args.overrides,
        ],
    )
    nav = build_navigator(cfg, args.seed)
    tracker: NMPCTracker = nav.tracker  # type: ignore[assignment]
    problem = tracker.problem
    dt = tracker.dt
    opti = OptiNMPC(cfg.tracker.nmpc, cfg.robot, dt, problem.P)
    ipopt = NMPCProblem(replace(cfg.tracker.nmpc, solver="ipopt"), cfg.robot, dt)
    rec: dict[str, list] = {"nmpc": [], "opti": [], "ipopt": [], "du_opti": [], "du_ipopt": []}
    fails = {"nmpc": 0, "opti": 0, "ipopt": 0}
    solve = problem.solve

    def solve_and_compare(p, guess):
        sol = solve(p, guess)  # the tracker's solve: it drives the robot
        rec["nmpc"].append(sol.solve_ms)
        fails["nmpc"] += not sol.ok
        ms, ok, u0 = opti.solve(problem.unpack(p))
        rec["opti"].append(ms)
        fails["opti"] += not ok
        if ok and sol.ok:
            rec["du_opti"].append(float(np.max(np.abs(u0 - sol.inputs[0]))))
        other = ipopt.solve(p, guess)
        rec["ipopt"].append(other.solve_ms)
        fails["ipopt"] += not other.ok
        if other.ok and sol.ok:
            rec["du_ipopt"].append(float(np.max(np.abs(other.inputs[0] - sol.inputs[0]))))
        return sol

    problem.solve = solve_and_compare  # type: ignore[method-assign]
    ep = run_episode(cfg, nav)
    load = os.getloadavg()
    print(
        f"{cfg.scenario.name}: kinematic, {args.disturbance}, seed {args.seed}, A* plan, "
        f"N = {problem.n}, dt = {dt:g} s, {len(rec['nmpc'])} steps, outcome {ep.outcome}"
    )
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    print(f"{'solver':28s} {'median':>8s} {'p99':>8s} {'max':>8s}  [ms]  failures")
    rows = (
        ("nmpc", f"NMPC nlpsol+{problem.solver_name}"),
        ("ipopt", "same nlpsol, ipopt"),
        ("opti", "plain Opti + ipopt"),
    )
    for key, label in rows:
        med, p99, mx = stats(rec[key])
        print(f"{label:28s} {med:8.3f} {p99:8.3f} {mx:8.3f}        {fails[key]}")
    med_n, p99_n, _ = stats(rec["nmpc"])
    med_o, p99_o, _ = stats(rec["opti"])
    print(f"ratio Opti / NMPC: median {med_o / med_n:.1f}x, p99 {p99_o / p99_n:.1f}x")
    for key, label in (("du_opti", "Opti"), ("du_ipopt", "nlpsol+ipopt")):
        if rec[key]:
            print(
                f"max |u0 - u0_nmpc| vs {label}: {max(rec[key]):.2e} (same problem, same optimum)"
            )
    print("targets: median <= 2 ms, p99 <= 10 ms, >= 2x faster than plain Opti + ipopt")


if __name__ == "__main__":
    main()
