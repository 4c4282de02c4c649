"""The tube NMPC tracker (section 3.2.1; section 4.2, eqs. 43-48) behind the `Tracker` verb:
each control step it builds the parameters of `mjnav.control.nmpc.problem.NMPCProblem` (the
initial state, the previous input, the reference states and commands over the horizon: the
plan interpolated at the NMPC step with `Plan.state_at` / `Plan.command_at`, the "tightened
Z, V" of section 3.2.1; the learned disturbance of `mjnav.control.ilc`; the nearest
obstacles), solves, and decides what is applied.

Obstacles. The static world (every circle, box and wall, ``static = "field"``): at each stage
k = 1..N the distance field, queried at the warm start's position p (at the pose when there is
no warm start that still describes the motion), gives the distance d to the nearest surface
and its normal n, and the stage keeps the half-plane ``n . x_k - (n . p - d)`` at least
robot.radius + robot.safety_margin short of a slack s_k (priced margin_weight (s^2 + 0.01 s))
and at least robot.radius + obstacle_margin always; linear, re-linearised every step, like one
SQP iteration per control period. The ``obstacles`` nearest of the other obstacles (moving,
detected in a scan) are circles (centre, radius plus the robot radius and
``obstacle_margin``) that constrain x_1..x_N, extrapolated along their velocity (measured from
the last two looks) over the horizon (``predict_obstacles``); unused slots sit 100 m away.
``static = "circles"`` puts the static circles among them instead (boxes as their bounding
circle, or skipped: ``boxes = "skip"``, no distance kept from boxes and walls at all).

Failure ladder (never raises out of `track`): a solution is applied only if the solver
reports success AND the largest violation of g and of the input bounds, computed here from the
returned point, is within ``violation_tol``; otherwise the last feasible solution's input for
this time is applied (event ``nmpc_fallback``); when that runs out, or after ``max_failures``
consecutive failures, the robot stops (``Control.brake``) and asks for a new plan
(``Control.replan``, event ``nmpc_safe_stop``), unless a moving obstacle, extrapolated along
its velocity from the last two looks, would reach a robot stopped there within the horizon:
then the evasive rung (`mjnav.control.evade`) applies the constant command of a fan that keeps
the footprint farthest from it and from the static world, and asks for a new plan (event
``nmpc_evade`` with its predicted clearance).

Errors: the solver's own (CasADi raises ``RuntimeError``) are a failed solve and take the
ladder. Anything else is a bug in mjnav: by default it still ends in a logged safe stop (the
robot never drives on after an exception), and with ``MJNAV_STRICT=1`` (`mjnav.errors.strict`,
set by the test suite) it is raised, so that a bug fails loudly instead of braking quietly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from enum import StrEnum
from typing import Any

import numpy as np

from mjnav.config import LearningConfig, NMPCConfig, RobotConfig
from mjnav.control import evade, kernels
from mjnav.control.ilc import IterativeLearner
from mjnav.control.nmpc.problem import N_DIST, OBS_ROW, NMPCProblem, Solution
from mjnav.errors import strict
from mjnav.maps.field import DistanceField
from mjnav.types import Control, Plan, wrap_angle
from mjnav.world import Shape

GUESS_NEAR = 0.1  # [m] a warm start whose first state is farther from the pose is not trusted
FLOOR_GAP = 0.002  # [m] a lowered hard floor stays this far below the robot's own clearance


def _f64(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (itself when it is one already)."""
    return np.ascontiguousarray(a, dtype=np.float64)


class Rung(StrEnum):
    """What the tracker applied this step: the rungs of the failure ladder."""

    SOLUTION = "solution"  # this step's solution
    FALLBACK = "fallback"  # the last feasible solution's input for this time
    EVADE = "evade"  # out of a moving obstacle's path: stopping there would be hit
    SAFE_STOP = "safe_stop"  # zero command, brake, replan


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

    ``obstacles(t)`` gives the obstacle shapes of the circle constraints (the loop hands a
    tracker only the pose and the plan); ``field`` is the static world's distance field, whose
    half-planes keep the footprint off every static surface (``static = "field"``). With truth
    sensing and ``static = "circles"`` ``obstacles`` is the world itself; with a field it is
    what the field does not cover (the moving obstacles, the ones a scan detected).
    """

    name = "nmpc"

    def __init__(
        self,
        cfg: NMPCConfig,
        learning: LearningConfig,
        robot: RobotConfig,
        control_period: float,
        obstacles: Callable[[float], Sequence[Shape]] | None = None,
        field: DistanceField | None = None,
    ) -> None:
        self.cfg, self.robot = cfg, robot
        self.period = control_period
        self.dt = cfg.dt if cfg.dt > 0 else control_period
        self.problem = NMPCProblem(cfg, robot, self.dt)
        kernels.warm_up()  # loaded from numba's cache now, not in the run's first steps
        # the learner sees one transition per control period, whatever the NMPC step
        self.learner = IterativeLearner(learning, control_period) if learning.enabled else None
        self.obstacles = obstacles if cfg.obstacles > 0 else None
        self.field = field if cfg.static == "field" else None
        self._keep_out = robot.radius + cfg.obstacle_margin
        self._last: Solution | None = None  # last applied (feasible) solution
        self._last_t = -math.inf  # [s] when it was computed
        self._guess: Solution | None = None
        self._failures = 0
        self._u_prev = np.zeros(2)  # [m/s, rad/s] last command the plant applied
        self._t_prev: float | None = None
        self._pose_prev: np.ndarray | None = None
        self._braked = False  # the last period was a brake: no disturbance acted, skip it
        self.strict = strict()  # errors that are not the solver's raise (tests)
        self._moving: tuple[Sequence[Shape], np.ndarray | None] = ((), None)
        self._floor_shift = 0.0  # [m] how far the surfaces were moved back (see _planes)

    def reset(self, plan: Plan) -> None:
        self._failures = 0

    # ------------------------------------------------------------------ helpers
    def _reference(self, t: float, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
        """The plan's states (N+1, 3) and commands (N, 2) at the NMPC steps from ``t``:
        compiled (`mjnav.control.kernels.horizon_reference`), equal to `_reference_numpy`."""
        n = self.cfg.horizon
        times, states, commands = plan.contiguous
        m = times.size
        if m < 2 or states.shape != (m, 3) or commands.shape != (m - 1, 2):
            return self._reference_numpy(t, plan)  # a plan of one state, or malformed: it says why
        z, v = np.empty((n + 1, 3)), np.empty((n, 2))
        kernels.horizon_reference(times, states, commands, t, self.dt, z, v)
        return z, v

    def _reference_numpy(self, t: float, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
        ts = t + self.dt * np.arange(self.cfg.horizon + 1)
        return plan.states_at(ts), plan.commands_at(ts[:-1])

    def _shifted(self, sol: Solution, t_sol: float, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``sol``'s trajectories re-timed to start at ``t`` (held at their ends): compiled
        (`mjnav.control.kernels.shifted_trajectories`), equal to `_shifted_reference`."""
        n = self.cfg.horizon
        xs, us = _f64(sol.states), _f64(sol.inputs)
        if xs.shape != (n + 1, 3) or us.shape != (n, 2):
            return self._shifted_reference(sol, t_sol, t)
        states, inputs = np.empty((n + 1, 3)), np.empty((n, 2))
        kernels.shifted_trajectories(xs, us, (t - t_sol) / self.dt, states, inputs)
        return states, inputs

    def _shifted_reference(
        self, sol: Solution, t_sol: float, t: float
    ) -> tuple[np.ndarray, np.ndarray]:
        n = self.cfg.horizon
        s = (t - t_sol) / self.dt + np.arange(n + 1)
        grid = np.arange(n + 1)
        states = np.column_stack([np.interp(s, grid, sol.states[:, i]) for i in range(3)])
        idx = np.clip(np.floor(s[:-1] + 1e-9).astype(int), 0, n - 1)
        return states, sol.inputs[idx]

    def _guess_vector(
        self, pose: np.ndarray, t: float, z: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, bool]:
        """The initial guess, and whether it is the shifted previous solution and still
        describes where the robot is (a warm start from a recent solve near the pose)."""
        warm = False
        if self.cfg.warm_start and self._guess is not None:
            states, inputs = self._shifted(self._guess, self._last_t, t)
            # the measured heading is wrapped; keep the guess on the same branch
            turn = float(pose[2] - states[0, 2])
            states[:, 2] += turn - wrap_angle(turn)
            fresh = t - self._last_t < self.cfg.horizon * self.dt - 1e-9
            near = np.hypot(states[0, 0] - pose[0], states[0, 1] - pose[1])
            warm = fresh and float(near) <= GUESS_NEAR
        else:
            states, inputs = z.copy(), v.copy()
            states[:, 2] = pose[2] + np.unwrap(wrap_angle(z[:, 2] - pose[2]))
        return self.problem.initial_guess(pose, self._u_prev, states, inputs), warm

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
        except Exception as exc:  # a bug: loud under MJNAV_STRICT, else a logged safe stop
            if self.strict:
                raise
            error = f"{type(exc).__name__}: {exc}"[:200]
            self._failures += 1
            self._last = None
            self._remember(pose, t, np.zeros(2), braked=True)
            return Control(
                np.zeros(2),
                {"status": "exception", "rung": Rung.SAFE_STOP, "error": error},
                brake=True,
                replan=True,
                events=({"event": "nmpc_safe_stop", "reason": "exception", "error": error},),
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
            seen = None
            if t > 0:  # velocity from the last two looks
                before = self.obstacles(max(t - self.period, 0.0))
                span = t - max(t - self.period, 0.0)
                if len(before) == len(shapes):  # else the scene changed: no velocity yet
                    seen = np.array(
                        [
                            [(a.cx - b.cx) / span, (a.cy - b.cy) / span]
                            for a, b in zip(shapes, before, strict=True)
                        ]
                    ).reshape(-1, 2)
            self._moving = (shapes, seen)  # for the evasive rung
            vel = seen if self.cfg.predict_obstacles else None
            obs = obstacle_rows(
                shapes, pose, self.cfg.obstacles, self._keep_out, self.cfg.boxes, vel
            )
        guess, warm = self._guess_vector(pose, t, z, v)
        lowered = self._floor_shift > 0.0
        planes = self._planes(guess, pose, warm) if self.field is not None else None
        if self._floor_shift > 0.0 and not lowered:
            events.append({"event": "nmpc_floor_lowered", "deficit_m": self._floor_shift})
        p = self.problem.params(pose, self._u_prev, z, v, dist, obs, planes)
        sol = self.problem.solve(p, guess)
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
            # [m] the most of robot.safety_margin the solution gives up at a stage
            "margin_slack": float(np.maximum.reduce(sol.slack))
            if sol.ok and sol.slack is not None
            else None,
            # [m] the solution's predicted positions over the horizon (x, y), for viewers
            "horizon": sol.states[:, :2].copy() if sol.ok else None,
            # [m] the most of the moving obstacles' soft keep-out it gives up at a stage
            "obstacle_slack": (
                float(np.maximum.reduce(sol.obstacle_slack))
                if sol.ok and sol.obstacle_slack is not None
                else None
            ),
        }
        if self.learner is not None:
            info.update(self.learner.info())
        brake = replan = False
        if sol.ok:
            self._failures = 0
            self._last, self._guess, self._last_t = sol, sol, t
            u = sol.inputs[0].copy()
            info["rung"] = Rung.SOLUTION
        else:
            self._failures += 1
            fallback = self._fallback_input(t)
            ev = {
                "verdict": sol.verdict,
                "status": sol.status,
                "violation": info["violation"],
                "failures": self._failures,
                "error": sol.error,
            }
            # a moving obstacle whose predicted path reaches a robot standing here: the fan's
            # command that keeps farthest from it, rather than the stale fallback input (it was
            # planned before the obstacle came) or a stop in its path
            out_of_way = self._escape(pose)
            if out_of_way is not None:
                u, clear = out_of_way
                replan = True
                self._last = self._guess = None  # no solution describes this motion
                info["rung"] = Rung.EVADE
                events.append({"event": "nmpc_evade", "predicted_clearance": clear, **ev})
            elif fallback is None or self._failures >= self.cfg.max_failures:
                u, brake, replan = np.zeros(2), True, True
                self._last = self._guess = None  # it assumed motion: not once the robot stopped
                info["rung"] = Rung.SAFE_STOP
                events.append({"event": "nmpc_safe_stop", **ev})
            else:
                u = fallback
                info["rung"] = Rung.FALLBACK
                events.append({"event": "nmpc_fallback", **ev})
        self._remember(pose, t, np.zeros(2) if brake else u, braked=brake)
        return Control(u, info, brake=brake, replan=replan, events=tuple(events))

    def _escape(self, pose: np.ndarray) -> tuple[np.ndarray, float] | None:
        """The evasive rung (`mjnav.control.evade`): a command out of a moving obstacle's
        predicted path when a robot stopped here would be in it; None when stopping is safe."""
        shapes, vel = self._moving
        keep = max(self.robot.safety_margin, self.cfg.obstacle_margin)
        steps = self.cfg.horizon
        if not evade.threatened(
            pose, shapes, vel, radius=self.robot.radius, keep=keep, dt=self.dt, steps=steps
        ):
            return None
        field = self.field if self.field is not None else None
        return evade.escape(
            pose,
            self._u_prev,
            shapes,
            vel,
            self.robot,
            dt=self.dt,
            steps=steps,
            field=field,
            accel=(self.cfg.accel_max, self.cfg.alpha_max),
        )

    def _planes(self, guess: np.ndarray, pose: np.ndarray, warm: bool) -> np.ndarray:
        """(N, 3) the static world's half-plane at each stage 1..N: at the guess's position
        p, the field gives the distance d to the nearest surface and its normal n; the surface
        point is p - d n, and the stage keeps ``n . x - (n . p - d)`` at least the margin.
        Without a warm start that still describes the robot's motion, every stage takes the
        pose's own half-plane (a stale guess could put one across the robot).

        A robot already nearer a surface than the hard floor (pushed there by a disturbance)
        would make every stage infeasible, the tracker would stop where it is, and stay there:
        the surfaces are then moved back by the deficit (plus `FLOOR_GAP`), so that staying is
        feasible and the soft margin draws the robot off; the shift is gone once it is clear."""
        n_st = self.problem.n
        if warm:
            px, py = self.problem.positions_of(guess)
        else:
            px, py = np.full(n_st, float(pose[0])), np.full(n_st, float(pose[1]))
        planes = np.empty((n_st, 3))
        self._floor_shift = kernels.half_planes(
            self.field._kernel_arrays(), self.field._shape_arrays(), px, py, pose,
            self.problem.hard + FLOOR_GAP, planes,
        )  # fmt: skip
        return planes

    def _planes_reference(self, guess: np.ndarray, pose: np.ndarray, warm: bool) -> np.ndarray:
        """`_planes` in NumPy (through `DistanceField.surface` and `distance`)."""
        n_st = self.problem.n
        if warm:
            pts = self.problem.states_of(guess)[1:, :2]
        else:
            pts = np.tile(np.asarray(pose, float)[:2], (n_st, 1))
        d, n = self.field.surface(pts[:, 0], pts[:, 1])  # the nearest shape's, or wall's
        here = float(
            self.field.distance(np.asarray(pose[:1], float), np.asarray(pose[1:2], float))[0]
        )
        self._floor_shift = max(0.0, self.problem.hard + FLOOR_GAP - here)
        return np.column_stack([n, np.sum(n * pts, axis=1) - d - self._floor_shift])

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
