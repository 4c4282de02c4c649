"""Two layers, as Nav2's planner and controller servers: a global route, the paper's planner on it.

The paper's RFNN is a local planner: eq. 53 shows it the target and the single nearest
obstacle, so behind a concave obstacle, down a corridor or through clutter no rollout finds
the way. `RoutedPlanner` gives it a global layer that does not change what it is:

1. **Route.** A* on the static distance field inflated for the footprint and the safety
   margin (`mjnav.planning.grid.route`, compiled; about 2 ms on a BARN world), from the pose
   to the target, made anew at every plan: Algorithm 1 plans again when the plan is blocked,
   when Delta leaves its bound or when the plan is renewed, so the route follows the map and
   the robot.
2. **Sub-goal** (`subgoal`). The farthest point of the route, within ``lookahead`` metres of
   path, that the robot sees in a straight line with its footprint at least ``safety_margin``
   clear of every static surface; the target itself when that is it.
3. **The paper's plan.** The RFNN plans its moving horizon toward the sub-goal: d_g and
   theta_g of eq. 53 are measured to it; the obstacles (static from the field, moving with
   their predicted motion) are as before. In a passage narrower than the RFNN's safety
   circle (robot radius + ``safe_clearance``) the circle is narrowed for this plan to the
   clearance the straight line to the sub-goal keeps (never below robot radius +
   ``safety_margin``), so that a passage the route has checked is not a threat.
4. **Renewal.** A plan toward a sub-goal carries ``renew_at``: the time it comes within
   ``renew_distance`` of the sub-goal, where the loop asks for the next plan (the RFNN slows
   down as it nears its goal; a pass-through point should not make the robot slow down).
   Its predicted measurements (eq. 53, the Delta of eq. 18) are against the real target, as
   the sensed ones are.

The plan is the RFNN's: ``planner = "rfnn"``, and its ``info`` says which sub-goal and
circle it planned for. When the RFNN fails, the loop's A* fallback plans as before and the
run's record says so.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from mjnav.config import RFNNConfig, RobotConfig
from mjnav.errors import NoValidPath
from mjnav.maps import DistanceField
from mjnav.measurement import measure_along
from mjnav.planning import grid
from mjnav.planning.rfnn.planner import RFNNPlanner
from mjnav.types import Plan, Scene

SIGHT_STEP = 0.05  # [m] spacing of the clearance samples along a line of sight
PATH_STEP = 0.1  # [m] spacing of the candidate sub-goals along the route


def segment_clearance(field: DistanceField, a: np.ndarray, b: np.ndarray) -> float:
    """[m] the least clearance (static obstacles and walls) along the segment a-b, sampled every
    `SIGHT_STEP` (the field is 1-Lipschitz: between samples it is at most half a step lower)."""
    n = max(2, int(np.ceil(np.hypot(*(b - a)) / SIGHT_STEP)) + 1)
    s = np.linspace(0.0, 1.0, n)
    pts = a[None] + s[:, None] * (b - a)[None]
    return float(np.min(field.distance(pts[:, 0], pts[:, 1])))


def along(path: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step`` metres along a polyline (its vertices included) and their path
    length from the first point: ((n, 2), (n,))."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.union1d(np.arange(0.0, cum[-1], step), cum)
    return np.column_stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])]), s


def subgoal(
    path: np.ndarray,
    field: DistanceField,
    lookahead: float,
    sight: float,
    floor: float,
    nearest: float = 0.5,
) -> tuple[np.ndarray, float, bool]:
    """The sub-goal on a route ``path`` (k, 2) that starts at the robot: the farthest point
    within ``lookahead`` of path length whose straight segment from the robot keeps clearance
    >= ``sight``; if none does, the farthest that keeps >= ``floor``; if none does either, the
    first point ``nearest`` [m] along. No sub-goal is nearer than ``nearest`` along the path
    except the route's end. Returns (point, the clearance its segment keeps, whether it is the
    route's end)."""
    pts, s = along(path, PATH_STEP)
    start = pts[0]
    end = len(pts) - 1
    inside = np.flatnonzero((s <= lookahead + 1e-9) & ((s >= nearest) | (np.arange(len(s)) == end)))
    best: tuple[int, float] | None = None
    fallback: tuple[int, float] | None = None
    for i in inside[::-1]:  # farthest first
        if i == 0:
            break
        c = segment_clearance(field, start, pts[i])
        if c >= sight:
            best = (int(i), c)
            break
        if fallback is None and c >= floor:
            fallback = (int(i), c)
    pick = best or fallback
    if pick is None:
        i = min(int(np.searchsorted(s, nearest)), end)
        pick = (i, segment_clearance(field, start, pts[i]))
    i, c = pick
    return pts[i].copy(), c, i == end


class RoutedPlanner:
    """The RFNN toward sub-goals on a global route (module doc); the `Planner` verb ``plan``."""

    name = "rfnn"

    def __init__(
        self, local: RFNNPlanner, cfg: RFNNConfig, robot: RobotConfig, max_range: float
    ) -> None:
        self.local, self.cfg, self.robot, self.max_range = local, cfg, robot, max_range
        grid.warm_up()

    def route(self, pose: np.ndarray, scene: Scene) -> np.ndarray:
        """[m] (k, 2) the route from the pose to the target on the static field."""
        if scene.field is None:
            raise NoValidPath("planner.rfnn.route = 'grid' needs the static world's field")
        return grid.route(
            scene.field,
            np.asarray(pose, dtype=float)[:2],
            np.asarray(scene.target, dtype=float),
            radius=self.robot.radius,
            safety_margin=self.robot.safety_margin,
        )

    def plan(self, pose: np.ndarray, t: float, scene: Scene) -> Plan:
        tic = time.perf_counter()
        pose = np.asarray(pose, dtype=float)
        path = self.route(pose, scene)
        route_s = time.perf_counter() - tic
        r, margin = self.robot.radius, self.robot.safety_margin
        goal, kept, final = subgoal(
            path,
            scene.field,
            self.cfg.lookahead,
            r + margin,
            r + 0.5 * margin,
            nearest=min(self.cfg.lookahead, 2.5 * self.cfg.terminal_radius),
        )
        circle = min(self.local.R0, max(kept - SIGHT_STEP, r + 0.5 * margin))
        target = np.asarray(scene.target, dtype=float)
        if final:
            goal = target
        plan = self.local.plan(pose, t, replace(scene, target=goal), R=circle)
        renew_at = None
        if not final and plan.steps > 0:
            d = np.hypot(*(plan.states[:, :2] - goal[None]).T)
            near = np.flatnonzero(d <= self.cfg.renew_distance)
            k = int(near[0]) if len(near) else plan.steps
            renew_at = float(plan.times[max(k, 1)])
        wall = time.perf_counter() - tic
        return replace(
            plan,
            measurements=measure_along(plan.states, scene, self.max_range),  # to the target
            wall_time_s=wall,
            renew_at=renew_at,
            info={
                **plan.info,
                "route": "grid",
                "route_length_m": float(np.hypot(*np.diff(path, axis=0).T).sum()),
                "route_wall_time_s": route_s,
                "subgoal_x": float(goal[0]),
                "subgoal_y": float(goal[1]),
                "subgoal_final": bool(final),
                "safety_circle_m": float(circle),
                "predicted_terminal_error_m": float(np.hypot(*(plan.states[-1, :2] - target))),
            },
        )
