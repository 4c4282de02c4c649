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
    The nearest obstacle *threatens* when its surface is within ``threat_distance`` of the
    footprint and the straight segment toward the target passes closer than R to it (a farther
    obstacle on that segment threatens when it becomes the nearest).

row 2, clearance (one-sided, active when the step would end closer than R):
                           o_2 = d_o(z_{k+1})
    o_d2 = min(R, d_o,k + V dt max(cos theta_o,k, 0))
    Keep clearance, recovering at a reachable rate toward an obstacle ahead; one abeam or
    behind is held at the clearance it has (do not regress) rather than pushed away from,
    which made the plan sidestep and slow down along every surface it passed
    (``clearance_recovery = "ahead"``; ``"any"`` recovers toward every obstacle,
    o_d2 = min(R, d_o,k + V dt), mjnav's reading before M11 and the paper reading's). A
    bearing-only avoidance term still grazes obstacles (method notes); this row is what keeps
    the footprint off them. Inactive rows do not enter the update (``ekf.ekf_update`` masks them).

The network's input (``planner.rfnn.obstacle_input``). Eq. 53 gives the network the nearest
obstacle; in clutter that is often one beside the robot, not the one in the way. With
``"threat"`` (mjnav's reading, below) the network's d_o, theta_o are those of the obstacle the
step avoids (the threat test of row 1, moving obstacles along their predicted motion), the
nearest one's when none threatens; ``"nearest"`` is eq. 53 as printed. The plan's predicted y
(for the Delta of eq. 18) is eq. 53's in both, as the sensing measures it.

A plan's first step trains the initial weights (eq. 42) with ``first_updates`` EKF updates
(``updates_per_step`` at every later step): from fresh weights three updates leave the first
command at about half the reference speed, and a plan renewed every second would start slow
every second.

Two readings (``planner.rfnn.readings``, `mjnav.config.schema.READINGS`)
----------------------------------------------------------------------
Eight knobs hold where mjnav reads the paper otherwise than it prints: the firing (eq. 7), the
network's obstacle input (eq. 53), the first step's updates, eq. 11's headroom, the starts'
speeds and the warm start (eq. 42), eq. 5's tie, and the clearance row's recovery (row 2; the
paper prints no such row). ``"mjnav"`` is the navigator's reading (above, and the config's
docs); ``"paper"`` is each as printed, and the clearance row as mjnav read it before M11
(so that the paper's single layer is the planner Tables 2-4 had before M11). By default
(``"auto"``) the two-layer navigator (``route = "grid"``) takes mjnav's and the paper's single
layer (``route = "none"``) the paper's, so that ``route = "none"`` is the paper's planner, as
Tables 2-4 report it beside the paper's; a knob set by hand wins over either.

Two constants of the EKF and the moving horizon
-----------------------------------------------
``q_ekf`` is eq. 15's Q = q_ekf I, added to the covariance at every update. Without it P only
shrinks (every update takes information away) and the weights stop following the context a
few steps into a rollout; with P's start also near zero the EKF does nothing at all
(``p0 = 1e-12, q_ekf = 0``: the RFNN cannot plan, `tests/test_own_planner.py`). Its value 10
dates from the product firing of eq. 7, where smaller values let paper-static's rollouts
collide; with the normalised firing of M11 the value hardly matters there: q_ekf = 0.1, 1, 3,
10 and 30 each reach paper-static in 3 of 3 seeds with one plan of 8 clear starts and 184-186
control steps (``mjnav run paper-static --plant kinematic --seeds 3 --set
planner.rfnn.q_ekf=Q --set 'loop.fallback="none"' --set 'planner.rfnn.route="none"' --set
'planner.rfnn.readings="mjnav"'``). 10 is
kept so that the tables stay comparable across versions.

Eq. 17 asks that a plan take less time than the interval it plans for. That interval is not
fixed here (a plan lasts until Delta leaves its bound, it is blocked, renewed or runs out), so
the bound is a fixed budget, ``time_budget`` (0.5 s, five control periods at 10 Hz): a plan that
takes longer is a `PlannerTimedOut` failure and the loop's fallback plans. An adaptive bound
would need a forecast of the time to the next replan (e.g. the previous plans' lifetimes, or
the time to the renewal point of the route layer) and a planner that can stop early with the
best rollout so far; neither is built. Plans take 5-30 ms on the scenes here, far inside it.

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
from mjnav.planning.rfnn.ekf import ekf_update_factored
from mjnav.planning.rfnn.geometry import SceneGeometry
from mjnav.planning.rfnn.network import N_OUT, N_RULES, N_W, RFNN
from mjnav.types import Plan, Scene, wrap_angle

N_OBS = 3  # observation rows (masked when inactive)


class RFNNPlanFailed(NoValidPath):
    """No rollout reached the target clear of obstacles."""


@dataclass(frozen=True)
class Rollout:
    """Every start's rollout: arrays indexed [step, start, ...]."""

    states: np.ndarray  # (K+1, S, 3)
    commands: np.ndarray  # (K, S, 2)
    ys: np.ndarray  # (K+1, S, 4)
    weights: np.ndarray  # (K+1, S, 32)
    reached: np.ndarray  # (S,) bool
    collided: np.ndarray  # (S,) bool
    steps: np.ndarray  # (S,) steps each start took


@dataclass
class _Context:
    """What the observation of one step needs, fixed during the EKF updates of the step."""

    z: np.ndarray  # (S, 3) z_k
    y: np.ndarray  # (S, 4) the network's input at z_k: y_k, d_o and theta_o the threat's
    avoid: np.ndarray  # (S,) index of the threatening obstacle, -1 if none
    desired: np.ndarray  # (S, 3) o_d
    tau: float  # [s] time of z_{k+1} since the plan's start (moving obstacles)


def _bearing_grad(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """d/dp of atan2(q - p), for fixed q (S, 2)."""
    d = q - p
    r2 = np.maximum(np.sum(d * d, axis=1), 1e-12)
    return np.stack([d[:, 1] / r2, -d[:, 0] / r2], axis=1)


class RFNNPlanner:
    name = "rfnn"
    GROUP_PASSES = 3  # obstacles on a tangent merged into the avoided group, at most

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
        # each start's reference speed (eq. 42's starts differ in it, module doc)
        factors = np.resize(np.asarray(cfg.start_speeds, dtype=float), cfg.starts)
        self.speeds = self.speed * factors
        self.previous: Plan | None = None  # the last plan, for the warm start
        # eq. 11 bounds the output by 1/eta: that bound is the output constraint, so it is
        # mapped onto the plan's command limits (the command is clipped to them;
        # ours; the paper gives no units), with `output_headroom` beyond the box
        self.out_scale = (
            cfg.output_headroom * np.asarray(cfg.eta) * np.array([self.v_max, self.w_max])
        )
        self.R0 = robot.radius + cfg.safe_clearance
        self.R = self.R0  # this plan's safety circle (`plan`'s ``R``)
        if cfg.backend == "numba":
            warm_up()  # compile (or load from numba's cache) before the first plan

    # ------------------------------------------------------------------ measurement
    def measure(
        self, geo: SceneGeometry, target: np.ndarray, z: np.ndarray, tau: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """y (S, 4) of eq. 53 for states ``z``, and the index of the nearest obstacle."""
        near, index = geo.nearest(z[:, :2], tau, swept=False)
        g = target[None] - z[:, :2]
        dg = np.hypot(g[:, 0], g[:, 1])
        thg = wrap_angle(np.arctan2(g[:, 1], g[:, 0]) - z[:, 2])
        far = ~(near.d <= self.max_range)
        do = np.where(far, self.max_range, np.maximum(near.d, 0.0))
        tho = np.where(far, 0.0, wrap_angle(np.arctan2(-near.n[:, 1], -near.n[:, 0]) - z[:, 2]))
        return np.stack([dg, thg, do, tho], axis=1), np.where(far, -1, index)

    # ------------------------------------------------------------------ observation
    def observe(
        self, ctx: _Context, z1: np.ndarray, geo: SceneGeometry, target: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """o (S, 3), d o / d z_{k+1} (S, 3, 3), mask (S, 3) for next states ``z1``."""
        S = z1.shape[0]
        p1 = z1[:, :2]
        if geo.field is not None:  # the nearest from the field, the avoided one analytic
            near = geo.nearest(p1, ctx.tau)[0]
            avoid = geo.surface_rows(p1, ctx.avoid, ctx.tau)
        else:
            surf = geo.surfaces(p1, ctx.tau)
            near = (
                geo.pick(surf, np.argmin(surf.d, axis=1))
                if geo.n
                else geo.pick(surf, np.full(S, -1))
            )
            avoid = geo.pick(surf, ctx.avoid)
        p0, th0 = ctx.z[:, :2], ctx.z[:, 2]
        h0 = np.stack([np.cos(th0), np.sin(th0)], axis=1)
        o = np.zeros((S, N_OBS))
        J = np.zeros((S, N_OBS, 3))
        # row 0: forward progress
        o[:, 0] = np.sum((p1 - p0) * h0, axis=1)
        J[:, 0, :2] = h0
        # row 1: bearing to the target (free) or to the avoided obstacle (threatened)
        g = target[None] - p1
        th_g = np.arctan2(g[:, 1], g[:, 0]) - z1[:, 2]
        th_a = np.arctan2(-avoid.n[:, 1], -avoid.n[:, 0]) - z1[:, 2]
        threat = ctx.avoid >= 0
        o[:, 1] = np.where(threat, th_a, th_g)
        grad_g = _bearing_grad(p1, np.broadcast_to(target, (S, 2)))
        grad_a = np.where(avoid.anchored[:, None], _bearing_grad(p1, avoid.anchor), 0.0)
        J[:, 1, :2] = np.where(threat[:, None], grad_a, grad_g)
        J[:, 1, 2] = -1.0
        # the residual of a bearing is wrapped: put o_1 next to o_d1
        o[:, 1] = ctx.desired[:, 1] + wrap_angle(o[:, 1] - ctx.desired[:, 1])
        # row 2: clearance to the nearest obstacle, one-sided
        o[:, 2] = near.d
        J[:, 2, :2] = near.n
        mask = np.ones((S, N_OBS), dtype=bool)
        mask[:, 2] = near.d < self.R
        return o, J, mask

    def context(
        self,
        z: np.ndarray,
        y: np.ndarray,
        geo: SceneGeometry,
        target: np.ndarray,
        side: np.ndarray,
        side_of: np.ndarray,
        tau: float,
        coins: np.ndarray,
    ) -> _Context:
        """Threat test and desired observations o_d for the step from ``z`` (see module doc).

        ``side``/``side_of`` (S,) hold each start's chosen side and the obstacle it is for;
        updated in place.
        """
        S = z.shape[0]
        dt, W, R = self.dt, self.w_max, self.R
        dg, thg, do, tho = y.T
        speeds = np.resize(self.speeds, S)  # start s's reference speed
        V = np.minimum(speeds, 0.5 * W * dg)  # turning radius <= d_g / 2 near the goal
        reach = self.cfg.threat_distance + self.robot.radius + R
        avoid = geo.first_blocking(z[:, :2], target, np.minimum(dg, reach + R), R, tau)
        surf = geo.surface_rows(z[:, :2], avoid, tau)
        avoid = np.where(surf.d - self.robot.radius < self.cfg.threat_distance, avoid, -1)
        threat = avoid >= 0
        tha = wrap_angle(np.arctan2(-surf.n[:, 1], -surf.n[:, 0]) - z[:, 2])
        da = np.where(threat, surf.d, np.inf)
        # side: +1 keeps the obstacle on the left (turn right), -1 on the right
        new = threat & (side_of != avoid)
        if new.any():
            greedy = np.where(wrap_angle(thg - tha) > 0, -1.0, 1.0)
            explore = np.arange(S) >= (S + 1) // 2  # these starts pick a side at random
            coin = np.where(coins < 0.5, -1.0, 1.0)
            side[new] = np.where(explore, coin, greedy)[new]
        side_of[:] = avoid
        side[~threat] = 0.0
        t_star = side * np.arcsin(np.clip(R / np.maximum(da, 1e-9), 0.0, 1.0))
        # an obstacle on the chosen tangent joins the one avoided: go round both on that side
        for _ in range(self.GROUP_PASSES):
            heading = z[:, 2] + tha - t_star
            ahead = z[:, :2] + reach * np.stack([np.cos(heading), np.sin(heading)], axis=1)
            other = geo.first_blocking(z[:, :2], ahead, np.full(S, reach), R, tau, exclude=avoid)
            join = threat & (other >= 0)
            if not join.any():
                break
            surf_o = geo.surface_rows(z[:, :2], other, tau)
            tha = np.where(
                join, wrap_angle(np.arctan2(-surf_o.n[:, 1], -surf_o.n[:, 0]) - z[:, 2]), tha
            )
            da = np.where(join, surf_o.d, da)
            avoid = np.where(join, other, avoid)
            t_star = side * np.arcsin(np.clip(R / np.maximum(da, 1e-9), 0.0, 1.0))
        err = np.where(threat, wrap_angle(tha - t_star), thg)
        desired = np.zeros((S, N_OBS))
        desired[:, 0] = np.minimum(V * dt, dg) * np.maximum(np.cos(err), 0.0)
        desired[:, 1] = np.where(
            threat,
            tha + np.clip(wrap_angle(t_star - tha), -W * dt, W * dt),
            thg - np.clip(thg, -W * dt, W * dt),
        )
        ahead = 1.0 if self.cfg.clearance_recovery == "any" else np.maximum(np.cos(tho), 0.0)
        desired[:, 2] = np.minimum(R, do + speeds * dt * ahead)
        y_in = y.copy()  # the network's input: its d_o, theta_o the threatening obstacle's
        if self.cfg.obstacle_input == "threat":
            y_in[:, 2] = np.where(threat, np.clip(da, 0.0, self.max_range), y[:, 2])
            y_in[:, 3] = np.where(threat, tha, y[:, 3])
        return _Context(z, y_in, avoid, desired, tau + dt)

    # ------------------------------------------------------------------ dynamics
    def command(self, out: np.ndarray) -> np.ndarray:
        """Network output -> the command taken: clipped to the plan's box."""
        return np.clip(out, [0.0, -self.w_max], [self.v_max, self.w_max])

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

    def linearise(
        self,
        ctx: _Context,
        a: np.ndarray,
        s3_prev: np.ndarray,
        geo: SceneGeometry,
        target: np.ndarray,
    ):
        """o (S, 3), d o / d v (S, 3, 2), d v / d a (S, 2, 32), mask (S, 3) at weights ``a``.

        Trained on the network's own output: a clipped command has no gradient, and a network
        stuck beyond a limit would never come back; every o_d is reachable inside the limits,
        so the trained output ends inside them.
        """
        layers = self.net.forward(ctx.y, a.reshape(-1, N_RULES, N_OUT), s3_prev)
        z1 = self.step_model(ctx.z, self.out_scale * layers.out)
        o, Jz, mask = self.observe(ctx, z1, geo, target)
        Jv = Jz @ self.model_jacobian(ctx.z)  # (d o / d z_{k+1}) (d z_{k+1} / d v_k)
        G = self.out_scale[None, :, None] * self.net.output_jacobian(layers)
        return o, Jv, G, mask

    def observation_jacobian(
        self,
        ctx: _Context,
        a: np.ndarray,
        s3_prev: np.ndarray,
        geo: SceneGeometry,
        target: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """o (S, 3), O = d o^T / d a (S, 32, 3) of eqs. 16 and 38, mask (S, 3)."""
        o, Jv, G, mask = self.linearise(ctx, a, s3_prev, geo, target)
        return o, np.einsum("smv,svw->swm", Jv, G), mask

    # ------------------------------------------------------------------ the plan
    def step_limit(self, pose: np.ndarray, target: np.ndarray) -> int:
        """Longest rollout: ``max_steps``, and at most 4 times the straight line's steps."""
        straight = float(np.hypot(*(np.asarray(target) - pose[:2])))
        return int(min(self.cfg.max_steps, np.ceil(4.0 * straight / (self.speed * self.dt)) + 20))

    def rollout(
        self,
        pose: np.ndarray,
        scene: Scene,
        R: float | None = None,
        warm: np.ndarray | None = None,
    ) -> Rollout:
        """Roll out the ``starts`` weight sets (eq. 42) from ``pose``, training as they go;
        ``R`` [m]: the safety circle (default robot radius + ``safe_clearance``)."""
        cfg = self.cfg
        self.R = self.R0 if R is None else float(R)
        S = cfg.starts
        target = np.asarray(scene.target, dtype=float)
        pose = np.asarray(pose, dtype=float)
        K = self.step_limit(pose, target)
        a0 = self.rng.normal(0.0, cfg.init_scale, size=(S, N_W))  # eq. 42
        if warm is not None:  # start 0: the previous plan's trained weights, a prior
            a0[0] = warm
        coins = self.rng.random((K, S))  # side choices of the exploring starts
        if cfg.backend == "numba":
            return self._rollout_numba(pose, scene, target, a0, coins, K)
        return self._rollout_numpy(pose, scene, target, a0, coins, K)

    def _rollout_numba(self, pose, scene, target, a0, coins, K) -> Rollout:
        from mjnav.planning.rfnn.kernels.geometry import scene_arrays
        from mjnav.planning.rfnn.kernels.network import network_arrays
        from mjnav.planning.rfnn.kernels.rollout import RolloutParams, rollout_all, set_threads

        cfg, S = self.cfg, self.cfg.starts
        geo = SceneGeometry(scene, cfg.predict_moving, cfg.sweep_lead, cfg.sweep)
        params = RolloutParams(
            dt=self.dt,
            speed=self.speed,
            w_ref=self.w_max,
            R=self.R,
            radius=self.robot.radius,
            threat_distance=cfg.threat_distance,
            terminal_radius=cfg.terminal_radius,
            max_range=self.max_range,
            gamma=self.net.gamma,
            p0=cfg.p0,
            q=cfg.q_ekf,
            v_max=self.v_max,
            w_max=self.w_max,
            scale_v=float(self.out_scale[0]),
            scale_w=float(self.out_scale[1]),
            updates=int(cfg.updates_per_step),
            first_updates=int(cfg.first_updates),
            threat_input=cfg.obstacle_input == "threat",
            recover_any=cfg.clearance_recovery == "any",
        )
        bounds = np.asarray(scene.bounds, dtype=float)
        set_threads()  # fewer threads on a busy machine: the same result, sooner
        st, cm, yy, ww, steps, reached, collided = rollout_all(
            pose,
            target,
            a0,
            coins,
            (S + 1) // 2,
            self.speeds,
            scene_arrays(geo),
            bounds,
            params,
            network_arrays(self.net),
            K,
        )
        return Rollout(st, cm, yy, ww, reached, collided, steps)

    def _rollout_numpy(self, pose, scene, target, a0, coins, K) -> Rollout:
        """The batched NumPy reference of the rollout (`fast.rollout_one` is tested on it)."""
        cfg = self.cfg
        S = cfg.starts
        geo = SceneGeometry(scene, cfg.predict_moving, cfg.sweep_lead, cfg.sweep)
        a = a0.copy()
        P = np.broadcast_to(cfg.p0 * np.eye(N_W), (S, N_W, N_W)).copy()
        z = np.broadcast_to(pose, (S, 3)).copy()
        y, _ = self.measure(geo, target, z, 0.0)
        s3 = self.net.forward(y, a.reshape(S, N_RULES, N_OUT), np.zeros((S, N_RULES))).s2
        side = np.zeros(S)
        side_of = np.full(S, -1)
        active = np.ones(S, dtype=bool)
        reached = np.zeros(S, dtype=bool)
        collided = np.zeros(S, dtype=bool)
        steps = np.zeros(S, dtype=int)
        states: list[np.ndarray] = [z.copy()]
        commands: list[np.ndarray] = []
        ys, weights = [y.copy()], [a.copy()]
        tau = 0.0
        for k in range(K):
            reached |= active & (y[:, 0] <= cfg.terminal_radius)
            active &= ~reached
            if not active.any():
                break
            ctx = self.context(z, y, geo, target, side, side_of, tau, coins[k])
            for _ in range(cfg.first_updates if k == 0 else cfg.updates_per_step):
                o, Jv, G, mask = self.linearise(ctx, a, s3, geo, target)
                mask &= active[:, None]
                a_new, P_new, _ = ekf_update_factored(a, P, G, Jv, o - ctx.desired, mask, cfg.q_ekf)
                a = np.where(active[:, None], a_new, a)
                P = np.where(active[:, None, None], P_new, P)
            layers = self.net.forward(ctx.y, a.reshape(S, N_RULES, N_OUT), s3)
            v = self.command(self.out_scale * layers.out)
            z1 = self.step_model(z, v)
            v = np.where(active[:, None], v, 0.0)
            z = np.where(active[:, None], z1, z)
            s3 = np.where(active[:, None], layers.s3, s3)
            steps[active] = k + 1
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
        return Rollout(
            np.array(states),
            np.array(commands).reshape(-1, S, 2),
            np.array(ys),
            np.array(weights),
            reached,
            collided,
            steps,
        )

    def warm_weights(self, t: float) -> np.ndarray | None:
        """The weights the previous plan had trained by time ``t`` (None without
        ``warm_start``, or when ``t`` lies outside the previous plan)."""
        prev = self.previous
        if not self.cfg.warm_start or prev is None or "weights" not in prev.info:
            return None
        if not prev.times[0] - 1e-9 <= t <= prev.t_end + 1e-9:
            return None
        k = int(np.clip(np.searchsorted(prev.times, t + 1e-9) - 1, 0, len(prev.times) - 1))
        return np.asarray(prev.info["weights"][k], dtype=float).copy()

    def plan(self, pose: np.ndarray, t: float, scene: Scene, *, R: float | None = None) -> Plan:
        """The shortest clear rollout toward ``scene.target`` (eq. 5); ``R`` [m] overrides the
        safety circle for this plan (the route layer narrows it in a passage it has checked)."""
        cfg = self.cfg
        tic = time.perf_counter()
        ro = self.rollout(pose, scene, R, self.warm_weights(t))
        elapsed = time.perf_counter() - tic
        if elapsed > cfg.time_budget:
            raise PlannerTimedOut(
                f"RFNN plan took {elapsed:.3f} s, more than planner.rfnn.time_budget = "
                f"{cfg.time_budget} s (eq. 17)"
            )
        S = cfg.starts
        target = np.asarray(scene.target, dtype=float)
        ok = ro.reached & ~ro.collided
        if not ok.any():
            why = (
                f"{int(ro.collided.sum())} collided, "
                f"{int((~ro.reached & ~ro.collided).sum())} ran out of steps "
                f"({self.step_limit(np.asarray(pose, float), np.asarray(scene.target, float))})"
            )
            raise RFNNPlanFailed(f"no RFNN rollout of {S} reached the target clear: {why}")
        lengths = np.full(S, np.inf)
        ends = np.zeros(S, dtype=int)
        # every step's length for every start at once (elementwise, the values np.diff and
        # np.hypot give one start at a time); each start's summed as a fresh contiguous
        # array of its own steps, as `np.sum` sums that start's alone
        d = ro.states[1:, :, :2] - ro.states[:-1, :, :2]
        step_lengths = np.hypot(d[..., 0], d[..., 1])  # (K, S)
        for s in np.flatnonzero(ok):
            n = int(ro.steps[s])
            ends[s] = n
            lengths[s] = float(np.ascontiguousarray(step_lengths[:n, s]).sum())  # eq. 5
        # eq. 5: the shortest; plans within `length_tolerance` of it are equal, and the one
        # that arrives first of those is taken (starts differ in their reference speed)
        tied = np.flatnonzero(lengths <= lengths.min() * (1.0 + cfg.length_tolerance))
        best = int(tied[np.argmin(ro.steps[tied])])
        n = ends[best]
        zs = ro.states[: n + 1, best]
        wall = time.perf_counter() - tic
        terminal = float(np.hypot(*(zs[-1, :2] - target)))
        self.previous = Plan(
            times=t + self.dt * np.arange(n + 1),
            states=zs,
            commands=ro.commands[:n, best],
            measurements=ro.ys[: n + 1, best],
            planner=self.name,
            wall_time_s=wall,
            info={
                "predicted_distance_m": float(lengths[best]),
                "predicted_terminal_error_m": terminal,
                "starts": S,
                "starts_ok": int(ok.sum()),
                "starts_collided": int(ro.collided.sum()),
                "best_start": best,
                "weights": ro.weights[: n + 1, best],
            },
        )
        return self.previous


_WARM = [False]


def warm_up() -> None:
    """Compile the numba rollout once per process (numba caches it on disk after the first
    time), so that no plan pays for compilation inside its time budget (eq. 17)."""
    if _WARM[0]:
        return
    from mjnav.config import RobotConfig
    from mjnav.world import Shape

    cfg = RFNNConfig(starts=2, max_steps=3, backend="numpy")
    planner = RFNNPlanner(cfg, RobotConfig(), 0.2, 10.0, np.random.default_rng(0))
    planner.cfg = RFNNConfig(starts=2, max_steps=3, backend="numba")
    scene = Scene(
        0.0,
        np.array([3.0, 0.0]),
        (Shape("circle", 1.5, 0.5, radius=0.3), Shape("box", 1.5, -1.0, hx=0.2, hy=0.2)),
        (-2.0, 5.0, -2.0, 2.0),
        np.zeros((2, 2)),
    )
    planner.rollout(np.zeros(3), scene)
    _WARM[0] = True
