"""Two layers, as Nav2's planner and controller servers: a global route, the paper's planner on it.

The paper's RFNN is a local planner: eq. 53 shows it the target and the single nearest
obstacle, so behind a concave obstacle, down a corridor or through clutter no rollout finds
the way. `RoutedPlanner` gives it a global layer that does not change what it is:

1. **Route.** The A* planner's path (`AStarPlanner.path`: the static distance field inflated
   for the footprint and the safety margin, moving obstacles where they are and where they are
   heading; compiled, about 2 ms on a BARN world), from the pose to the target, made anew at
   every plan: Algorithm 1 plans again when the plan is blocked,
   when Delta leaves its bound or when the plan is renewed, so the route follows the map and
   the robot.
2. **Sub-goal** (`subgoal`). The farthest point of the route, within ``lookahead`` metres of
   path, that the robot reaches in a straight line through no cell costlier than the route
   itself crosses on its way there (A*'s own shortcut rule on its cost grid, so the line keeps
   the inflation and the margin the route keeps: a doorway's middle); else the farthest it
   sees with the footprint ``safety_margin`` clear (`in_sight`); the target itself when that is
   it.
3. **The paper's plan.** The RFNN plans its moving horizon toward the sub-goal: d_g and
   theta_g of eq. 53 are measured to it; the obstacles (static from the field, moving with
   their predicted motion) are as before. In a passage narrower than the RFNN's safety
   circle (robot radius + ``safe_clearance``) the circle is narrowed for this plan to the
   clearance the straight line to the sub-goal keeps, but not below the clearance of the
   route's tightest point ahead (the passage itself; a robot already near a surface sees less
   from where it stands) nor below robot radius + ``safety_margin``, so that a passage the
   route has checked is not a threat. Where no rollout reaches the sub-goal with that circle,
   or the one that does wanders (takes more than `DETOUR` times `reference_time`, what the
   RFNN's own speed rule needs on the straight way there: in clutter the straight way to the
   sub-goal grazes one surface after another), the RFNN plans once more with the circle
   narrowed to no more than twice the margin, and the plan that arrives first is taken (its
   info says ``safety_circle_narrowed``); if that one wanders too the RFNN has failed
   (`RFNNPlanFailed`) and the loop's fallback plans. Among moving obstacles a slow plan may be
   waiting for one to pass: it is taken as it is.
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

import math
import time
from dataclasses import replace

import numpy as np

from mjnav.config import RFNNConfig, RobotConfig
from mjnav.errors import NoValidPath
from mjnav.maps import DistanceField
from mjnav.measurement import measure_along
from mjnav.planning.astar import AStarPlanner
from mjnav.planning.rfnn.planner import RFNNPlanFailed, RFNNPlanner
from mjnav.planning.route_kernels import scan_candidates
from mjnav.planning.route_kernels import warm_up as _warm_up_kernels
from mjnav.types import Plan, Scene, wrap_angle

SIGHT_STEP = 0.05  # [m] spacing of the clearance samples along a line of sight
PATH_STEP = 0.1  # [m] spacing of the candidate sub-goals along the route
DETOUR = 1.5  # [-] a plan slower than this times `reference_time` to its sub-goal wanders
MOVING_SPEED = 0.05  # [m/s] an obstacle this fast moves (a scan's fit of a still one is slower)


def segment_clearance(field: DistanceField, a: np.ndarray, b: np.ndarray) -> float:
    """[m] the least clearance (static obstacles and walls) along the segment a-b, sampled every
    `SIGHT_STEP` (the field is 1-Lipschitz: between samples it is at most half a step lower)."""
    return float(np.min(_sight_samples(field, a, b)[1]))


def _sight_samples(field: DistanceField, a: np.ndarray, b: np.ndarray):
    """(distance from ``a`` [m], clearance [m]) at samples every `SIGHT_STEP` along a-b."""
    n = max(2, int(np.ceil(np.hypot(*(b - a)) / SIGHT_STEP)) + 1)
    t = np.linspace(0.0, 1.0, n)
    pts = a[None] + t[:, None] * (b - a)[None]
    return t * float(np.hypot(*(b - a))), field.distance(pts[:, 0], pts[:, 1])


def in_sight(field: DistanceField, a: np.ndarray, b: np.ndarray, level: float):
    """Whether the segment a-b keeps clearance ``level`` [m], where a robot at ``a`` that is
    nearer than that to a surface may start from its own clearance and must gain it back as it
    goes (at most one metre per metre, as the field); and the least clearance along it (the
    plan's safety circle is sized on it)."""
    s, d = _sight_samples(field, a, b)
    ok = bool(np.all(d >= np.minimum(level, d[0] + s) - 1e-9))
    return ok, float(np.min(d))


def along(path: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step`` metres along a polyline (its vertices included) and their path
    length from the first point: ((n, 2), (n,))."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.union1d(np.arange(0.0, cum[-1], step), cum)
    return np.column_stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])]), s


def cost_at(cost: np.ndarray, origin: tuple[float, float], res: float, pts: np.ndarray):
    """The cost of the grid cells holding points (n, 2) (outside the grid: the nearest cell's)."""
    rows, cols = cost.shape
    j = np.clip(np.floor((pts[:, 0] - origin[0]) / res), 0, cols - 1).astype(int)
    i = np.clip(np.floor((pts[:, 1] - origin[1]) / res), 0, rows - 1).astype(int)
    return cost[i, j]


def _candidates(path: np.ndarray, field: DistanceField, lookahead: float, nearest: float,
                cost: np.ndarray | None, cost_res: float | None, sampled=None):  # fmt: skip
    """What both forms of `subgoal` search: the route's points every `PATH_STEP` and their path
    length (``sampled``, when the caller has them: `along(path, PATH_STEP)`), the indices within
    reach (farthest first), the cost grid's origin and cell, and the limit of the cost rule at
    each point (None without a cost grid)."""
    pts, s = along(path, PATH_STEP) if sampled is None else sampled
    end = len(pts) - 1
    inside = np.flatnonzero((s <= lookahead + 1e-9) & ((s >= nearest) | (np.arange(len(s)) == end)))
    origin = (field.bounds[0], field.bounds[2])
    res = field.res if cost_res is None else cost_res
    limit = None if cost is None else np.maximum.accumulate(cost_at(cost, origin, res, pts))
    return pts, s, inside[::-1], origin, res, limit


def _nearest_pick(field: DistanceField, pts: np.ndarray, s: np.ndarray, nearest: float,
                  floor: float) -> tuple[int, float]:  # fmt: skip
    """When no candidate passes: the first point ``nearest`` along, and its line's clearance."""
    i = min(int(np.searchsorted(s, nearest)), len(pts) - 1)
    return i, in_sight(field, pts[0], pts[i], floor)[1]


def subgoal(
    path: np.ndarray,
    field: DistanceField,
    lookahead: float,
    floor: float,
    nearest: float = 0.5,
    cost: np.ndarray | None = None,
    cost_res: float | None = None,
    sampled: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, float, bool]:
    """The sub-goal on a route ``path`` (k, 2) that starts at the robot: the farthest point
    within ``lookahead`` of path length whose straight segment from the robot enters no grid
    cell costlier than the costliest the route crosses on its way there (the A* cost grid
    ``cost`` of the route, cells of ``cost_res`` from the arena's corner: the shortcut rule of
    A*'s smoother, so the segment keeps the inflation the route keeps, e.g. a doorway's
    middle); without ``cost``, or
    if no point passes, the farthest `in_sight` at clearance ``floor``; if none is either, the
    first point ``nearest`` [m] along. No sub-goal is nearer than ``nearest`` along the path
    except the route's end. Returns (point, the least clearance along its segment, whether it
    is the route's end). ``sampled``: `along(path, PATH_STEP)`, when the caller has it.

    The candidates are tried in one compiled loop (`route_kernels.scan_candidates`); a field
    that is not a float64 `DistanceField` takes `subgoal_reference`, to which it is equal."""
    arrays = field._kernel_arrays() if type(field) is DistanceField else None
    if arrays is None or arrays.values.dtype != np.float64:
        return subgoal_reference(path, field, lookahead, floor, nearest, cost, cost_res, sampled)
    use_cost = cost is not None
    grid = np.ascontiguousarray(cost, dtype=float) if use_cost else np.zeros((1, 1))
    pts, s, order, origin, res, limit = _candidates(
        path, field, lookahead, nearest, grid if use_cost else None, cost_res, sampled
    )
    best, best_c, fallback, fallback_c = scan_candidates(
        arrays, np.ascontiguousarray(pts), np.ascontiguousarray(order, dtype=np.int64),
        float(pts[0, 0]), float(pts[0, 1]), use_cost, grid, float(origin[0]),
        float(origin[1]), float(res),
        np.ascontiguousarray(limit if use_cost else np.zeros(len(pts)), dtype=float),
        float(floor), SIGHT_STEP,
    )  # fmt: skip
    if best >= 0:
        i, c = best, best_c
    elif fallback >= 0:
        i, c = fallback, fallback_c
    else:
        i, c = _nearest_pick(field, pts, s, nearest, floor)
    return pts[i].copy(), float(c), i == len(pts) - 1


def subgoal_reference(
    path: np.ndarray,
    field: DistanceField,
    lookahead: float,
    floor: float,
    nearest: float = 0.5,
    cost: np.ndarray | None = None,
    cost_res: float | None = None,
    sampled: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, float, bool]:
    """`subgoal` in NumPy, candidate by candidate (the reference of its kernel)."""
    pts, s, order, origin, res, limit = _candidates(path, field, lookahead, nearest, cost,
                                                    cost_res, sampled)  # fmt: skip
    start = pts[0]
    best: tuple[int, float] | None = None
    fallback: tuple[int, float] | None = None
    for i in order:  # farthest first
        if i == 0:
            break
        if limit is not None:
            n = max(2, int(np.ceil(np.hypot(*(pts[i] - start)) / SIGHT_STEP)) + 1)
            seg = start[None] + np.linspace(0.0, 1.0, n)[:, None] * (pts[i] - start)[None]
            c_seg = cost_at(cost, origin, res, seg)
            if np.all(c_seg <= limit[i]) and np.isfinite(c_seg[1:]).all():
                best = (int(i), in_sight(field, start, pts[i], floor)[1])
                break
        if fallback is None:
            ok, c = in_sight(field, start, pts[i], floor)
            if ok:
                fallback = (int(i), c)
                if limit is None:
                    break
    i, c = best or fallback or _nearest_pick(field, pts, s, nearest, floor)
    return pts[i].copy(), c, i == len(pts) - 1


def _moving(scene: Scene) -> bool:
    """Whether an obstacle of the scene moves (faster than `MOVING_SPEED`)."""
    v = scene.dynamic_velocities()
    return v is not None and len(v) > 0 and bool(np.max(np.hypot(v[:, 0], v[:, 1])) > MOVING_SPEED)


def _duration(plan: Plan) -> float:
    return float(plan.times[-1] - plan.times[0])


def reference_time(way: float, turn: float, speed: float, turn_rate: float, end: float) -> float:
    """[s] how long the RFNN's own speed rule takes on a straight way of ``way`` [m] to a
    goal, after turning ``turn`` [rad] toward it at ``turn_rate``: the reference speed V =
    min(``speed``, turn_rate d_g / 2) (the planner's slow-down near its goal) until d_g =
    ``end`` (the terminal radius). Below V = speed, d_g decays exponentially at rate
    turn_rate / 2."""
    k = 0.5 * turn_rate
    knee = speed / k  # [m] where the slow-down begins
    t = abs(turn) / turn_rate
    if way > knee:
        t += (way - knee) / speed
        way = knee
    if way > end:
        t += math.log(way / end) / k
    return t


class RoutedPlanner:
    """The RFNN toward sub-goals on a global route (module doc); the `Planner` verb ``plan``."""

    name = "rfnn"

    def __init__(
        self,
        local: RFNNPlanner,
        astar: AStarPlanner,
        cfg: RFNNConfig,
        robot: RobotConfig,
        max_range: float,
    ) -> None:
        self.local, self.astar = local, astar
        self.cfg, self.robot, self.max_range = cfg, robot, max_range
        _warm_up_kernels()  # compiled (or loaded from numba's cache) before the first plan

    def route(self, pose: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
        """[m] (k, 2) the route from the pose to the target, and the A* cost grid it was
        planned on: the A* planner's own path (the static field inflated, moving obstacles
        where they are and, for ``planner.astar.sweep_moving`` seconds, where they are heading)."""
        if scene.field is None:
            raise NoValidPath("planner.rfnn.route = 'grid' needs the static world's field")
        path, cost, _ = self.astar.path(np.asarray(pose, dtype=float), scene)
        return path, cost

    def _plan_within(
        self,
        pose: np.ndarray,
        t: float,
        toward: Scene,
        circle: float,
        narrow: float,
        slowest: float,
        moving: bool,
    ) -> tuple[Plan, float, bool]:
        """The RFNN's plan toward ``toward.target`` with the safety ``circle``; where no rollout
        reaches it, or (unless ``moving``: a slow plan among moving obstacles may
        be waiting for one to pass) the plan takes longer than ``slowest`` [s], planned again
        with the ``narrow`` circle and the plan that arrives first taken. Returns (plan, its
        circle, whether that is the narrow one); raises `RFNNPlanFailed` when neither circle
        gives a plan."""
        try:
            plan = self.local.plan(pose, t, toward, R=circle)
        except RFNNPlanFailed:
            if narrow >= circle:
                raise
            plan = None
        narrowed = False
        if narrow < circle and (plan is None or (not moving and _duration(plan) > slowest)):
            try:
                other = self.local.plan(pose, t, toward, R=narrow)
            except RFNNPlanFailed:
                if plan is None:
                    raise
                other = None
            if other is not None and (plan is None or _duration(other) < _duration(plan)):
                plan, circle, narrowed = other, narrow, True
            self.local.previous = plan  # the warm start of the next plan: the one taken
        return plan, circle, narrowed

    def plan(self, pose: np.ndarray, t: float, scene: Scene) -> Plan:
        tic = time.perf_counter()
        pose = np.asarray(pose, dtype=float)
        path, cost = self.route(pose, scene)
        route_s = time.perf_counter() - tic
        r, margin = self.robot.radius, self.robot.safety_margin
        pts, s_along = sampled = along(path, PATH_STEP)  # (the sub-goal's candidates, too)
        goal, kept, final = subgoal(
            path,
            scene.field,
            self.cfg.lookahead,
            r + margin,
            nearest=min(self.cfg.lookahead, 2.5 * self.cfg.terminal_radius),
            cost=cost,
            cost_res=self.astar.cfg.resolution,
            sampled=sampled,
        )
        # the circle: what the line keeps (sampled every SIGHT_STEP of a 1-Lipschitz field: at
        # most half a step lower between), but not below what the route's tightest point ahead
        # (past the robot's own half metre) keeps, and never below the margin. The line starts
        # at the robot: one that a disturbance or the last plan has drawn toward a surface sees
        # less than the route keeps, and a circle sized on the line alone would draw each
        # renewed plan closer (paper-static, MuJoCo + LIDAR, d1, seed 19: 0.35 m, a plan 0.046 m
        # from the surface, then a collision)
        ahead = pts[(s_along <= self.cfg.lookahead + 1e-9) & (s_along >= min(0.5, s_along[-1]))]
        passage = float(np.min(scene.field.distance(ahead[:, 0], ahead[:, 1])))
        floor = max(r + margin, passage - 0.5 * SIGHT_STEP)
        circle = min(self.local.R0, max(kept - 0.5 * SIGHT_STEP, floor))
        # a second try, should the first plan fail or wander (`_plan_within`)
        narrow = min(circle, floor, r + 2.0 * margin)
        target = np.asarray(scene.target, dtype=float)
        if final:
            goal = target
        way = float(s_along[np.argmin(np.hypot(*(pts - goal[None]).T))])
        bearing = math.atan2(goal[1] - pose[1], goal[0] - pose[0])
        turn = float(wrap_angle(bearing - pose[2]))
        slowest = DETOUR * reference_time(
            way, turn, self.local.speed, self.local.w_max, self.cfg.terminal_radius
        )
        moving = _moving(scene)
        plan, circle, narrowed = self._plan_within(
            pose, t, replace(scene, target=goal), circle, narrow, slowest, moving
        )
        if not moving and _duration(plan) > slowest:  # with either circle
            raise RFNNPlanFailed(
                f"the RFNN's plan wanders: {_duration(plan):.1f} s to a sub-goal "
                f"{way:.2f} m along the route ({DETOUR} x {slowest / DETOUR:.1f} s at most)"
            )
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
                "safety_circle_narrowed": narrowed,
                "predicted_terminal_error_m": float(np.hypot(*(plan.states[-1, :2] - target))),
            },
        )
