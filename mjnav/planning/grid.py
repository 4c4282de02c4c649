"""Grid search compiled with numba: 8-connected A* on a cost grid, the line-of-sight shortcut of
its path, and `route`, the planner of a path through a `DistanceField`.

`astar_cells` is the same search as the reference `mjnav.planning.astar.astar_grid` (heapq):
the same moves, costs, octile heuristic and corner rule, and a binary heap ordered as Python
orders the reference's ``(f, g, index)`` tuples, so it expands the same cells in the same order
and returns the same path (a test checks it); `shortcut_path` is the reference
`mjnav.planning.astar.shortcut` with the same sampling of each segment, in compiled loops.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mjnav.errors import GoalOccupied, NoValidPath, StartOccupied

SQRT2 = math.sqrt(2.0)
INFLATION_COST = 8.0  # cost multiplier of a cell in the soft margin [-]
MARGIN_COST = 40.0  # cost multiplier of a cell closer than the safety margin [-]


@njit(cache=True)
def _before(fa, ga, ia, fb, gb, ib):
    """Python's order of the tuples (f, g, i): a < b."""
    if fa != fb:
        return fa < fb
    if ga != gb:
        return ga < gb
    return ia < ib


@njit(cache=True)
def _push(hf, hg, hi, n, f, g, i):
    k = n
    hf[k], hg[k], hi[k] = f, g, i
    while k > 0:
        parent = (k - 1) // 2
        if _before(hf[k], hg[k], hi[k], hf[parent], hg[parent], hi[parent]):
            hf[k], hf[parent] = hf[parent], hf[k]
            hg[k], hg[parent] = hg[parent], hg[k]
            hi[k], hi[parent] = hi[parent], hi[k]
            k = parent
        else:
            break
    return n + 1


@njit(cache=True)
def _pop(hf, hg, hi, n):
    f, g, i = hf[0], hg[0], hi[0]
    n -= 1
    hf[0], hg[0], hi[0] = hf[n], hg[n], hi[n]
    k = 0
    while True:
        left, right, best = 2 * k + 1, 2 * k + 2, k
        if left < n and _before(hf[left], hg[left], hi[left], hf[best], hg[best], hi[best]):
            best = left
        if right < n and _before(hf[right], hg[right], hi[right], hf[best], hg[best], hi[best]):
            best = right
        if best == k:
            break
        hf[k], hf[best] = hf[best], hf[k]
        hg[k], hg[best] = hg[best], hg[k]
        hi[k], hi[best] = hi[best], hi[k]
        k = best
    return f, g, i, n


@njit(cache=True)
def _search(cost, sr, sc, gr, gc):
    """Parent of every closed cell (-1 elsewhere) and whether the goal was reached."""
    rows, cols = cost.shape
    flat = cost.ravel()
    size = rows * cols
    g = np.full(size, np.inf)
    parent = np.full(size, -1, dtype=np.int64)
    closed = np.zeros(size, dtype=np.bool_)
    cap = 8 * size + 1  # every push follows an improvement: at most 8 per cell
    hf = np.empty(cap)
    hg = np.empty(cap)
    hi = np.empty(cap, dtype=np.int64)
    s = sr * cols + sc
    goal = gr * cols + gc
    g[s] = 0.0
    n = _push(hf, hg, hi, 0, 0.0, 0.0, s)
    drs = (1, -1, 0, 0, 1, 1, -1, -1)
    dcs = (0, 0, 1, -1, 1, -1, 1, -1)
    steps = (1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2)
    while n > 0:
        _, gs, i, n = _pop(hf, hg, hi, n)
        if closed[i]:
            continue
        closed[i] = True
        if i == goal:
            break
        r, c = i // cols, i % cols
        for m in range(8):
            dr, dc, step = drs[m], dcs[m], steps[m]
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols):
                continue
            j = nr * cols + nc
            cj = flat[j]
            if cj == np.inf or closed[j]:
                continue
            if (
                dr != 0
                and dc != 0
                and (flat[r * cols + nc] == np.inf or flat[nr * cols + c] == np.inf)
            ):
                continue
            ng = gs + step * cj
            if ng < g[j]:
                g[j] = ng
                parent[j] = i
                ddr, ddc = abs(nr - gr), abs(nc - gc)
                h = (ddr + ddc) + (SQRT2 - 2.0) * min(ddr, ddc)
                n = _push(hf, hg, hi, n, ng + h, ng, j)
    return parent, closed[goal]


def astar_cells(
    cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]]:
    """8-connected A* on a (rows, cols) cost grid (``inf``: blocked); the (row, col) cells from
    start to goal, as `mjnav.planning.astar.astar_grid`; raises `NoValidPath`."""
    cost = np.ascontiguousarray(cost, dtype=float)
    cols = cost.shape[1]
    parent, reached = _search(cost, int(start[0]), int(start[1]), int(goal[0]), int(goal[1]))
    if not reached:
        raise NoValidPath(f"no collision-free path from cell {start} to cell {goal}")
    s, k = start[0] * cols + start[1], goal[0] * cols + goal[1]
    path = [k]
    while path[-1] != s:
        path.append(int(parent[path[-1]]))
    return [divmod(k, cols) for k in reversed(path)]


@njit(cache=True)
def _cost_at(cost, x0, y0, res, px, py):
    rows, cols = cost.shape
    c = int(min(max(math.floor((px - x0) / res), 0), cols - 1))
    r = int(min(max(math.floor((py - y0) / res), 0), rows - 1))
    return cost[r, c]


@njit(cache=True)
def _segment_ok(cost, x0, y0, res, ax, ay, bx, by, limit):
    dx, dy = bx - ax, by - ay
    n = max(2, math.ceil(math.sqrt(dx * dx + dy * dy) / (res / 2)) + 1)
    step = 1.0 / (n - 1)
    for k in range(n):
        s = k * step if k < n - 1 else 1.0  # as np.linspace(0, 1, n)
        c = _cost_at(cost, x0, y0, res, ax + s * (bx - ax), ay + s * (by - ay))
        if c == np.inf or c > limit:
            return False
    return True


@njit(cache=True)
def _shortcut(pts, cost, x0, y0, res):
    n = len(pts)
    costs = np.empty(n)
    for k in range(n):
        costs[k] = _cost_at(cost, x0, y0, res, pts[k, 0], pts[k, 1])
    keep = [0]
    i = 0
    window = np.empty(n)
    while i < n - 1:
        window[i] = costs[i]  # window[j] = max(costs[i..j])
        for j in range(i + 1, n):
            window[j] = max(window[j - 1], costs[j])
        j = n - 1
        while j > i + 1:
            if _segment_ok(
                cost, x0, y0, res, pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], window[j]
            ):
                break
            j -= 1
        keep.append(j)
        i = j
    return np.array(keep)


def shortcut_path(
    pts: np.ndarray, cost: np.ndarray, origin: tuple[float, float], res: float
) -> np.ndarray:
    """Greedy line-of-sight shortcut of a path through a cost grid whose cell (0, 0) has its
    corner at ``origin``: keep a point only where the straight segment from the last kept
    point would enter a cell costlier than every cell of the original sub-path."""
    pts = np.ascontiguousarray(pts, dtype=float)
    keep = _shortcut(pts, np.ascontiguousarray(cost, dtype=float), origin[0], origin[1], res)
    return pts[keep]


def inflated_cost(
    clearance: np.ndarray,
    res: float,
    *,
    radius: float,
    safety_margin: float = 0.0,
    inflation: float = 0.15,
    base: np.ndarray | None = None,
) -> np.ndarray:
    """The A* cost of cells from their clearance [m] (on top of ``base``, default 1): lethal
    (``inf``) where any point within half a cell diagonal of the centre could be closer than
    ``radius`` (the clearance is 1-Lipschitz, so a path through passable cells keeps the
    footprint clear); at least ``MARGIN_COST`` where the footprint could come closer than
    ``safety_margin``; at least ``INFLATION_COST`` within the soft ``inflation`` margin (Nav2's
    inflation layer)."""
    cost = np.ones_like(clearance) if base is None else base
    soft = clearance < radius + inflation
    cost[soft] = np.maximum(cost[soft], INFLATION_COST)
    half_diagonal = res * np.sqrt(0.5)
    if safety_margin > 0:
        near = clearance < radius + safety_margin + half_diagonal
        cost[near] = np.maximum(cost[near], MARGIN_COST)
    cost[clearance < radius + half_diagonal] = np.inf
    return cost


def route(
    field,
    start: np.ndarray,
    goal: np.ndarray,
    *,
    radius: float,
    safety_margin: float = 0.0,
    inflation: float = 0.15,
) -> np.ndarray:
    """[m] (k, 2) a collision-free path from ``start`` to ``goal`` through a
    `mjnav.maps.DistanceField`: A* on its nodes inflated for a footprint of ``radius``
    (`inflated_cost`), shortcut by line of sight; the first point is ``start``, the last
    ``goal``. Raises `StartOccupied`, `GoalOccupied` or `NoValidPath`."""
    cost = inflated_cost(
        field.clearance_grid(),
        field.res,
        radius=radius,
        safety_margin=safety_margin,
        inflation=inflation,
    )
    origin = (field.bounds[0], field.bounds[2])
    rows, cols = cost.shape

    def cell(p) -> tuple[int, int]:
        c = int(np.clip(np.floor((p[0] - origin[0]) / field.res), 0, cols - 1))
        r = int(np.clip(np.floor((p[1] - origin[1]) / field.res), 0, rows - 1))
        return r, c

    start, goal = np.asarray(start, float)[:2], np.asarray(goal, float)[:2]
    s, g = cell(start), cell(goal)
    for label, p, c, exc in (("start", start, s, StartOccupied), ("goal", goal, g, GoalOccupied)):
        if cost[c] < np.inf:
            continue
        d = float(field.distance(p[0], p[1]))
        if d < radius:
            raise exc(
                f"{label} ({p[0]:.2f}, {p[1]:.2f}) m is within the robot radius of an obstacle "
                f"(clearance {d:.3f} m)"
            )
        cost[c] = INFLATION_COST  # clear itself, only its cell's margin is not: leave it
    xs, ys = field.nodes()
    pts = np.array([[xs[c], ys[r]] for r, c in astar_cells(cost, s, g)])
    pts[0], pts[-1] = start, goal
    return shortcut_path(pts, cost, origin, field.res)


@njit(cache=True)
def lower_to_shapes(clearance, xs, ys, circle, cx, cy, radius, hx, hy, yaw, reach):
    """Lower ``clearance`` (rows = ys, columns = xs) in place to each shape's signed
    distance, in the window of cells within ``reach`` [m] of it: the compiled
    `mjnav.planning.astar.lower_reference`, with `mjnav.world.Shape.signed_distance`'s
    arithmetic step by step (the same values to the bit; a test checks it)."""
    nx, ny = len(xs), len(ys)
    res_x = xs[1] - xs[0] if nx > 1 else 1.0
    res_y = ys[1] - ys[0] if ny > 1 else 1.0
    for k in range(len(cx)):
        half = radius[k] if circle[k] else math.hypot(hx[k], hy[k])
        lo_x, hi_x = cx[k] - half - reach, cx[k] + half + reach
        lo_y, hi_y = cy[k] - half - reach, cy[k] + half + reach
        j0 = max(math.floor((lo_x - xs[0]) / res_x), 0)
        j1 = min(math.ceil((hi_x - xs[0]) / res_x) + 1, nx)
        i0 = max(math.floor((lo_y - ys[0]) / res_y), 0)
        i1 = min(math.ceil((hi_y - ys[0]) / res_y) + 1, ny)
        c, s = math.cos(yaw[k]), math.sin(yaw[k])
        for i in range(i0, i1):
            for j in range(j0, j1):
                dx, dy = xs[j] - cx[k], ys[i] - cy[k]
                if circle[k]:
                    d = math.hypot(dx, dy) - radius[k]
                else:
                    lx, ly = c * dx + s * dy, -s * dx + c * dy
                    qx, qy = abs(lx) - hx[k], abs(ly) - hy[k]
                    d = math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
                if d < clearance[i, j]:
                    clearance[i, j] = d


def warm_up() -> None:
    """Compile the kernels (or load them from numba's cache) before a timed plan."""
    cost = np.ones((3, 3))
    one = np.zeros(1)
    lower_to_shapes(cost, np.arange(3.0), np.arange(3.0), np.ones(1, np.bool_), one, one, one,
                    one, one, one, 1.0)  # fmt: skip
    astar_cells(cost, (0, 0), (2, 2))
    shortcut_path(np.array([[0.5, 0.5], [1.5, 1.5], [2.5, 2.5]]), cost, (0.0, 0.0), 1.0)
