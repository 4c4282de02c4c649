"""The RFNN motion planner: a rollout of the nominal model trained online by an EKF.

A plan is a rollout of the nominal model (eq. 4, the unicycle of eq. 52 at ``planner.dt``)
from the current estimate. At every rollout step ``k`` the network maps the measurement
``y_k = h(z_k)`` (eq. 53) to a command ``v_k`` (eqs. 6-11); the EKF (eqs. 12-15, 41) first
trains the weights so that the next state's *observation* ``o(z_{k+1})`` approaches a desired
``o_d``, then the trained network gives the command that is taken. ``S`` random initial weight
sets (eq. 42) are rolled out together; the shortest (eq. 5) of those that reach the target and
stay clear is the plan.

Observation design (the paper's largest gap; method notes, "RFNN planner")
-------------------------------------------------------------------------
The paper says only that the target constraint always enters (13) and the obstacle constraint
enters when an obstacle threatens. A desired value that no single step can reach (next-step
goal distance 0) makes the EKF stall, so every desired value here is one step can reach.
With ``p``, ``theta`` the position and heading, ``h_k = [cos theta_k, sin theta_k]``, ``dt``
the plan step, ``V`` the reference speed and ``W`` the reference turn rate:

row 0, progress (always):  o_0 = (p_{k+1} - p_k) . h_k   (the distance driven forward)
    o_d0 = min(V dt, d_g,k) max(cos(err_k), 0)
    Progress at the reference speed, slowed while the heading error ``err_k`` (to the goal, or
    to the avoidance heading) is large, so the robot turns before it drives, and never past the
    goal. (``d_g`` itself would ask for the impossible when the heading is wrong.)

row 1, heading: free:      o_1 = theta_g(z_{k+1})
    o_d1 = theta_g,k - clip(theta_g,k, -W dt, W dt)
    The bearing to the target turned toward zero at a reachable rate: the target constraint.
  threatened:              o_1 = theta_o(z_{k+1})
    o_d1 = theta_o,k + clip(wrap(theta_o* - theta_o,k), -W dt, W dt)
    theta_o* = side * asin(min(R / d_o,k, 1)),  R = robot radius + safe clearance
    Turn until the nearest obstacle point lies on the tangent of a circle of radius R around
    it: the shortest way past it (abeam, +-pi/2, when the robot is at R). ``side`` is the one
    whose tangent heading is closer to the target's direction, kept while the threat lasts.
    An obstacle *threatens* when its surface is within ``threat_distance`` of the footprint and
    the straight segment toward the target passes closer than R to it.

row 2, clearance (one-sided, active when the step would end closer than R):
                           o_2 = d_o(z_{k+1})
    o_d2 = min(R, d_o,k + V dt)
    Keep clearance, recovering at a reachable rate. A bearing-only avoidance term still grazes
    obstacles (method notes); this row is what keeps the footprint off them. Inactive rows do
    not enter the update (``ekf.ekf_update`` masks them).

The Jacobian ``O = d o / d a`` is analytic by the chain rule of eq. 38,
``(d o / d z_{k+1}) (d z_{k+1} / d v_k) (d v_k / d a)``, with the distances, bearings and
their gradients of ``geometry.py``; tests check it against finite differences.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mjnav.config import RFNNConfig, RobotConfig
from mjnav.errors import NoValidPath, PlannerTimedOut
from mjnav.planning.rfnn.ekf import ekf_update
from mjnav.planning.rfnn.geometry import SceneGeometry
from mjnav.planning.rfnn.network import N_OUT, N_RULES, RFNN
from mjnav.types import Plan, Scene, wrap_angle

N_W = N_RULES * N_OUT  # 32 weights
N_OBS = 3  # observation rows (masked when inactive)


class RFNNPlanFailed(NoValidPath):
    """No rollout reached the target clear of obstacles."""


@dataclass
class _Context:
    """What the observation of one step needs, fixed during the EKF updates of the step."""

    z: np.ndarray  # (S, 3) z_k
    y: np.ndarray  # (S, 4) y_k
    threat: np.ndarray  # (S,) bool
    desired: np.ndarray  # (S, 3) o_d
    clear_target: np.ndarray  # (S,) R
    tau: float  # [s] time of z_{k+1} since the plan's start (moving obstacles)


def _bearing_grad(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """d/dp of atan2(q - p), for fixed q (S, 2)."""
    d = q - p
    r2 = np.maximum(np.sum(d * d, axis=1), 1e-12)
    return np.stack([d[:, 1] / r2, -d[:, 0] / r2], axis=1)


class RFNNPlanner:
    name = "rfnn"

    def __init__(
        self,
        cfg: RFNNConfig,
        robot: RobotConfig,
        dt: float,
        max_range: float,
        rng: np.random.Generator,
    ) -> None:
        self.cfg = cfg
        self.robot = robot
        self.dt = dt
        self.max_range = max_range
        self.rng = rng
        self.net = RFNN(cfg)
        self.w_max = min(robot.omega_max, cfg.turn_rate)
        # the plan's command box lies inside the wheel-speed diamond |v| + b |w| <= limit
        self.v_max = min(robot.v_max, robot.wheel_speed_max - robot.half_track * self.w_max)
        if self.v_max <= 0:
            self.w_max = 0.5 * robot.wheel_speed_max / robot.half_track
            self.v_max = min(robot.v_max, 0.5 * robot.wheel_speed_max)
        self.speed = min(cfg.speed, self.v_max)
        self.R = robot.radius + cfg.safe_clearance

    # ------------------------------------------------------------------ measurement
    def measure(self, geo: SceneGeometry, target: np.ndarray, z: np.ndarray, tau: float):
        """y (S, 4) of eq. 53 for states ``z`` and the nearest-obstacle geometry."""
        d, n, anchor, anchored = geo.nearest(z[:, :2], tau)
        g = target[None] - z[:, :2]
        dg = np.hypot(g[:, 0], g[:, 1])
        thg = wrap_angle(np.arctan2(g[:, 1], g[:, 0]) - z[:, 2])
        far = ~np.isfinite(d) | (d > self.max_range)
        do = np.where(far, self.max_range, np.maximum(d, 0.0))
        tho = np.where(far, 0.0, wrap_angle(np.arctan2(-n[:, 1], -n[:, 0]) - z[:, 2]))
        y = np.stack([dg, np.atleast_1d(thg), do, np.atleast_1d(tho)], axis=1)
        return y, (n, anchor, anchored & ~far, far)

    # ------------------------------------------------------------------ observation
    def observe(
        self, ctx: _Context, z1: np.ndarray, geo: SceneGeometry, target: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """o (S, 3), d o / d z_{k+1} (S, 3, 3), mask (S, 3) for next states ``z1``."""
        S = z1.shape[0]
        y1, (n, anchor, anchored, far) = self.measure(geo, target, z1, ctx.tau)
        p0, th0 = ctx.z[:, :2], ctx.z[:, 2]
        h0 = np.stack([np.cos(th0), np.sin(th0)], axis=1)
        o = np.zeros((S, N_OBS))
        J = np.zeros((S, N_OBS, 3))
        # row 0: forward progress
        o[:, 0] = np.sum((z1[:, :2] - p0) * h0, axis=1)
        J[:, 0, :2] = h0
        # row 1: bearing to the target (free) or to the obstacle (threatened)
        gb = _bearing_grad(z1[:, :2], np.broadcast_to(target, (S, 2)))
        ob = np.where(anchored[:, None], _bearing_grad(z1[:, :2], anchor), 0.0)
        o[:, 1] = np.where(ctx.threat, y1[:, 3], y1[:, 1])
        J[:, 1, :2] = np.where(ctx.threat[:, None], ob, gb)
        J[:, 1, 2] = -1.0
        # row 2: clearance, one-sided
        o[:, 2] = y1[:, 2]
        J[:, 2, :2] = n
        mask = np.ones((S, N_OBS), dtype=bool)
        mask[:, 2] = (y1[:, 2] < ctx.clear_target) & ~far
        # the residual of a bearing is wrapped; make o_1 continuous around o_d1
        o[:, 1] = ctx.desired[:, 1] + wrap_angle(o[:, 1] - ctx.desired[:, 1])
        return o, J, mask

    def context(
        self,
        z: np.ndarray,
        y: np.ndarray,
        geo: SceneGeometry,
        target: np.ndarray,
        side: np.ndarray,
        tau: float,
    ) -> _Context:
        """Threat test and desired observations o_d for the step from ``z`` (see module doc)."""
        S = z.shape[0]
        dt, V, W, R = self.dt, self.speed, self.w_max, self.R
        dg, thg, do, tho = y.T
        threat = (do - self.robot.radius < self.cfg.threat_distance) & (do < self.max_range)
        if threat.any():
            # does the straight way to the target pass closer than R to an obstacle?
            look = np.minimum(dg, do + self.cfg.threat_distance + R)
            fr = np.linspace(0.0, 1.0, 12)[1:]
            u = (target[None] - z[:, :2]) / np.maximum(dg, 1e-9)[:, None]
            pts = z[None, :, :2] + (fr[:, None, None] * look[None, :, None]) * u[None]
            dd = geo.nearest(pts.reshape(-1, 2), tau)[0].reshape(len(fr), S)
            threat &= (dd < R).any(axis=0)
        # side: +1 keeps the obstacle on the left (turn right), -1 on the right
        new = threat & (side == 0)
        side[new] = np.where(wrap_angle(thg[new] - tho[new]) > 0, -1.0, 1.0)
        side[~threat] = 0.0
        t_star = side * np.arcsin(np.clip(R / np.maximum(do, 1e-9), 0.0, 1.0))
        err_obs = wrap_angle(tho - t_star)  # heading error of the avoidance heading
        err = np.where(threat, err_obs, thg)
        desired = np.zeros((S, N_OBS))
        desired[:, 0] = np.minimum(V * dt, dg) * np.maximum(np.cos(err), 0.0)
        desired[:, 1] = np.where(
            threat,
            tho + np.clip(wrap_angle(t_star - tho), -W * dt, W * dt),
            thg - np.clip(thg, -W * dt, W * dt),
        )
        desired[:, 2] = np.minimum(R, do + V * dt)
        return _Context(z, y, threat, desired, np.full(S, R), tau + dt)

    # ------------------------------------------------------------------ dynamics
    def command(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Network output -> command in the plan's box; the box's derivative mask."""
        v = np.clip(out, [0.0, -self.w_max], [self.v_max, self.w_max])
        inside = (out > [0.0, -self.w_max]) & (out < [self.v_max, self.w_max])
        return v, inside.astype(float)

    def step_model(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        """eq. 52 (eq. 4 with C' = 0)."""
        th = z[:, 2]
        return np.stack(
            [
                z[:, 0] + self.dt * v[:, 0] * np.cos(th),
                z[:, 1] + self.dt * v[:, 0] * np.sin(th),
                wrap_angle(th + self.dt * v[:, 1]),
            ],
            axis=1,
        )

    def model_jacobian(self, z: np.ndarray) -> np.ndarray:
        """d z_{k+1} / d v_k (S, 3, 2) of eq. 52."""
        S = z.shape[0]
        B = np.zeros((S, 3, 2))
        B[:, 0, 0] = self.dt * np.cos(z[:, 2])
        B[:, 1, 0] = self.dt * np.sin(z[:, 2])
        B[:, 2, 1] = self.dt
        return B

    def observation_jacobian(
        self,
        ctx: _Context,
        a: np.ndarray,
        s3_prev: np.ndarray,
        geo: SceneGeometry,
        target: np.ndarray,
    ):
        """o, O = (d o / d a)^T as (S, 32, 3), mask, layers, command, next state."""
        layers = self.net.forward(ctx.y, a.reshape(-1, N_RULES, N_OUT), s3_prev)
        v, inside = self.command(layers.out)
        z1 = self.step_model(ctx.z, v)
        o, Jz, mask = self.observe(ctx, z1, geo, target)
        dv_da = self.net.output_jacobian(layers) * inside[:, :, None]  # (S, 2, 32)
        O = np.einsum("smz,szv,svw->swm", Jz, self.model_jacobian(ctx.z), dv_da)  # eq. 38
        return o, O, mask, layers, v, z1

    # ------------------------------------------------------------------ the plan
    def plan(self, pose: np.ndarray, t: float, scene: Scene) -> Plan:
        cfg = self.cfg
        tic = time.perf_counter()
        S = cfg.starts
        geo = SceneGeometry(scene, cfg.predict_moving)
        target = np.asarray(scene.target, dtype=float)
        a = self.rng.normal(0.0, cfg.init_scale, size=(S, N_W))  # eq. 42
        P = np.broadcast_to(cfg.p0 * np.eye(N_W), (S, N_W, N_W)).copy()
        z = np.broadcast_to(np.asarray(pose, float), (S, 3)).copy()
        y, _ = self.measure(geo, target, z, 0.0)
        s3 = self.net.forward(y, a.reshape(S, N_RULES, N_OUT), np.zeros((S, N_RULES))).s2
        side = np.zeros(S)
        active = np.ones(S, dtype=bool)
        reached = np.zeros(S, dtype=bool)
        collided = np.zeros(S, dtype=bool)
        states, commands, ys, weights = [z.copy()], [], [y.copy()], [a.copy()]
        tau = 0.0
        for _ in range(cfg.max_steps):
            reached |= active & (y[:, 0] <= cfg.terminal_radius)
            active &= ~reached
            if not active.any():
                break
            if time.perf_counter() - tic > cfg.time_budget:
                raise PlannerTimedOut(
                    f"RFNN plan took more than planner.rfnn.time_budget = {cfg.time_budget} s "
                    f"(eq. 17) after {len(commands)} steps"
                )
            ctx = self.context(z, y, geo, target, side, tau)
            for _ in range(cfg.updates_per_step):
                o, O, mask, *_ = self.observation_jacobian(ctx, a, s3, geo, target)
                mask &= active[:, None]
                a_new, P_new, _ = ekf_update(a, P, O, o - ctx.desired, mask, cfg.q_ekf)
                a = np.where(active[:, None], a_new, a)
                P = np.where(active[:, None, None], P_new, P)
            layers = self.net.forward(y, a.reshape(S, N_RULES, N_OUT), s3)
            v, _ = self.command(layers.out)
            z1 = self.step_model(z, v)
            v = np.where(active[:, None], v, 0.0)
            z = np.where(active[:, None], z1, z)
            s3 = np.where(active[:, None], layers.s3, s3)
            tau += self.dt
            hit = active & (geo.clearance(z[:, :2], tau) < self.robot.radius)
            collided |= hit
            active &= ~hit
            y, _ = self.measure(geo, target, z, tau)
            states.append(z.copy())
            commands.append(v.copy())
            ys.append(y.copy())
            weights.append(a.copy())
        reached |= active & (y[:, 0] <= cfg.terminal_radius)
        states_a, commands_a = np.array(states), np.array(commands)
        ys_a, weights_a = np.array(ys), np.array(weights)
        ok = reached & ~collided
        if not ok.any():
            why = (
                f"{int(collided.sum())} collided, {int((~reached & ~collided).sum())} ran out"
                f" of steps ({cfg.max_steps})"
            )
            raise RFNNPlanFailed(f"no RFNN rollout of {S} reached the target clear: {why}")
        lengths = np.full(S, np.inf)
        ends = np.zeros(S, dtype=int)
        for s in np.flatnonzero(ok):
            # steps of rollout s: until it reached the terminal radius
            n = int(np.argmax(ys_a[:, s, 0] <= cfg.terminal_radius))
            ends[s] = n
            seg = np.diff(states_a[: n + 1, s, :2], axis=0)
            lengths[s] = float(np.hypot(seg[:, 0], seg[:, 1]).sum())  # eq. 5
        best = int(np.argmin(lengths))
        n = ends[best]
        zs = states_a[: n + 1, best]
        wall = time.perf_counter() - tic
        terminal = float(np.hypot(*(zs[-1, :2] - target)))
        return Plan(
            times=t + self.dt * np.arange(n + 1),
            states=zs,
            commands=commands_a[:n, best],
            measurements=ys_a[: n + 1, best],
            planner=self.name,
            wall_time_s=wall,
            info={
                "predicted_distance_m": float(lengths[best]),
                "predicted_terminal_error_m": terminal,
                "starts": S,
                "starts_ok": int(ok.sum()),
                "starts_collided": int(collided.sum()),
                "best_start": best,
                "weights": weights_a[: n + 1, best],
            },
        )
