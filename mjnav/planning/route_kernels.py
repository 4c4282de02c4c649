"""The route layer's sub-goal search compiled with numba (`mjnav.planning.route.subgoal`).

The search walks the route's candidate points farthest first and, for each, samples the
straight segment from the robot twice: on A*'s cost grid (the shortcut rule) and on the
distance field (`in_sight`). In Python each candidate cost two NumPy pipelines (about 0.2 ms;
a plan tried 10-20 candidates). `scan_candidates` is the same loop in one call, with each
sample computed by the operations NumPy performs on it, in the same order:

- ``np.linspace(0, 1, n)``: ``k * (1 / (n - 1))``, its last sample exactly 1 (NumPy's
  ``arange(n) * step + start`` with ``y[-1] = stop``);
- a segment's points ``a + t (b - a)``, its length ``hypot`` (libm's, as NumPy's);
- the cost cells of `route.cost_at` (floor, clip to the grid, truncate) and the field's
  clearance of `DistanceField.distance` (`mjnav.maps.kernels.field_clearance`).

`route.subgoal_reference` keeps the loop in NumPy; the tests hold the two to the bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mjnav.maps.kernels import field_clearance


@njit(cache=True, inline="always")
def _samples(dx: float, dy: float, step: float) -> tuple[int, float]:
    """(n, 1 / (n - 1)): how many samples `_sight_samples` takes on a segment (dx, dy)."""
    n = max(2, math.ceil(math.hypot(dx, dy) / step) + 1)
    return n, 1.0 / (n - 1)


@njit(cache=True)
def in_sight_kernel(F, ax: float, ay: float, bx: float, by: float, level: float, step: float):
    """`route.in_sight` of the segment a-b on the field ``F`` (`FieldArrays`): (whether it keeps
    ``level``, the least clearance along it)."""
    dx, dy = bx - ax, by - ay
    n, inc = _samples(dx, dy, step)
    length = math.hypot(dx, dy)
    ok, least, d0 = True, math.inf, 0.0
    for k in range(n):
        t = 1.0 if k == n - 1 else k * inc
        d = field_clearance(F, ax + t * dx, ay + t * dy)
        if k == 0:
            d0 = d
        if not math.isnan(least) and (k == 0 or d < least or math.isnan(d)):
            least = d  # (NumPy's min keeps a NaN; ``d >= ...`` is False for one)
        if not (d >= min(level, d0 + t * length) - 1e-9):
            ok = False
    return ok, least


@njit(cache=True)
def scan_candidates(F, pts, order, sx, sy, use_cost, cost, ox, oy, res, limit, floor, step):
    """The loop of `route.subgoal` over the candidate indices ``order`` (farthest first):
    (best index, its clearance, fallback index, its clearance), -1 for none. ``best``: the
    first whose segment from (sx, sy) enters no cost cell above ``limit`` at it (only with
    ``use_cost``); ``fallback``: the first `in_sight` at ``floor`` before it."""
    rows, cols = cost.shape
    best, best_c, fallback, fallback_c = -1, 0.0, -1, 0.0
    for q in range(order.size):
        i = order[q]
        if i == 0:
            break
        px, py = pts[i, 0], pts[i, 1]
        if use_cost:
            dx, dy = px - sx, py - sy
            n, inc = _samples(dx, dy, step)
            below, finite = True, True
            for k in range(n):
                t = 1.0 if k == n - 1 else k * inc
                x, y = sx + t * dx, sy + t * dy
                j = int(min(max(math.floor((x - ox) / res), 0.0), cols - 1.0))
                r = int(min(max(math.floor((y - oy) / res), 0.0), rows - 1.0))
                c = cost[r, j]
                if not (c <= limit[i]):
                    below = False
                if k > 0 and not math.isfinite(c):
                    finite = False
            if below and finite:
                best, best_c = i, in_sight_kernel(F, sx, sy, px, py, floor, step)[1]
                break
        if fallback < 0:
            ok, c = in_sight_kernel(F, sx, sy, px, py, floor, step)
            if ok:
                fallback, fallback_c = i, c
                if not use_cost:
                    break
    return best, best_c, fallback, fallback_c


def warm_up() -> None:
    """Load the kernels (numba caches them on disk) on the argument types `subgoal` passes,
    and the field's clearance lookup that the route layer's circle uses."""
    from mjnav.maps.field import DistanceField, warm_up_distance

    if scan_candidates.signatures:
        return
    field = DistanceField.from_shapes((0.0, 1.0, 0.0, 1.0), [], 0.5)
    z = np.zeros((2, 2))
    scan_candidates(field._kernel_arrays(), z, np.zeros(1, np.int64), 0.0, 0.0, True, z, 0.0,
                    0.0, 0.5, np.zeros(2), 0.1, 0.05)  # fmt: skip
    warm_up_distance(field)
