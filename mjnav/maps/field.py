"""The static world as a signed Euclidean distance field: one geometry query that scales.

`DistanceField` holds, on a regular grid of nodes, the signed distance [m] from each node to
the nearest static obstacle surface (every static circle and rotated box; negative inside)
and its gradient; the arena's walls are four planes, folded in exactly at every query
(`distance`, `normal`, `clearance_grid`), so that eq. 53's nearest *obstacle* (walls are not
obstacles there) and the clearance (walls included) come from one object. A query between
nodes is a bilinear interpolation, so it costs the same whatever the number of obstacles; the
arrays go to numba kernels as a `FieldArrays` named tuple (`mjnav.maps.kernels`).

Nodes sit at the centres of the arena's cells: node (i, j) is at
``(xmin + (j + 0.5) res, ymin + (i + 0.5) res)``, rows along y, columns along x, the same cells
as the A* grid of the same resolution. Built from shapes (`from_shapes`), the node values are
the exact analytic signed distances; built from an occupancy mask (`from_mask`, a map the
robot made), they come from an exact Euclidean distance transform of the mask and of its
complement (``scipy.ndimage.distance_transform_edt``), from cell centre to the nearest cell
edge of the other kind.

Between nodes the distance is within half a cell of the true one outside obstacles (the
distance is 1-Lipschitz and smooth away from the ridges between obstacles, where interpolation
errs low, on the safe side; inside, at a circle's centre, the bound is that of any 1-Lipschitz
function, res / sqrt(2)). The gradient is the central difference of the node values,
interpolated the same way; its direction is the outward normal of the nearest surface, and
``-normal`` points at it (theta_o of eq. 53).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from mjnav.world import Shape

FAR = 1.0e6  # [m] the distance where there is no obstacle at all


class FieldArrays(NamedTuple):
    """What a numba kernel reads of a `DistanceField`."""

    values: np.ndarray  # [m] (ny, nx) signed distance to the obstacles at the nodes
    grad: np.ndarray  # [-] (ny, nx, 2) its gradient (d/dx, d/dy)
    x0: float  # [m] x of column 0
    y0: float  # [m] y of row 0
    res: float  # [m] node spacing
    bounds: np.ndarray  # [m] (xmin, xmax, ymin, ymax): the walls
    labels: np.ndarray  # (ny, nx) int64: the nearest shape's index at each node (-1: none)


class ShapeArrays(NamedTuple):
    """A field's shapes as a numba kernel reads them (one row each)."""

    c: np.ndarray  # [m] (n, 2) centres
    is_box: np.ndarray  # (n,) bool
    r: np.ndarray  # [m] (n,) circle radii
    h: np.ndarray  # [m] (n, 2) box half extents
    cos: np.ndarray  # (n,) cos of each box's yaw
    sin: np.ndarray  # (n,) sin of each box's yaw

    @classmethod
    def of(cls, shapes: tuple[Shape, ...]) -> ShapeArrays:
        rows = np.zeros((len(shapes), 8))  # cx, cy, box, r, hx, hy, cos, sin
        for row, sh in zip(rows, shapes, strict=True):
            if sh.kind == "circle":
                row[:] = [sh.cx, sh.cy, 0.0, sh.radius, 0.0, 0.0, 1.0, 0.0]
            else:
                row[:] = [sh.cx, sh.cy, 1.0, 0.0, sh.hx, sh.hy, math.cos(sh.yaw), math.sin(sh.yaw)]
        return cls(
            np.ascontiguousarray(rows[:, 0:2]),
            rows[:, 2] > 0.5,
            np.ascontiguousarray(rows[:, 3]),
            np.ascontiguousarray(rows[:, 4:6]),
            np.ascontiguousarray(rows[:, 6]),
            np.ascontiguousarray(rows[:, 7]),
        )


@dataclass(frozen=True, eq=False)
class DistanceField:
    """Signed distance to the static world's surfaces on a grid (module docstring)."""

    values: np.ndarray  # [m] (ny, nx) to the obstacles (walls not included)
    grad: np.ndarray  # [-] (ny, nx, 2)
    x0: float  # [m] x of the first column's nodes
    y0: float  # [m] y of the first row's nodes
    res: float  # [m]
    bounds: tuple[float, float, float, float]  # [m] the arena it covers
    # (ny, nx) index of each node's nearest shape among those it was built from (-1: none,
    # or a field from a mask): which obstacle a planner is near, not only how near
    labels: np.ndarray | None = None
    shapes: tuple[Shape, ...] = ()  # the shapes it was built from (none from a mask)

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_shapes(
        cls,
        bounds: tuple[float, float, float, float],
        shapes: list[Shape] | tuple[Shape, ...],
        resolution: float,
    ) -> DistanceField:
        """The exact field of ``shapes`` in the arena ``bounds`` at ``resolution`` [m]."""
        xs, ys = grid_nodes(bounds, resolution)
        gx, gy = np.meshgrid(xs, ys)
        values = np.full(gx.shape, FAR)
        labels = np.full(gx.shape, -1, dtype=np.int64)
        for k, sh in enumerate(shapes):
            d = sh.signed_distance(gx, gy)
            closer = d < values  # strict: a tie keeps the first shape, as an argmin does
            values = np.where(closer, d, values)
            labels[closer] = k
        field = cls._with_gradient(values, float(xs[0]), float(ys[0]), resolution, bounds, labels)
        return dataclasses.replace(field, shapes=tuple(shapes))

    @classmethod
    def from_mask(
        cls,
        occupied: np.ndarray,
        bounds: tuple[float, float, float, float],
        resolution: float,
    ) -> DistanceField:
        """The field of an occupancy grid (rows along y, cells of ``resolution`` from the
        arena's corner): positive in free cells, negative in occupied ones."""
        from scipy.ndimage import distance_transform_edt

        occ = np.asarray(occupied, dtype=bool)
        xs, ys = grid_nodes(bounds, resolution)
        if occ.shape != (len(ys), len(xs)):
            raise ValueError(f"occupancy grid {occ.shape} != field grid {(len(ys), len(xs))}")
        # centre of a free cell to the nearest occupied cell's edge, and the reverse inside
        outside = distance_transform_edt(~occ) * resolution - resolution / 2 if occ.any() else None
        inside = distance_transform_edt(occ) * resolution - resolution / 2
        values = np.full(occ.shape, FAR) if outside is None else outside
        values = np.where(occ, -inside, values)
        return cls._with_gradient(values, float(xs[0]), float(ys[0]), resolution, bounds)

    @classmethod
    def _with_gradient(cls, values, x0, y0, res, bounds, labels=None) -> DistanceField:
        values = np.ascontiguousarray(values, dtype=float)
        if min(values.shape) >= 2:
            gy, gx = np.gradient(values, res)
        else:  # a degenerate grid: no direction to give
            gx = gy = np.zeros_like(values)
        grad = np.ascontiguousarray(np.stack([gx, gy], axis=-1))
        if labels is None:
            labels = np.full(values.shape, -1, dtype=np.int64)
        return cls(values, grad, x0, y0, float(res), tuple(float(b) for b in bounds), labels)

    # ------------------------------------------------------------------ queries

    @property
    def shape(self) -> tuple[int, int]:
        return self.values.shape

    def nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """[m] the nodes' x (columns) and y (rows): the arena's cell centres."""
        return grid_nodes(self.bounds, self.res)

    def arrays(self) -> FieldArrays:
        labels = self.labels if self.labels is not None else np.full(self.shape, -1, np.int64)
        return FieldArrays(
            self.values,
            self.grad,
            self.x0,
            self.y0,
            self.res,
            np.asarray(self.bounds, float),
            labels,
        )

    def _cell(self, x, y):
        ny, nx = self.values.shape
        fx = (np.asarray(x, dtype=float) - self.x0) / self.res
        fy = (np.asarray(y, dtype=float) - self.y0) / self.res
        j = np.clip(np.floor(fx), 0, max(nx - 2, 0)).astype(int)
        i = np.clip(np.floor(fy), 0, max(ny - 2, 0)).astype(int)
        tx = np.clip(fx - j, 0.0, 1.0) if nx > 1 else np.zeros_like(fx)
        ty = np.clip(fy - i, 0.0, 1.0) if ny > 1 else np.zeros_like(fy)
        return i, j, tx, ty, min(1, ny - 1), min(1, nx - 1)

    def _bilinear(self, grid: np.ndarray, x, y) -> np.ndarray:
        i, j, tx, ty, di, dj = self._cell(x, y)
        if grid.ndim == 3:
            tx, ty = tx[..., None], ty[..., None]
        a = grid[i, j] * (1 - tx) + grid[i, j + dj] * tx
        b = grid[i + di, j] * (1 - tx) + grid[i + di, j + dj] * tx
        return a * (1 - ty) + b * ty

    def label(self, x, y) -> np.ndarray:
        """The nearest shape's index at points (that of the nearest node; -1: none)."""
        ny, nx = self.values.shape
        j = np.clip(np.floor((np.asarray(x, dtype=float) - self.x0) / self.res + 0.5), 0, nx - 1)
        i = np.clip(np.floor((np.asarray(y, dtype=float) - self.y0) / self.res + 0.5), 0, ny - 1)
        return self.labels[i.astype(int), j.astype(int)]

    def obstacle_distance(self, x, y) -> np.ndarray:
        """[m] signed distance to the nearest obstacle (walls not included) at points (any
        shape); beyond the outer nodes, the outer nodes' value."""
        return self._bilinear(self.values, x, y)

    def obstacle_gradient(self, x, y) -> np.ndarray:
        """[-] (..., 2) the gradient of `obstacle_distance` (not normalised)."""
        return self._bilinear(self.grad, x, y)

    def obstacle_normal(self, x, y) -> np.ndarray:
        """(..., 2) unit outward normal of the nearest obstacle surface (the gradient's
        direction; +x where the gradient vanishes)."""
        g = self.obstacle_gradient(x, y)
        n = np.hypot(g[..., 0], g[..., 1])[..., None]  # as math.hypot in the kernels
        unit = np.zeros_like(g)
        unit[..., 0] = 1.0
        return np.where(n > 1e-12, g / np.maximum(n, 1e-12), unit)

    def obstacle_surface(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(d, n): distance [m] to the nearest obstacle and the unit outward normal of its
        surface (..., 2). Where the field knows its shapes, the labelled (nearest) shape's exact
        surface: on a ridge between two obstacles (a corridor's midline) the gradient's
        direction is a blend of the two that points at neither; elsewhere the gradient."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        d, n = self.obstacle_distance(x, y), self.obstacle_normal(x, y)
        if not self.shapes:
            return d, n
        lab = self.label(x, y)
        d, n = np.array(d, dtype=float), np.array(n, dtype=float)
        for k in np.unique(lab[lab >= 0]):
            at = lab == k
            d[at], n[at] = self.shapes[k].surface(x[at], y[at])
        return d, n

    def surface(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(d, n) of the nearest surface, obstacle (`obstacle_surface`) or wall: compiled
        (`mjnav.maps.kernels.field_surfaces`, the tracker asks it every control step), the
        same arithmetic as `surface_reference`, which the tests hold it to."""
        from mjnav.maps.kernels import field_surfaces

        px, py, shape = _flat_points(x, y)
        d, n = np.empty(px.size), np.empty((px.size, 2))
        field_surfaces(self._kernel_arrays(), self._shape_arrays(), px, py, d, n)
        return d.reshape(shape), n.reshape(*shape, 2)

    def _kernel_arrays(self) -> FieldArrays:
        """`arrays`, made once (a field is immutable)."""
        cached = self.__dict__.get("_arrays")
        if cached is None:
            cached = self.arrays()
            object.__setattr__(self, "_arrays", cached)
        return cached

    def _shape_arrays(self) -> ShapeArrays:
        cached = self.__dict__.get("_shapes_arrays")
        if cached is None:
            cached = ShapeArrays.of(self.shapes)
            object.__setattr__(self, "_shapes_arrays", cached)
        return cached

    def surface_reference(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """`surface` in NumPy, from `obstacle_surface` and the walls (the slow reference)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        d, n = self.obstacle_surface(x, y)
        xmin, xmax, ymin, ymax = self.bounds
        walls = np.stack([x - xmin, xmax - x, y - ymin, ymax - y])
        k = np.argmin(walls, axis=0)
        wall_n = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])[k]
        nearer = walls.min(axis=0) < d
        return np.where(nearer, walls.min(axis=0), d), np.where(nearer[..., None], wall_n, n)

    def wall_distance(self, x, y) -> np.ndarray:
        """[m] distance to the arena's edge (negative outside), exact."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        xmin, xmax, ymin, ymax = self.bounds
        return np.minimum(np.minimum(x - xmin, xmax - x), np.minimum(y - ymin, ymax - y))

    def distance(self, x, y) -> np.ndarray:
        """[m] signed distance to the nearest surface, obstacles and walls (the clearance):
        compiled (`mjnav.maps.kernels.field_clearances`), equal to `distance_reference`."""
        from mjnav.maps.kernels import field_clearances

        px, py, shape = _flat_points(x, y)
        out = np.empty(px.size)
        field_clearances(self._kernel_arrays(), px, py, out)
        return out.reshape(shape)

    def distance_reference(self, x, y) -> np.ndarray:
        """`distance` in NumPy: the bilinear obstacle distance and the walls."""
        return np.minimum(self.obstacle_distance(x, y), self.wall_distance(x, y))

    def normal(self, x, y) -> np.ndarray:
        """(..., 2) unit outward normal of the nearest surface, obstacle or wall."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        n = self.obstacle_normal(x, y)
        xmin, xmax, ymin, ymax = self.bounds
        walls = np.stack([x - xmin, xmax - x, y - ymin, ymax - y])
        k = np.argmin(walls, axis=0)
        wall_n = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])[k]
        nearer = (walls.min(axis=0) < self.obstacle_distance(x, y))[..., None]
        return np.where(nearer, wall_n, n)

    def clearance_grid(self) -> np.ndarray:
        """[m] the distance to every surface, walls included, at the nodes (exact there): a
        new array each call, computed once (a field is immutable; the A* grid of every plan
        starts from it)."""
        cached = self.__dict__.get("_clearance")
        if cached is None:
            gx, gy = np.meshgrid(*self.nodes())
            walls = np.minimum.reduce([gx - self.bounds[0], self.bounds[1] - gx,
                                       gy - self.bounds[2], self.bounds[3] - gy])  # fmt: skip
            cached = np.minimum(walls, self.values)
            cached.setflags(write=False)
            object.__setattr__(self, "_clearance", cached)
        return cached.copy()


def _flat_points(x, y) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """Points broadcast together, flat and contiguous for a kernel, and their shape."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    shape = np.broadcast_shapes(x.shape, y.shape)
    px = np.ascontiguousarray(np.broadcast_to(x, shape)).ravel()
    py = np.ascontiguousarray(np.broadcast_to(y, shape)).ravel()
    return px, py, shape


def warm_up_distance(field: DistanceField) -> None:
    """Load `DistanceField.distance`'s kernel (numba caches it on disk) on both kinds of
    points `_flat_points` hands it: copies (writeable; from strided input, such as a column of
    an (n, 2) array) and broadcast views (read-only; from contiguous input). numba compiles
    each kind apart, and the first call of each would otherwise load it inside a timed run."""
    pts = np.zeros((2, 2))
    field.distance(pts[:, 0], pts[:, 1])
    field.distance(pts[0], pts[1])


def grid_nodes(bounds, res: float) -> tuple[np.ndarray, np.ndarray]:
    """[m] the field's node coordinates: x (columns) and y (rows), the centres of ``res`` cells."""
    xmin, xmax, ymin, ymax = bounds
    return np.arange(xmin + res / 2, xmax, res), np.arange(ymin + res / 2, ymax, res)


def static_field(world, resolution: float) -> DistanceField:
    """The field of a `mjnav.world.World`'s static obstacles and walls."""
    return DistanceField.from_shapes(world.bounds, world.static_obstacles(), resolution)


# ---------------------------------------------------------------- NumPy's operations in kernels


@njit(cache=True)
def searchsorted_right(arr: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """``np.searchsorted(arr, keys, side="right")`` step for step as NumPy's binary search
    does it (the bounds carried from one key to the next, NaN sorted last), so an array out
    of order (a cumulative sum whose forced last 1.0 is below the one before) gives NumPy's
    indices too."""
    n = arr.shape[0]
    out = np.empty(keys.shape[0], dtype=np.intp)
    lo, hi = 0, n
    if keys.shape[0] == 0:
        return out
    last = keys[0]
    for k in range(keys.shape[0]):
        key = keys[k]
        # NumPy's float "less" (NaN largest); side right: arr[mid] <= key is not key < arr[mid]
        if not (key < last or (last != last and key == key)):  # last <= key
            hi = n
        else:
            lo = 0
            hi = hi + 1 if hi < n else n
        last = key
        while lo < hi:
            mid = lo + ((hi - lo) >> 1)
            v = arr[mid]
            if not (key < v or (v != v and key == key)):  # v <= key
                lo = mid + 1
            else:
                hi = mid
        out[k] = lo
    return out


@njit(cache=True)
def clip_scalar(x: float, lo: float, hi: float) -> float:
    """`mjnav.types.clip_float` in a kernel: ``np.clip`` of one float with scalar bounds."""
    x = lo if (lo > x or lo != lo) else x
    return hi if (hi < x or hi != hi) else x


@njit(cache=True)
def field_along_plan(times, states, ts, values, x0, y0, res):
    """(x, y, d): ``plan.states_at(ts)[:, 0]``, ``[:, 1]`` and the field's
    ``obstacle_distance`` there, each operation NumPy's (`Plan._indices`, `states_at`,
    `DistanceField._bilinear` on its values; tested); ``ok`` False when a value is not
    finite (the NumPy path then, whose casts of NaN are its own)."""
    n = ts.shape[0]
    m = times.shape[0]
    lo, hi = times[0], times[m - 1]
    tt = np.empty(n)
    for k in range(n):
        tt[k] = clip_scalar(ts[k], lo, hi)
    idx = searchsorted_right(times, tt)
    x, y, d = np.empty(n), np.empty(n), np.empty(n)
    ny, nx = values.shape
    jmax, imax = float(max(nx - 2, 0)), float(max(ny - 2, 0))
    di, dj = min(1, ny - 1), min(1, nx - 1)
    for k in range(n):
        i = min(max(idx[k] - 1, 0), m - 2)
        span = times[i + 1] - times[i]
        a = (tt[k] - times[i]) / span if span > 0 else 0.0
        x[k] = states[i, 0] + a * (states[i + 1, 0] - states[i, 0])
        y[k] = states[i, 1] + a * (states[i + 1, 1] - states[i, 1])
        fx = (x[k] - x0) / res
        fy = (y[k] - y0) / res
        if not (np.isfinite(fx) and np.isfinite(fy)):
            return x, y, d, False
        cj = int(clip_scalar(np.floor(fx), 0.0, jmax))
        ci = int(clip_scalar(np.floor(fy), 0.0, imax))
        tx = clip_scalar(fx - cj, 0.0, 1.0) if nx > 1 else 0.0
        ty = clip_scalar(fy - ci, 0.0, 1.0) if ny > 1 else 0.0
        va = values[ci, cj] * (1 - tx) + values[ci, cj + dj] * tx
        vb = values[ci + di, cj] * (1 - tx) + values[ci + di, cj + dj] * tx
        d[k] = va * (1 - ty) + vb * ty
    return x, y, d, True
