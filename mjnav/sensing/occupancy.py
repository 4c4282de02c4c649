"""The static map: an occupancy grid of the world's static obstacles and arena walls, and its
likelihood field (distance to the nearest occupied cell), an exact Euclidean distance transform.

Moving obstacles are not in the map: the LIDAR sees them as points the map does not explain
(`mjnav.sensing.obstacles`). Rows are y, columns are x; cell (i, j) covers
``[x0 + j res, x0 + (j + 1) res) x [y0 + i res, y0 + (i + 1) res)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt

from mjnav.world import Shape, clearance_grid

if TYPE_CHECKING:
    from mjnav.sensing.lidar import Scan

MARGIN = 0.3  # [m] the grid reaches this far beyond the arena edge (walls are outside it)


@dataclass(frozen=True)
class OccupancyGrid:
    """Occupied cells (True) and the distance field [m] of a static world."""

    occupied: np.ndarray  # (rows, cols) bool
    distance: np.ndarray  # (rows, cols) [m] from the cell centre to the nearest surface
    origin: tuple[float, float]  # [m] (x0, y0) lower-left corner of cell (0, 0)
    resolution: float  # [m]
    bounds: tuple[float, float, float, float]  # [m] the arena

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    def cell(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, inside) of world points; rows and cols are clipped to the grid."""
        j = np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(np.intp)
        i = np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(np.intp)
        rows, cols = self.occupied.shape
        inside = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
        # (clip of integers as minimum and maximum: the same cells, without clip's wrapper)
        return (np.minimum(np.maximum(i, 0), rows - 1), np.minimum(np.maximum(j, 0), cols - 1),
                inside)  # fmt: skip

    @cached_property
    def distance_max(self) -> float:
        """[m] the largest distance of the field (what points off the grid read)."""
        return float(self.distance.max())

    def distance_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """[m] likelihood-field distance at world points (outside the grid: the largest)."""
        i, j, inside = self.cell(x, y)
        return np.where(inside, self.distance[i, j], self.distance_max)

    def returns_at(
        self, pose: np.ndarray, scan: Scan, ok: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``scan``'s returns where ``ok`` as world points (n, 2), seen from ``pose``, and the
        field there (n,): ``Scan.points`` and `distance_at` of them, in one compiled pass
        (`_returns_kernel`, the same numbers) for float64 beams, else those two."""
        angles, ranges = scan.angles, scan.ranges
        if not (
            type(angles) is type(ranges) is type(ok) is np.ndarray
            and angles.dtype == ranges.dtype == self.distance.dtype == np.float64
            and ok.dtype == np.bool_
            and angles.ndim == ranges.ndim == ok.ndim == 1
            and angles.size == ranges.size == ok.size
        ):
            pts = replace(scan, valid=ok).points(pose)
            return pts, self.distance_at(pts[:, 0], pts[:, 1])
        x, y, th = (float(p) for p in pose)
        return _returns_kernel(
            np.ascontiguousarray(angles), np.ascontiguousarray(ranges), np.ascontiguousarray(ok),
            x, y, float(np.cos(th)), float(np.sin(th)), float(scan.offset[0]),
            float(scan.offset[1]), np.ascontiguousarray(self.distance), float(self.origin[0]),
            float(self.origin[1]), float(self.resolution), self.distance_max,
        )  # fmt: skip

    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = self.occupied.shape
        xs = self.origin[0] + (np.arange(cols) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(rows) + 0.5) * self.resolution
        return xs, ys

    def free_cells(self, clearance: float) -> np.ndarray:
        """[m] (n, 2) centres of arena cells at least ``clearance`` from every surface."""
        xs, ys = self.centers()
        gx, gy = np.meshgrid(xs, ys)
        xmin, xmax, ymin, ymax = self.bounds
        ok = (self.distance >= clearance) & (gx > xmin) & (gx < xmax) & (gy > ymin) & (gy < ymax)
        return np.column_stack([gx[ok], gy[ok]])


@njit(cache=True)
def _returns_kernel(angles, ranges, ok, x, y, c, s, ox, oy, distance, x0, y0, res, d_max):
    """`OccupancyGrid.returns_at` in one pass: each operation the one NumPy's elementwise
    form makes (``Scan.points``, then `OccupancyGrid.cell`'s floor, test and clip); a cell's
    floor is tested as a float, so a point that is not finite (no cell: NumPy's cast of it
    is no index either) reads ``d_max``, as off the grid."""
    n = 0
    for i in range(ranges.size):
        if ok[i]:
            n += 1
    pts = np.empty((n, 2))
    dist = np.empty(n)
    rows, cols = distance.shape
    k = 0
    for i in range(ranges.size):
        if not ok[i]:
            continue
        r, a = ranges[i], angles[i]
        bx = ox + r * math.cos(a)
        by = oy + r * math.sin(a)
        px = x + c * bx - s * by
        py = y + s * bx + c * by
        pts[k, 0] = px
        pts[k, 1] = py
        fj = np.floor((px - x0) / res)
        fi = np.floor((py - y0) / res)
        if fi >= 0.0 and fi < rows and fj >= 0.0 and fj < cols:
            dist[k] = distance[int(fi), int(fj)]
        else:
            dist[k] = d_max
        k += 1
    return pts, dist


def warm_up() -> None:
    """Load `_returns_kernel` from numba's disk cache, on the types `returns_at` passes,
    before a run's first scan rather than inside it."""
    if not _returns_kernel.signatures:
        one = np.ones(1)
        _returns_kernel(one, one, np.ones(1, dtype=bool), 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
                        np.ones((1, 1)), 0.0, 0.0, 1.0, 1.0)  # fmt: skip


def build_occupancy(
    bounds: tuple[float, float, float, float],
    shapes: list[Shape] | tuple[Shape, ...],
    resolution: float = 0.05,
) -> OccupancyGrid:
    """Rasterise the arena walls (everything outside ``bounds``) and ``shapes`` at ``resolution``.

    A cell is occupied when its centre is inside a surface. The field is the exact Euclidean
    distance transform (``scipy.ndimage.distance_transform_edt``) between cell centres, less
    half a cell: the surface lies on average half a cell nearer than the nearest occupied
    centre.
    """
    if resolution <= 0:
        raise ValueError(f"resolution = {resolution}: must be > 0")
    xmin, xmax, ymin, ymax = bounds
    x0, y0 = xmin - MARGIN, ymin - MARGIN
    cols = int(np.ceil((xmax - xmin + 2 * MARGIN) / resolution))
    rows = int(np.ceil((ymax - ymin + 2 * MARGIN) / resolution))
    xs = x0 + (np.arange(cols) + 0.5) * resolution
    ys = y0 + (np.arange(rows) + 0.5) * resolution
    occupied = clearance_grid(xs, ys, bounds, shapes) <= 0.0
    # the distance of every free centre to the nearest occupied one, exactly and in float64
    # (OpenCV's distanceTransform, in float32 and threads, gave a grid whose values changed
    # from one call to the next, and a same-seed run changed with them)
    dist_px = distance_transform_edt(~occupied) if occupied.any() else np.full(occupied.shape, 1e9)
    distance = np.maximum(dist_px * resolution - resolution / 2, 0.0)
    distance[occupied] = 0.0
    warm_up()
    return OccupancyGrid(occupied, distance, (x0, y0), resolution, tuple(bounds))
