"""`DistanceField` lookups compiled with numba, for kernels that query the field in scalar loops
(the RFNN rollout): the same bilinear arithmetic as `DistanceField.obstacle_distance`,
`obstacle_normal` and `distance`, tested against them."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def _cell(F, x, y):
    ny, nx = F.values.shape
    fx = (x - F.x0) / F.res
    fy = (y - F.y0) / F.res
    j = int(min(max(math.floor(fx), 0.0), max(nx - 2, 0)))
    i = int(min(max(math.floor(fy), 0.0), max(ny - 2, 0)))
    tx = min(max(fx - j, 0.0), 1.0) if nx > 1 else 0.0
    ty = min(max(fy - i, 0.0), 1.0) if ny > 1 else 0.0
    return i, j, tx, ty, min(1, ny - 1), min(1, nx - 1)


@njit(cache=True)
def field_label(F, x, y):
    """The nearest shape's index at (x, y): that of the nearest node (-1: none)."""
    ny, nx = F.values.shape
    j = int(min(max(math.floor((x - F.x0) / F.res + 0.5), 0.0), nx - 1))
    i = int(min(max(math.floor((y - F.y0) / F.res + 0.5), 0.0), ny - 1))
    return F.labels[i, j]


@njit(cache=True)
def wall_distance(F, x, y):
    """[m] distance to the arena's edge (negative outside)."""
    b = F.bounds
    return min(min(x - b[0], b[1] - x), min(y - b[2], b[3] - y))


@njit(cache=True)
def field_clearance(F, x, y):
    """[m] signed distance to the nearest surface, obstacles and walls."""
    return min(field_distance(F, x, y), wall_distance(F, x, y))


@njit(cache=True)
def field_distance(F, x, y):
    """[m] signed distance to the nearest obstacle of the field ``F`` (`FieldArrays`)."""
    i, j, tx, ty, di, dj = _cell(F, x, y)
    v = F.values
    a = v[i, j] * (1 - tx) + v[i, j + dj] * tx
    b = v[i + di, j] * (1 - tx) + v[i + di, j + dj] * tx
    return a * (1 - ty) + b * ty


@njit(cache=True)
def field_query(F, x, y):
    """(d, nx, ny): signed distance to the nearest obstacle and the unit outward normal (the
    gradient's direction; +x where it vanishes) at (x, y)."""
    i, j, tx, ty, di, dj = _cell(F, x, y)
    v = F.values
    a = v[i, j] * (1 - tx) + v[i, j + dj] * tx
    b = v[i + di, j] * (1 - tx) + v[i + di, j + dj] * tx
    d = a * (1 - ty) + b * ty
    g = F.grad
    out = [0.0, 0.0]
    for k in range(2):
        a = g[i, j, k] * (1 - tx) + g[i, j + dj, k] * tx
        b = g[i + di, j, k] * (1 - tx) + g[i + di, j + dj, k] * tx
        out[k] = a * (1 - ty) + b * ty
    n = math.hypot(out[0], out[1])
    if n > 1e-12:
        return d, out[0] / max(n, 1e-12), out[1] / max(n, 1e-12)
    return d, 1.0, 0.0
