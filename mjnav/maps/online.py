"""A map built from the LIDAR as the robot drives: log-odds occupancy and its distance field.

``sensing.map = "online"``: the robot starts knowing only the arena's bounds. Every scan is
integrated into a log-odds occupancy grid (Thrun, Burgard and Fox, *Probabilistic Robotics*,
ch. 9): each beam lowers the cells it crossed by ``l_free`` and, when it returned, raises the
cell it ended in by ``l_hit``, both clamped to +-``l_max``; a cell is occupied when its log-odds
is positive. Unknown cells (log-odds 0) are free for the planners, so the route goes through the
unseen and is planned again as the unseen is seen (the loop replans when the plan is blocked).

The field of the occupied cells (`DistanceField.from_mask`, an exact Euclidean distance
transform) is rebuilt when a scan changed a cell's state, at most every ``rebuild_period`` of
scans: on a BARN arena (160 x 280 cells) it takes about a millisecond, less than a window's
bookkeeping would save, so the whole grid is rebuilt. `LiveField` hands the current field to
consumers that hold on to one (the tracker's half-planes, the evasive rung).
"""

from __future__ import annotations

import base64
import math
import zlib
from typing import Any

import numpy as np
from numba import njit

from mjnav.maps.field import DistanceField, grid_nodes


@njit(cache=True)
def _integrate(logodds, x0, y0, res, sx, sy, angles, ranges, hit, l_free, l_hit, l_max):
    """Trace each beam from the sensor (sx, sy) through the grid (samples every half cell);
    returns the number of cells whose sign changed."""
    rows, cols = logodds.shape
    changed = 0
    step = 0.5 * res
    for b in range(len(angles)):
        c, s = math.cos(angles[b]), math.sin(angles[b])
        r = ranges[b]
        n = int(r / step)
        last_i, last_j = -1, -1
        for k in range(n):
            d = k * step
            j = math.floor((sx + d * c - x0) / res)
            i = math.floor((sy + d * s - y0) / res)
            if i < 0 or i >= rows or j < 0 or j >= cols:
                break
            if i == last_i and j == last_j:
                continue
            last_i, last_j = i, j
            before = logodds[i, j] > 0
            logodds[i, j] = max(logodds[i, j] - l_free, -l_max)
            if before != (logodds[i, j] > 0):
                changed += 1
        if hit[b]:
            j = math.floor((sx + r * c - x0) / res)
            i = math.floor((sy + r * s - y0) / res)
            if 0 <= i < rows and 0 <= j < cols:
                before = logodds[i, j] > 0
                # the end cell: undo a free mark the trace may have left on it, then hit
                if i == last_i and j == last_j:
                    logodds[i, j] = min(logodds[i, j] + l_free, l_max)
                logodds[i, j] = min(logodds[i, j] + l_hit, l_max)
                if before != (logodds[i, j] > 0):
                    changed += 1
    return changed


class OnlineMap:
    """The occupancy grid of what the LIDAR has seen, on the nodes of the arena's field."""

    def __init__(
        self,
        bounds: tuple[float, float, float, float],
        resolution: float,
        *,
        l_hit: float = 0.85,
        l_free: float = 0.4,
        l_max: float = 4.0,
    ) -> None:
        self.bounds = tuple(float(b) for b in bounds)
        self.res = float(resolution)
        xs, ys = grid_nodes(self.bounds, self.res)
        # node (i, j) is the centre of the cell [x0 + (j - 1/2) res, ...): cells of the field
        self.x0, self.y0 = float(xs[0]) - 0.5 * self.res, float(ys[0]) - 0.5 * self.res
        self.logodds = np.zeros((len(ys), len(xs)))
        self.l_hit, self.l_free, self.l_max = l_hit, l_free, l_max
        self._field = DistanceField.from_mask(self.occupied, self.bounds, self.res)
        self._dirty = False
        self.scans = 0
        self.rebuilds = 0

    @property
    def occupied(self) -> np.ndarray:
        return self.logodds > 0

    def snapshot(self, t: float) -> dict[str, Any]:
        """The map as the run record keeps it: occupancy probability in percent per cell
        (50: never seen), rows from ``y0`` up, as zlib-compressed, base64 bytes (uint8)."""
        p = 100.0 / (1.0 + np.exp(-self.logodds))
        cells = np.round(p).astype(np.uint8)
        return {
            "t": float(t),
            "x0": self.x0,
            "y0": self.y0,
            "resolution": self.res,
            "shape": list(cells.shape),
            "occupancy_zlib_b64": base64.b64encode(zlib.compress(cells.tobytes(), 6)).decode(),
        }

    def integrate(
        self,
        sensor: np.ndarray,
        angles: np.ndarray,
        ranges: np.ndarray,
        valid: np.ndarray,
        max_range: float,
    ) -> int:
        """Integrate one scan: ``angles`` [rad] in the world frame from the ``sensor``'s
        position [m]; a valid beam shorter than ``max_range`` hit something, a valid one at
        ``max_range`` saw free space to there, an invalid one (a dropout) tells nothing.
        Returns the cells that changed state."""
        ranges = np.asarray(ranges, dtype=float)
        ok = np.isfinite(ranges) & np.asarray(valid, dtype=bool)  # an invalid beam: no news
        angles, ranges = np.asarray(angles, dtype=float)[ok], ranges[ok]
        hit = ranges < max_range - 1e-6
        r = np.minimum(ranges, max_range)
        changed = _integrate(
            self.logodds,
            self.x0,
            self.y0,
            self.res,
            float(sensor[0]),
            float(sensor[1]),
            np.ascontiguousarray(angles, dtype=float),
            r,
            hit,
            self.l_free,
            self.l_hit,
            self.l_max,
        )
        self.scans += 1
        if changed:
            self._dirty = True
        return int(changed)

    @property
    def field(self) -> DistanceField:
        """The distance field of the occupied cells (rebuilt when a cell changed state)."""
        if self._dirty:
            self._field = DistanceField.from_mask(self.occupied, self.bounds, self.res)
            self._dirty = False
            self.rebuilds += 1
        return self._field

    def agreement(self, truth: np.ndarray, where: np.ndarray | None = None) -> float:
        """The fraction of cells (of ``where``, default all) whose occupancy matches ``truth``."""
        where = np.ones(truth.shape, dtype=bool) if where is None else where
        return float(np.mean(self.occupied[where] == np.asarray(truth, dtype=bool)[where]))


class LiveField:
    """A `DistanceField` that is always an `OnlineMap`'s current one (for consumers that are
    handed a field once, such as the tracker)."""

    def __init__(self, source: OnlineMap) -> None:
        self._source = source

    def __getattr__(self, name: str):
        return getattr(self._source.field, name)
