"""The static map: an occupancy grid of the world's static obstacles and arena walls, and its
likelihood field (distance to the nearest occupied cell), an exact Euclidean distance transform.

Moving obstacles are not in the map: the LIDAR sees them as points the map does not explain
(`mjnav.sensing.obstacles`). Rows are y, columns are x; cell (i, j) covers
``[x0 + j res, x0 + (j + 1) res) x [y0 + i res, y0 + (i + 1) res)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.ndimage import distance_transform_edt

from mjnav.world import Shape, clearance_grid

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
    return OccupancyGrid(occupied, distance, (x0, y0), resolution, tuple(bounds))
