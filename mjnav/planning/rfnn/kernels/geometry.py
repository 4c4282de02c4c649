"""The RFNN planner's scene queries compiled with numba: the scalar twin of
`mjnav.planning.rfnn.geometry` (surface distance, normal and anchor of each obstacle, moving
ones extrapolated or swept; the nearest obstacle; the first obstacle on a segment; eq. 53's y;
the clearance with the arena walls).

A scene crosses into numba as a `SceneArrays` named tuple (arrays, scalars and the static
world's `FieldArrays`), built by `scene_arrays` from the NumPy `SceneGeometry`. With a field
the queries over all obstacles (`near_surface`, `clearance`, `first_blocking`) take the static
ones from it, as the NumPy reference does; `surface` of one given obstacle stays analytic.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mjnav.maps.field import FieldArrays
from mjnav.maps.kernels import box_surface, field_clearance, field_label, field_query

PI = math.pi
TWO_PI = 2.0 * math.pi


class SceneArrays(NamedTuple):
    """Obstacles of one plan's scene (n rows each), as the kernels read them."""

    c: np.ndarray  # [m] (n, 2) centres at the scene's time
    v: np.ndarray  # [m/s] (n, 2) velocities
    is_box: np.ndarray  # (n,) bool
    r: np.ndarray  # [m] (n,) circle radii
    h: np.ndarray  # [m] (n, 2) box half extents
    cos: np.ndarray  # (n,) cos of each box's yaw
    sin: np.ndarray  # (n,) sin of each box's yaw
    horizon: float  # [s] moving obstacles are extrapolated this long at most
    lead: float  # [s] a moving obstacle sweeps its capsule until this long after tau
    sweep: bool  # keep clear of the swept capsule (else of the extrapolated position)
    use_field: bool  # the static obstacles from the field below (else all analytic)
    static: np.ndarray  # (n,) bool: covered by the field
    dyn: np.ndarray  # (m,) int64: the obstacles queried one by one (all of them without)
    # the field, flat (numba's parallel loops take no nested tuples): the `FieldArrays`
    # fields, so the `mjnav.maps.kernels` lookups read a `SceneArrays` as they read those;
    # ``labels``: the scene index of each node's nearest static obstacle
    values: np.ndarray
    grad: np.ndarray
    x0: float
    y0: float
    res: float
    bounds: np.ndarray
    labels: np.ndarray


def scene_arrays(geo) -> SceneArrays:
    """`SceneArrays` of a `mjnav.planning.rfnn.geometry.SceneGeometry`."""
    if geo.field is not None:
        f = geo.field.arrays()
        field = f._replace(labels=np.ascontiguousarray(geo.labels, dtype=np.int64))
    else:  # a placeholder the kernels never read
        z = np.zeros((2, 2))
        field = FieldArrays(z, np.zeros((2, 2, 2)), 0.0, 0.0, 1.0, np.zeros(4),
                            np.full((2, 2), -1, np.int64))  # fmt: skip
    return SceneArrays(
        geo.c.astype(float),
        geo.v.astype(float),
        geo.is_box,
        geo.r.astype(float),
        geo.h.astype(float),
        geo.cos,
        geo.sin,
        float(geo.horizon),
        float(geo.lead),
        bool(geo.sweep),
        geo.field is not None,
        np.ascontiguousarray(geo.static, dtype=np.bool_),
        np.ascontiguousarray(geo.dyn, dtype=np.int64),
        *field,
    )


@njit(cache=True, inline="always")
def wrap_reference(a):
    """An angle wrapped into (-pi, pi]: ``pi - ((pi - a) % 2 pi)``, Python's float modulo
    (numba's is CPython's: fmod, moved onto the divisor's sign, +0 for a zero)."""
    return PI - ((PI - a) % TWO_PI)


@njit(cache=True, inline="always")
def wrap(a):
    """`wrap_reference` without the modulo where ``x = pi - a`` lies in [-2 pi, 4 pi) (every
    angle the rollout wraps: a difference of two angles in (-pi, pi], or one plus a step's
    turn). There fmod is exact and has at most one period to take off: x itself on [0, 2 pi),
    x + 2 pi on [-2 pi, 0) (fmod returns x, which the modulo moves onto the divisor's sign by
    that same rounded sum), x - 2 pi on [2 pi, 4 pi) (fmod's exact x - 2 pi, which the
    subtraction gives exactly: Sterbenz). A zero comes out +0 either way. Elsewhere (and for
    NaN) the modulo itself. The same bits (`tests/test_rfnn_kernels.py`), without numba's
    divmod (fmod, a division, a floor) on the common path."""
    x = PI - a
    if 0.0 <= x < TWO_PI:
        return PI - x
    if -TWO_PI <= x < 0.0:
        return PI - (x + TWO_PI)
    if TWO_PI <= x < 2.0 * TWO_PI:
        return PI - (x - TWO_PI)
    return PI - (x % TWO_PI)


@njit(cache=True, inline="always")
def _surface(
    px, py, j, tau, geo_c, geo_v, geo_box, geo_r, geo_h, geo_cos, geo_sin, horizon, lead, swept
):
    """(d, nx, ny, ax, ay, anchored) of obstacle j seen from (px, py) (see geometry.py)."""
    s = min(max(tau, 0.0), horizon)
    cx = geo_c[j, 0] + s * geo_v[j, 0]
    cy = geo_c[j, 1] + s * geo_v[j, 1]
    anchored = True
    if swept and not geo_box[j]:
        span = min(max(tau, 0.0) + lead, horizon)
        segx, segy = geo_v[j, 0] * span, geo_v[j, 1] * span
        L2 = segx * segx + segy * segy
        if L2 > 1e-12:
            t = ((px - geo_c[j, 0]) * segx + (py - geo_c[j, 1]) * segy) / max(L2, 1e-12)
            t = min(max(t, 0.0), 1.0)
            cx, cy = geo_c[j, 0] + t * segx, geo_c[j, 1] + t * segy
            anchored = not (0.0 < t < 1.0)
    dx, dy = px - cx, py - cy
    if not geo_box[j]:
        dist = math.hypot(dx, dy)
        sd = max(dist, 1e-12)
        return dist - geo_r[j], dx / sd, dy / sd, cx, cy, anchored
    c, sn = geo_cos[j], geo_sin[j]
    d, nx, ny, sx, sy, corner = box_surface(dx, dy, c, sn, geo_h[j, 0], geo_h[j, 1])
    axl, ayl = sx * geo_h[j, 0], sy * geo_h[j, 1]
    ax, ay = cx + c * axl - sn * ayl, cy + sn * axl + c * ayl
    return d, nx, ny, ax, ay, corner


@njit(cache=True, inline="always")
def surface(px, py, j, tau, G, swept=True):
    """(d, nx, ny, ax, ay, anchored) of obstacle j of the scene ``G`` (`SceneArrays`)."""
    return _surface(
        px,
        py,
        j,
        tau,
        G.c,
        G.v,
        G.is_box,
        G.r,
        G.h,
        G.cos,
        G.sin,
        G.horizon,
        G.lead,
        swept and G.sweep,
    )


@njit(cache=True, inline="always")
def near_surface(px, py, tau, G, swept=True):
    """(j, d, nx, ny) of the nearest obstacle: its index (-1: none), distance and normal;
    the static ones from the field (its label, value and normal), the others analytic."""
    best, bj, bnx, bny = np.inf, -1, 1.0, 0.0
    if G.use_field:  # which static obstacle: the field's label; its surface: exact
        bj = field_label(G, px, py)
        if bj >= 0:
            best, bnx, bny, _, _, _ = surface(px, py, bj, tau, G, swept)
        else:
            best, bnx, bny = field_query(G, px, py)
    for j in G.dyn:
        d, nx, ny, _, _, _ = surface(px, py, j, tau, G, swept)
        if d < best:
            best, bj, bnx, bny = d, j, nx, ny
    return bj, best, bnx, bny


@njit(cache=True)
def first_blocking(px, py, gx, gy, reach, R, tau, exclude, G):
    n = G.c.shape[0]
    if n == 0:
        return -1
    ux, uy = gx - px, gy - py
    L = max(math.hypot(ux, uy), 1e-9)
    ux, uy = ux / L, uy / L
    length = min(reach, L)
    samples = 16
    for k in range(1, samples):
        f = k * (1.0 / (samples - 1))  # as np.linspace(0, 1, samples)[k]
        qx, qy = px + f * length * ux, py + f * length * uy
        best, bj = np.inf, -1
        if G.use_field:  # the nearest static obstacle, if within R and not the excluded one
            lab = field_label(G, qx, qy)
            if lab >= 0 and lab != exclude:
                d = surface(qx, qy, lab, tau, G)[0]  # the labelled shape, exactly
                if d < R:
                    best, bj = d, lab
        for j in G.dyn:
            if j == exclude:
                continue
            d = surface(qx, qy, j, tau, G)[0]
            if d < R and d < best:
                best, bj = d, j
        if bj >= 0:
            return bj
    return -1


# [m] a bound on an obstacle's distance must clear R by this much before a sample is skipped:
# far more than the rounding of the few operations a distance or a sample point takes (about
# 1e-13 m at coordinates of 100 m), far less than any geometry here
BOUND_MARGIN = 1e-6


@njit(cache=True, inline="always")
def first_blocking_bounded(px, py, gx, gy, reach, R, tau, exclude, G, dwork, kwork):
    """`first_blocking`, the same answer from fewer surface evaluations: an obstacle's surface
    distance is 1-Lipschitz in the query point (a circle's, a swept circle's capsule's, a
    box's signed distance), and consecutive samples lie ``length / 15`` apart, so an obstacle
    found at distance d at sample k is farther than R at every sample k' with
    d - (k' - k) length / 15 > R + `BOUND_MARGIN`; there its distance cannot pass the test
    ``d < R``, and it is not evaluated. The labelled static obstacle is bounded while the
    label stays the same, each moving one (``G.dyn``) by its own last distance. ``dwork``
    (float) and ``kwork`` (int) hold at least ``len(G.dyn)`` entries."""
    n = G.c.shape[0]
    if n == 0:
        return -1
    ux, uy = gx - px, gy - py
    L = max(math.hypot(ux, uy), 1e-9)
    ux, uy = ux / L, uy / L
    length = min(reach, L)
    samples = 16
    step = length * (1.0 / (samples - 1))
    lim = R + BOUND_MARGIN
    m = G.dyn.shape[0]
    for jj in range(m):
        kwork[jj] = -1  # no bound yet
    last_lab, last_d, last_k = -1, 0.0, 0
    for k in range(1, samples):
        f = k * (1.0 / (samples - 1))  # as np.linspace(0, 1, samples)[k]
        qx, qy = px + f * length * ux, py + f * length * uy
        best, bj = np.inf, -1
        if G.use_field:  # the nearest static obstacle, if within R and not the excluded one
            lab = field_label(G, qx, qy)
            far = lab == last_lab and last_d - (k - last_k) * step > lim
            if lab >= 0 and lab != exclude and not far:
                d = surface(qx, qy, lab, tau, G)[0]  # the labelled shape, exactly
                last_lab, last_d, last_k = lab, d, k
                if d < R:
                    best, bj = d, lab
        for jj in range(m):
            j = G.dyn[jj]
            if j == exclude:
                continue
            if kwork[jj] >= 0 and dwork[jj] - (k - kwork[jj]) * step > lim:
                continue
            d = surface(qx, qy, j, tau, G)[0]
            dwork[jj], kwork[jj] = d, k
            if d < R and d < best:
                best, bj = d, j
        if bj >= 0:
            return bj
    return -1


@njit(cache=True)
def measure(z, tx, ty, tau, max_range, G):
    """eq. 53's y at the pose z toward the target (tx, ty)."""
    y = np.empty(4)
    measure_into(z, tx, ty, tau, max_range, G, y)
    return y


@njit(cache=True, inline="always")
def measure_into(z, tx, ty, tau, max_range, G, y):
    """`measure` into ``y`` (4,)."""
    px, py, th = z[0], z[1], z[2]
    gx, gy = tx - px, ty - py
    y[0] = math.hypot(gx, gy)
    y[1] = wrap(math.atan2(gy, gx) - th)
    j, d, nx, ny = near_surface(px, py, tau, G, False)
    if j < 0 or not d <= max_range:
        y[2], y[3] = max_range, 0.0
    else:
        y[2] = max(d, 0.0)
        y[3] = wrap(math.atan2(-ny, -nx) - th)


@njit(cache=True, inline="always")
def clearance(px, py, tau, bounds, G):
    """[m] to the nearest obstacle surface or wall (the static world from the field)."""
    if G.use_field:
        wall = field_clearance(G, px, py)
    else:
        wall = min(px - bounds[0], bounds[1] - px, py - bounds[2], bounds[3] - py)
    for j in G.dyn:
        d = surface(px, py, j, tau, G)[0]
        if d < wall:
            wall = d
    return wall


@njit(cache=True)
def step_queries(pts, G):
    """The geometry queries of one rollout step at each point (a benchmark's workload): the
    nearest obstacle before and after each of 3 EKF updates, a blocking test toward a goal
    3 m ahead, the clearance. Returns a checksum so that nothing is optimised away."""
    acc = 0.0
    for k in range(pts.shape[0]):
        px, py = pts[k, 0], pts[k, 1]
        for _ in range(4):
            acc += near_surface(px, py, 0.0, G, True)[1]
        acc += first_blocking(px, py, px + 3.0, py, 3.0, 0.45, 0.0, -1, G)
        acc += clearance(px, py, 0.0, G.bounds, G)
    return acc
