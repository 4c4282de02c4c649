"""Sensors at the far end of the serial link (``--plant serial --sensing lidar``).

`LinkLidar` gives `mjnav.sensing.lidar_sensing.LidarSensing` the latest Scan the vehicle sent
(docs/protocol.md: ranges in millimetres, 0 for no return) as a `mjnav.sensing.lidar.Scan`,
stamped with the loop's clock when it arrived: a vehicle's clock is its own, and the tracker
moves scan obstacles to the loop's time. `MapGoal` is the target where the scenario's map
puts it, measured from the pose estimate: a goal given in map coordinates, as a real robot
gets it (there is no beacon on the far end of a cable).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mjnav.config import LidarConfig
from mjnav.link import protocol as p
from mjnav.sensing.lidar import Scan
from mjnav.world import World


def scan_from_message(
    msg: p.Scan, t: float, cfg: LidarConfig, offset, wheel_angle: np.ndarray | None = None
) -> Scan:
    """A protocol Scan as the estimator's Scan at loop time ``t`` [s], taken at the encoder
    reading ``wheel_angle`` [rad] (left, right) if known."""
    raw = np.asarray(msg.ranges, dtype=float)
    ranges = raw * p.RANGE_UNIT
    valid = (raw > 0) & (ranges >= cfg.min_range) & (ranges < cfg.max_range)
    angles = float(msg.angle_min) + float(msg.angle_inc) * np.arange(raw.size)
    ranges = np.where(valid, ranges, cfg.max_range)
    return Scan(float(t), angles, ranges, valid, cfg.max_range, tuple(offset), wheel_angle)


def message_from_scan(scan: Scan, seq: int, t_vehicle: float) -> p.Scan:
    """The estimator's Scan as a protocol Scan (the vehicle's end): millimetres, 0 = none."""
    mm = np.clip(np.rint(scan.ranges / p.RANGE_UNIT), 1, 65535).astype(int)
    mm = np.where(scan.valid, mm, 0)
    a = scan.angles
    inc = float(a[1] - a[0]) if a.size > 1 else 0.0
    return p.Scan(seq, t_vehicle, float(a[0]), inc, tuple(int(v) for v in mm))


class LinkLidar:
    """The LIDAR interface of `mjnav.sensing.lidar.Lidar` (``cfg``, ``scan(t)``, ``reset()``)
    over the link. ``source()`` returns the latest (arrival loop time [s], protocol Scan,
    encoder reading [rad] when it was taken) or None before the first."""

    delayed = True  # a scan was taken before it is read: it carries its encoder reading

    def __init__(
        self,
        cfg: LidarConfig,
        source: Callable[[], tuple[float, p.Scan, np.ndarray] | None],
        offset: tuple[float, float],
    ) -> None:
        self.cfg, self.source, self.offset = cfg, source, offset
        self._key: tuple[float, int] | None = None
        self._last: Scan | None = None
        self.received = 0

    def scan(self, t: float) -> Scan:
        got = self.source()
        if got is None:  # nothing yet: a scan from before time, without returns
            n = self.cfg.beams
            return Scan(-np.inf, np.zeros(n), np.full(n, self.cfg.max_range), np.zeros(n, bool),
                        self.cfg.max_range, self.offset)  # fmt: skip
        key = (got[0], got[1].seq)
        if key != self._key or self._last is None:
            self._key = key
            self._last = scan_from_message(got[1], got[0], self.cfg, self.offset, got[2])
            self.received += 1
        return self._last

    def reset(self) -> None:
        self._key = self._last = None


class MapGoal:
    """The target at the scenario's place for time ``t``, seen from the pose estimate."""

    def __init__(self, world: World) -> None:
        self.world = world

    def locate(self, pose: np.ndarray, t: float) -> tuple[np.ndarray, float, float]:
        target = np.asarray(self.world.target_position(t), dtype=float)
        rel = target - np.asarray(pose[:2], dtype=float)
        bearing = float(np.arctan2(rel[1], rel[0]) - pose[2])
        return target, float(np.hypot(*rel)), float(np.pi - np.mod(np.pi - bearing, 2 * np.pi))
