"""A* on an occupancy grid inflated by the robot radius: the paper's baseline planner.

Cells whose clearance is below the robot radius are lethal; cells within the extra
``clearance`` margin are passable at a higher cost (like Nav2's inflation layer), so a robot
that drifted into the margin can still leave it. The grid path is shortcut by line of sight and
timed at the cruise speed. Failures are typed: `StartOccupied`, `GoalOccupied`, `NoValidPath`.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from mjnav.config import AStarConfig, RobotConfig
from mjnav.errors import GoalOccupied, NoValidPath, StartOccupied
from mjnav.planning import grid as grid_kernels
from mjnav.planning.base import make_plan, time_path
from mjnav.planning.grid import INFLATION_COST
from mjnav.types import Plan, Scene
from mjnav.world import Shape, clearance_grid

_SQRT2 = math.sqrt(2.0)
_MOVES = (
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, _SQRT2),
    (1, -1, _SQRT2),
    (-1, 1, _SQRT2),
    (-1, -1, _SQRT2),
)
SWEPT_COST = 30.0  # cost multiplier where a moving obstacle is heading, near the start [-]
ESCAPE_RADIUS = 0.5  # [m] beyond the margin around the start, swept cells stay passable


def astar_grid(
    cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]]:
    """8-connected A* on a (rows, cols) cost grid; ``inf`` marks a blocked cell: the plain
    Python reference of the compiled `mjnav.planning.grid.astar_cells`.

    A move costs its length times the cost of the cell entered. Octile heuristic (admissible
    since every cost is >= 1). Diagonal moves may not cut a blocked corner. Returns the
    (row, col) cells from start to goal; raises `NoValidPath`.
    """
    rows, cols = cost.shape
    flat = cost.ravel()
    gr, gc = goal
    g = np.full(rows * cols, np.inf)
    parent = np.full(rows * cols, -1, dtype=np.int64)
    closed = np.zeros(rows * cols, dtype=bool)
    s = start[0] * cols + start[1]
    goal_i = gr * cols + gc
    g[s] = 0.0
    heap = [(0.0, 0.0, s)]
    while heap:
        _, gs, i = heapq.heappop(heap)
        if closed[i]:
            continue
        closed[i] = True
        if i == goal_i:
            break
        r, c = divmod(i, cols)
        for dr, dc, step in _MOVES:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols):
                continue
            j = nr * cols + nc
            cj = flat[j]
            if cj == np.inf or closed[j]:
                continue
            if dr and dc and (flat[r * cols + nc] == np.inf or flat[nr * cols + c] == np.inf):
                continue
            ng = gs + step * cj
            if ng < g[j]:
                g[j] = ng
                parent[j] = i
                ddr, ddc = abs(nr - gr), abs(nc - gc)
                h = (ddr + ddc) + (_SQRT2 - 2.0) * min(ddr, ddc)
                heapq.heappush(heap, (ng + h, ng, j))
    if not closed[goal_i]:
        raise NoValidPath(f"no collision-free path from cell {start} to cell {goal}")
    path = [goal_i]
    while path[-1] != s:
        path.append(int(parent[path[-1]]))
    return [divmod(k, cols) for k in reversed(path)]


class AStarPlanner:
    """A* + line-of-sight smoothing + constant-speed timing, compiled (`mjnav.planning.grid`);
    `astar_grid` and `shortcut` below are the slow, obvious references it is tested on."""

    name = "astar"

    def __init__(self, cfg: AStarConfig, robot: RobotConfig, dt: float, max_range: float) -> None:
        self.cfg = cfg
        self.robot = robot
        self.dt = dt
        self.max_range = max_range
        grid_kernels.warm_up()  # compiled (or loaded from numba's cache) before the first plan
        # the grid of a scene with nothing but its distance field, for the next such scene
        self._static_grid: tuple[Any, tuple, tuple] | None = None

    def grid(
        self, scene: Scene, start: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(xs, ys, clearance, cost) of the scene: cell centres [m] and the A* cost grid.

        The static world's clearance is the scene's distance field (its nodes are these cell
        centres when the resolutions agree, else it is interpolated there); every other
        obstacle's shape lowers it where it could matter (within the soft margin). Where a
        moving obstacle is heading is blocked too, except near ``start``, where it is only
        expensive, so that a robot in an obstacle's way can still get out of it.

        A scene whose only obstacles are its distance field's (a field is immutable) gives
        copies of the grids of the last such scene with the same field and bounds: the same
        values, made once.
        """
        xmin, xmax, ymin, ymax = scene.bounds
        res = self.cfg.resolution
        field = scene.field
        shapes = scene.dynamic() if field is not None else scene.obstacles
        swept = self._swept(scene)
        static = field is not None and not shapes and not swept
        last = self._static_grid
        if static and last is not None and last[0] is field and last[1] == tuple(scene.bounds):
            return tuple(a.copy() for a in last[2])  # (writable: numba types read-only apart)
        xs = np.arange(xmin + res / 2, xmax, res)
        ys = np.arange(ymin + res / 2, ymax, res)
        margin = self.robot.radius + self.cfg.clearance
        reach = max(margin, self.robot.radius + self.robot.safety_margin + res * np.sqrt(0.5))
        if field is not None and field.res == res and field.shape == (len(ys), len(xs)):
            clearance = field.clearance_grid()
        elif field is not None:
            gx, gy = np.meshgrid(xs, ys)
            clearance = field.distance(gx, gy)
        else:
            clearance = clearance_grid(xs, ys, scene.bounds, ())
        lower(clearance, xs, ys, shapes, reach)
        cost = np.ones_like(clearance)
        if swept:
            in_way = np.full(clearance.shape, np.inf)
            lower(in_way, xs, ys, swept, margin)
            in_way = in_way < margin
            cost[in_way] = np.inf
            if start is not None:
                gx, gy = np.meshgrid(xs, ys)
                near = np.hypot(gx - start[0], gy - start[1]) < margin + ESCAPE_RADIUS
                cost[in_way & near] = SWEPT_COST
        cost = grid_kernels.inflated_cost(
            clearance,
            res,
            radius=self.robot.radius,
            safety_margin=self.robot.safety_margin,
            inflation=self.cfg.clearance,
            base=cost,
        )
        if static:
            self._static_grid = (field, tuple(scene.bounds), (xs, ys, clearance, cost))
            return xs.copy(), ys.copy(), clearance.copy(), cost.copy()
        return xs, ys, clearance, cost

    def _swept(self, scene: Scene) -> list[Shape]:
        """Copies of each moving obstacle along its velocity over ``sweep_moving`` seconds
        (a cheap space-time margin for a planner that sees a snapshot)."""
        shapes: list[Shape] = []
        if scene.velocities is None or self.cfg.sweep_moving <= 0:
            return shapes
        for sh, v in zip(scene.obstacles, scene.velocities, strict=True):
            if np.hypot(*v) < 1e-6:
                continue
            for tau in np.arange(0.25, self.cfg.sweep_moving + 1e-9, 0.25):
                shapes.append(replace(sh, cx=sh.cx + v[0] * tau, cy=sh.cy + v[1] * tau))
        return shapes

    def path(self, pose: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray, int]:
        """[m] (k, 2) the shortcut grid path from the pose to the target (the first point the
        pose, the last the target), the cost grid it was found on, and its cell count. Raises
        `StartOccupied`, `GoalOccupied` or `NoValidPath`."""
        res = self.cfg.resolution
        xs, ys, _, cost = self.grid(scene, pose[:2])

        def cell(p: np.ndarray) -> tuple[int, int]:
            c = int(np.clip(np.floor((p[0] - scene.bounds[0]) / res), 0, len(xs) - 1))
            r = int(np.clip(np.floor((p[1] - scene.bounds[2]) / res), 0, len(ys) - 1))
            return r, c

        s, goal = cell(pose[:2]), cell(scene.target)
        for label, p, c, exc in (
            ("start", pose[:2], s, StartOccupied),
            ("goal", scene.target, goal, GoalOccupied),
        ):
            if cost[c] < np.inf:
                continue
            true = float(scene.clearance(np.array([p[0]]), np.array([p[1]]))[0])
            if true < self.robot.radius:
                raise exc(
                    f"{label} ({p[0]:.2f}, {p[1]:.2f}) m is within the robot radius of an"
                    f" obstacle (clearance {true:.3f} m)"
                )
            cost[c] = INFLATION_COST  # clear itself, only its cell's margin is not: leave it
        cells = grid_kernels.astar_cells(cost, s, goal)
        pts = np.array([[xs[c], ys[r]] for r, c in cells])
        pts[0], pts[-1] = pose[:2], scene.target
        if self.cfg.smooth:
            pts = grid_kernels.shortcut_path(pts, cost, (scene.bounds[0], scene.bounds[2]), res)
        return pts, cost, len(cells)

    def plan(self, pose: np.ndarray, t: float, scene: Scene) -> Plan:
        t_start = time.perf_counter()
        pts, cost, n_cells = self.path(pose, scene)
        times, states, commands = time_path(
            pts, pose, t, self.cfg.cruise_speed, self.dt, self.robot.omega_max
        )
        wall = time.perf_counter() - t_start
        return make_plan(
            self.name,
            times,
            states,
            commands,
            scene,
            self.max_range,
            wall,
            grid_cells=int(cost.size),
            path_cells=n_cells,
        )


def lower(clearance: np.ndarray, xs, ys, shapes, reach: float) -> None:
    """Lower ``clearance`` (rows = ys) in place to each shape's signed distance, in the
    window of cells within ``reach`` [m] of it (beyond, only a larger value could result,
    and no cost depends on a clearance above ``reach``): compiled
    (`mjnav.planning.grid.lower_to_shapes`), the same values as `lower_reference`."""
    if not shapes:
        return
    cols = np.array([[sh.cx, sh.cy, sh.radius, sh.hx, sh.hy, sh.yaw] for sh in shapes], float)
    circle = np.array([sh.kind == "circle" for sh in shapes], dtype=np.bool_)
    xs, ys = np.ascontiguousarray(xs, float), np.ascontiguousarray(ys, float)
    columns = [np.ascontiguousarray(c) for c in cols.T]
    grid_kernels.lower_to_shapes(clearance, xs, ys, circle, *columns, reach)


def lower_reference(clearance: np.ndarray, xs, ys, shapes, reach: float) -> None:
    """`lower` in NumPy, shape by shape through `mjnav.world.Shape.signed_distance` (the slow
    reference)."""
    res_x = xs[1] - xs[0] if len(xs) > 1 else 1.0
    res_y = ys[1] - ys[0] if len(ys) > 1 else 1.0
    for sh in shapes:
        half = sh.radius if sh.kind == "circle" else float(np.hypot(sh.hx, sh.hy))
        lo_x, hi_x = sh.cx - half - reach, sh.cx + half + reach
        lo_y, hi_y = sh.cy - half - reach, sh.cy + half + reach
        j0 = max(int(np.floor((lo_x - xs[0]) / res_x)), 0)
        j1 = min(int(np.ceil((hi_x - xs[0]) / res_x)) + 1, len(xs))
        i0 = max(int(np.floor((lo_y - ys[0]) / res_y)), 0)
        i1 = min(int(np.ceil((hi_y - ys[0]) / res_y)) + 1, len(ys))
        if j0 >= j1 or i0 >= i1:
            continue
        gx, gy = np.meshgrid(xs[j0:j1], ys[i0:i1])
        window = clearance[i0:i1, j0:j1]
        np.minimum(window, sh.signed_distance(gx, gy), out=window)


def shortcut(pts: np.ndarray, cost_at, res: float) -> np.ndarray:
    """Greedy line-of-sight shortcut: keep a point only where the straight segment from the last
    kept point would enter a cell costlier than every cell of the original sub-path (the
    reference of the compiled `mjnav.planning.grid.shortcut_path`)."""
    out = [pts[0]]
    i = 0
    n = len(pts)
    while i < n - 1:
        j = n - 1
        while j > i + 1:
            limit = max(cost_at(p) for p in pts[i : j + 1])
            if _segment_ok(pts[i], pts[j], cost_at, res, limit):
                break
            j -= 1
        out.append(pts[j])
        i = j
    return np.array(out)


def _segment_ok(a: np.ndarray, b: np.ndarray, cost_at, res: float, limit: float) -> bool:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / (res / 2))) + 1)
    for s in np.linspace(0.0, 1.0, n):
        c = cost_at(a + s * (b - a))
        if c == np.inf or c > limit:
            return False
    return True
