"""`DistanceField` lookups compiled with numba, for kernels that query the field in scalar loops
(the RFNN rollout): the same bilinear arithmetic as `DistanceField.obstacle_distance`,
`obstacle_normal` and `distance`, tested against them."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def _cell(F, x, y):
    ny, nx = F.values.shape
    fx = (x - F.x0) / F.res
    fy = (y - F.y0) / F.res
    j = int(min(max(math.floor(fx), 0.0), max(nx - 2, 0)))
    i = int(min(max(math.floor(fy), 0.0), max(ny - 2, 0)))
    tx = min(max(fx - j, 0.0), 1.0) if nx > 1 else 0.0
    ty = min(max(fy - i, 0.0), 1.0) if ny > 1 else 0.0
    return i, j, tx, ty, min(1, ny - 1), min(1, nx - 1)


@njit(cache=True, inline="always")
def field_label(F, x, y):
    """The nearest shape's index at (x, y): that of the nearest node (-1: none)."""
    ny, nx = F.values.shape
    j = int(min(max(math.floor((x - F.x0) / F.res + 0.5), 0.0), nx - 1))
    i = int(min(max(math.floor((y - F.y0) / F.res + 0.5), 0.0), ny - 1))
    return F.labels[i, j]


@njit(cache=True, inline="always")
def wall_distance(F, x, y):
    """[m] distance to the arena's edge (negative outside)."""
    b = F.bounds
    return min(min(x - b[0], b[1] - x), min(y - b[2], b[3] - y))


@njit(cache=True, inline="always")
def field_clearance(F, x, y):
    """[m] signed distance to the nearest surface, obstacles and walls."""
    return min(field_distance(F, x, y), wall_distance(F, x, y))


@njit(cache=True, inline="always")
def field_distance(F, x, y):
    """[m] signed distance to the nearest obstacle of the field ``F`` (`FieldArrays`)."""
    i, j, tx, ty, di, dj = _cell(F, x, y)
    v = F.values
    a = v[i, j] * (1 - tx) + v[i, j + dj] * tx
    b = v[i + di, j] * (1 - tx) + v[i + di, j + dj] * tx
    return a * (1 - ty) + b * ty


@njit(cache=True, inline="always")
def field_query(F, x, y):
    """(d, nx, ny): signed distance to the nearest obstacle and the unit outward normal (the
    gradient's direction; +x where it vanishes) at (x, y)."""
    i, j, tx, ty, di, dj = _cell(F, x, y)
    v = F.values
    a = v[i, j] * (1 - tx) + v[i, j + dj] * tx
    b = v[i + di, j] * (1 - tx) + v[i + di, j + dj] * tx
    d = a * (1 - ty) + b * ty
    g = F.grad
    a = g[i, j, 0] * (1 - tx) + g[i, j + dj, 0] * tx
    b = g[i + di, j, 0] * (1 - tx) + g[i + di, j + dj, 0] * tx
    g0 = a * (1 - ty) + b * ty
    a = g[i, j, 1] * (1 - tx) + g[i, j + dj, 1] * tx
    b = g[i + di, j, 1] * (1 - tx) + g[i + di, j + dj, 1] * tx
    g1 = a * (1 - ty) + b * ty
    n = math.hypot(g0, g1)
    if n > 1e-12:
        return d, g0 / max(n, 1e-12), g1 / max(n, 1e-12)
    return d, 1.0, 0.0


@njit(cache=True, inline="always")
def box_surface(dx, dy, c, s, hx, hy):
    """(d, nx, ny, sx, sy, corner) of a box with half extents (hx, hy), yaw (cos c, sin s),
    seen from the offset (dx, dy) to its centre: signed distance, unit outward normal (inside,
    the nearest face's), the quadrant's signs in the box frame, and whether the nearest
    surface point is a corner."""
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    qx, qy = abs(lx) - hx, abs(ly) - hy
    ox, oy = max(qx, 0.0), max(qy, 0.0)
    out = math.hypot(ox, oy)
    d = out + min(max(qx, qy), 0.0)
    sx = 1.0 if lx >= 0 else -1.0
    sy = 1.0 if ly >= 0 else -1.0
    if out <= 1e-12:
        if qx >= qy:
            nlx, nly = sx, 0.0
        else:
            nlx, nly = 0.0, sy
    else:
        so = max(out, 1e-12)
        nlx, nly = sx * ox / so, sy * oy / so
    return d, c * nlx - s * nly, s * nlx + c * nly, sx, sy, (ox > 0) and (oy > 0)


@njit(cache=True, inline="always")
def shape_surface(x, y, cx, cy, is_box, r, hx, hy, c, s):
    """(d, nx, ny): signed distance from (x, y) to one circle or box and the surface's unit
    outward normal there (`mjnav.world.Shape.surface`, one point)."""
    dx, dy = x - cx, y - cy
    if not is_box:
        dist = math.hypot(dx, dy)
        safe = max(dist, 1e-12)
        return dist - r, dx / safe, dy / safe
    d, nx, ny, _, _, _ = box_surface(dx, dy, c, s, hx, hy)
    return d, nx, ny


@njit(cache=True, inline="always")
def field_surfaces(F, S, px, py, d_out, n_out):
    """`DistanceField.surface` at the points (px, py) into ``d_out`` (n,) and ``n_out`` (n, 2):
    the labelled shape's exact surface where a node's label names one of the shapes ``S``
    (`ShapeArrays`), the field's value and gradient direction elsewhere, and the arena's wall
    where it is nearer (the first of x-min, x-max, y-min, y-max on a tie)."""
    b = F.bounds
    use_labels = S.c.shape[0] > 0
    for q in range(px.size):
        x, y = px[q], py[q]
        k = field_label(F, x, y) if use_labels else -1
        if k >= 0:
            d, nx, ny = shape_surface(x, y, S.c[k, 0], S.c[k, 1], S.is_box[k], S.r[k],
                                      S.h[k, 0], S.h[k, 1], S.cos[k], S.sin[k])  # fmt: skip
        else:
            d, nx, ny = field_query(F, x, y)
        walls = (x - b[0], b[1] - x, y - b[2], b[3] - y)
        w, wk = walls[0], 0
        for i in range(1, 4):
            if walls[i] < w:
                w, wk = walls[i], i
        if w < d:
            d = w
            nx = 1.0 if wk == 0 else (-1.0 if wk == 1 else 0.0)
            ny = 1.0 if wk == 2 else (-1.0 if wk == 3 else 0.0)
        d_out[q] = d
        n_out[q, 0] = nx
        n_out[q, 1] = ny


@njit(cache=True, inline="always")
def field_clearances(F, px, py, out):
    """`field_clearance` at every point (px, py) into ``out``."""
    for q in range(px.size):
        out[q] = field_clearance(F, px[q], py[q])
