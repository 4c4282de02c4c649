"""Values that flow through the loop: plant state, perception, plans, control outputs.

Poses are ``[x, y, theta]`` in the world frame [m, m, rad]; commands are ``[v, omega]`` in the
body frame [m/s, rad/s]; measurements are ``y = [d_g, theta_g, d_o, theta_o]`` (eq. 53).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import KW_ONLY, dataclass, field
from enum import StrEnum
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from mjnav.world import Shape

if TYPE_CHECKING:
    from mjnav.maps.field import DistanceField


_TWO_PI = 2 * np.pi


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap to (-pi, pi]."""
    if type(a) is float or type(a) is np.float64:
        # one float: Python's float % is NumPy's float remainder (fmod, moved to the
        # divisor's sign, +0 for a zero), without NumPy's cost per call
        return math.pi - ((math.pi - float(a)) % _TWO_PI)
    w = np.pi - np.mod(np.pi - np.asarray(a, dtype=float), _TWO_PI)
    return float(w) if np.ndim(w) == 0 else w


def clip_float(x: float, lo: float, hi: float) -> float:
    """``float(np.clip(x, lo, hi))`` of one float with scalar bounds, without NumPy's cost
    per call: as NumPy takes it, ``lo`` where ``lo > x``, then ``hi`` where ``hi < x`` (a tie
    keeps ``x``, its zero's sign too; a NaN ``x`` or bound gives NaN)."""
    x = lo if (lo > x or lo != lo) else x
    return hi if (hi < x or hi != hi) else x


class Outcome(StrEnum):
    """How an episode ended (`mjnav.loop.run_episode`)."""

    RUNNING = "running"  # not ended yet
    REACHED = "reached"  # braked within beta of the target
    COLLIDED = "collided"
    TIMEOUT = "timeout"  # scenario.time_limit passed
    PLAN_FAILED = "plan_failed"  # loop.max_plan_failures plans failed in a row
    LOST = "lost"  # the localiser gave up


@dataclass(frozen=True)
class PlantState:
    """What a plant reports after a step (ground truth: the loop only logs it).

    What other parts consume is a field: the wheel encoders (LIDAR sensing's odometry), the
    wheel slip (the plants experiment), the plant's own events and the fields it adds to the
    step record. ``info`` is diagnostics only (set-points, torques, contacts): nothing in the
    navigator reads it.
    """

    t: float  # [s] simulated time
    pose: np.ndarray  # [m, m, rad] true pose
    velocity: np.ndarray  # [m/s, rad/s] body velocity actually applied (with disturbance)
    collided: bool = False
    _: KW_ONLY
    wheel_angle: np.ndarray | None = None  # [rad] (left, right) encoders; None: none
    wheel_slip: np.ndarray | None = None  # [m/s] (left, right) rim minus ground speed
    events: tuple[dict[str, Any], ...] = ()  # the plant's events, ``{"event": name, ...}``
    record: dict[str, Any] = field(default_factory=dict)  # added to the step record (link_*)
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Scene:
    """What the navigator knows of the world at one instant: target and obstacles.

    ``field``, when given, is the signed distance field of the static world (its obstacles
    and the arena's walls, `mjnav.maps.DistanceField`), and ``static`` marks the obstacles it
    covers: a consumer queries the field for those and the shapes for the rest (the moving
    ones, the ones detected in a scan). Without a field every obstacle is a shape.
    """

    t: float
    target: np.ndarray  # [m] (x, y)
    obstacles: tuple[Shape, ...]
    bounds: tuple[float, float, float, float]
    velocities: np.ndarray | None = None  # [m/s] (n_obstacles, 2), None if unknown
    field: DistanceField | None = None
    static: np.ndarray | None = None  # (n_obstacles,) bool: covered by the field

    def dynamic(self) -> tuple[Shape, ...]:
        """The obstacles the field does not cover (all of them without a field)."""
        if self.field is None or self.static is None:
            return self.obstacles
        return tuple(sh for sh, st in zip(self.obstacles, self.static, strict=True) if not st)

    def dynamic_velocities(self) -> np.ndarray | None:
        """[m/s] the velocities of `dynamic` obstacles, None if unknown."""
        if self.velocities is None or self.field is None or self.static is None:
            return self.velocities
        return np.asarray(self.velocities)[~np.asarray(self.static, dtype=bool)].reshape(-1, 2)

    def obstacle_clearance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """[m] distance from points to the nearest obstacle surface (walls not included;
        +inf without obstacles): the field for the static ones, the shapes for the rest."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        d = np.full(np.broadcast(x, y).shape, np.inf)
        if self.field is not None:
            d = np.minimum(d, self.field.obstacle_distance(x, y))
        for sh in self.dynamic():
            d = np.minimum(d, sh.signed_distance(x, y))
        return d

    def clearance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """[m] distance from points to the nearest obstacle surface or wall (negative inside):
        the field for the static world, the shapes for the rest."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if self.field is not None:
            d = self.field.distance(x, y)
            shapes = self.dynamic()
        else:
            xmin, xmax, ymin, ymax = self.bounds
            d = np.minimum.reduce([x - xmin, xmax - x, y - ymin, ymax - y])
            shapes = self.obstacles
        for sh in shapes:
            d = np.minimum(d, sh.signed_distance(x, y))
        return d


@dataclass(frozen=True)
class Perception:
    """The output of sensing and localisation for the loop (Algorithm 1, Sensor + Location)."""

    pose: np.ndarray  # [m, m, rad] pose estimate
    y: np.ndarray  # eq. 53 measurement
    scene: Scene
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Plan:
    """A timed reference: states z at ``times``, commands v between them, predicted y.

    ``times`` are absolute [s]; ``commands[k]`` drives ``states[k]`` to ``states[k+1]``.
    ``renew_at`` [s], when given, is when the loop asks for the next plan although this one
    goes on (a plan toward a sub-goal is renewed before it slows down for it); None: at its end.
    """

    times: np.ndarray  # (N+1,)
    states: np.ndarray  # (N+1, 3)
    commands: np.ndarray  # (N, 2)
    measurements: np.ndarray  # (N+1, 4) predicted y along the plan (eq. 53)
    planner: str
    wall_time_s: float
    info: dict[str, Any] = field(default_factory=dict)
    renew_at: float | None = None

    @property
    def steps(self) -> int:
        return len(self.commands)

    @property
    def t_end(self) -> float:
        return float(self.times[-1])

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.states[:, :2], axis=0), axis=1).sum())

    @cached_property
    def contiguous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(times, states, commands) as C-contiguous float64 arrays (the arrays themselves when
        they are), made once per plan: what the compiled kernels read at every control step."""
        return tuple(np.ascontiguousarray(a, dtype=np.float64)
                     for a in (self.times, self.states, self.commands))  # fmt: skip

    @cached_property
    def _rows(self) -> tuple[list[float], list[list[float]], list[list[float]]] | None:
        """times, states and measurements as Python floats (the loop reads the plan at one
        time twice a control step; the same arithmetic as on the float64 arrays, without
        NumPy's cost per call), None unless all three are float64 arrays (NumPy's path)."""
        arrays = (self.times, self.states, self.measurements)
        if not all(isinstance(a, np.ndarray) and a.dtype == np.float64 for a in arrays):
            return None
        return self.times.tolist(), self.states.tolist(), self.measurements.tolist()

    def _index(self, t: float) -> tuple[int, float]:
        rows = self._rows
        times = self.times if rows is None else rows[0]
        tt = clip_float(float(t), float(times[0]), float(times[-1]))
        if rows is None:
            k = int(np.searchsorted(times, tt, side="right"))
        else:
            k = bisect_right(times, tt)  # (NumPy's searchsorted "right", a NaN last too)
        i = min(max(k - 1, 0), len(times) - 2)
        span = times[i + 1] - times[i]
        return i, 0.0 if span <= 0 else (tt - times[i]) / span

    def state_at(self, t: float) -> np.ndarray:
        """Reference state at time ``t``, linearly interpolated (heading on the circle)."""
        if len(self.times) == 1:
            return self.states[0].copy()
        i, a = self._index(t)
        rows = self._rows
        states = self.states if rows is None else rows[1]
        z0, z1 = states[i], states[i + 1]
        th = z0[2] + a * wrap_angle(z1[2] - z0[2])
        return np.array([z0[0] + a * (z1[0] - z0[0]), z0[1] + a * (z1[1] - z0[1]), wrap_angle(th)])

    def _indices(self, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`_index` of every time in ``ts`` at once."""
        tt = np.clip(np.asarray(ts, dtype=float), self.times[0], self.times[-1])
        i = np.clip(np.searchsorted(self.times, tt, side="right") - 1, 0, len(self.times) - 2)
        span = self.times[i + 1] - self.times[i]
        a = np.where(span > 0, (tt - self.times[i]) / np.where(span > 0, span, 1.0), 0.0)
        return i, a

    def states_at(self, ts: np.ndarray) -> np.ndarray:
        """(len(ts), 3) `state_at` of every time in ``ts``, in one pass (the tracker asks for
        a horizon's worth every control step)."""
        ts = np.asarray(ts, dtype=float)
        if len(self.times) == 1:
            return np.tile(self.states[0], (len(ts), 1))
        i, a = self._indices(ts)
        z0, z1 = self.states[i], self.states[i + 1]
        out = z0 + a[:, None] * (z1 - z0)
        out[:, 2] = wrap_angle(z0[:, 2] + a * wrap_angle(z1[:, 2] - z0[:, 2]))
        return out

    def commands_at(self, ts: np.ndarray) -> np.ndarray:
        """(len(ts), 2) `command_at` of every time in ``ts``."""
        ts = np.asarray(ts, dtype=float)
        if self.steps == 0:
            return np.zeros((len(ts), 2))
        i, _ = self._indices(ts)
        out = self.commands[i].copy()
        out[ts >= self.t_end] = 0.0
        return out

    def command_at(self, t: float) -> np.ndarray:
        """Reference command held over its step (zero after the plan's end)."""
        if self.steps == 0 or t >= self.t_end:
            return np.zeros(2)
        i, _ = self._index(t)
        return self.commands[i].copy()

    def measurement_at(self, t: float) -> np.ndarray:
        if len(self.times) == 1:
            return self.measurements[0].copy()
        i, a = self._index(t)
        rows = self._rows
        if rows is None:
            m0, m1 = self.measurements[i], self.measurements[i + 1]
            out = m0 + a * (m1 - m0)
        else:  # the same per element
            m0, m1 = rows[2][i], rows[2][i + 1]
            out = np.array([p + a * (q - p) for p, q in zip(m0, m1, strict=True)])
        out[1] = wrap_angle(m0[1] + a * wrap_angle(m1[1] - m0[1]))
        out[3] = wrap_angle(m0[3] + a * wrap_angle(m1[3] - m0[3]))
        return out


@dataclass(frozen=True)
class Control:
    """A tracker's output: the command, what it wants logged, and its requests to the loop.

    ``brake`` asks for a safe stop this period (the wheels stop, as inside beta); ``replan``
    asks the loop for a new plan (a tracker that keeps failing); ``events`` are logged as run
    events (``{"event": name, ...}``), e.g. each rung of a solver-failure ladder.
    """

    u: np.ndarray  # [m/s, rad/s]
    info: dict[str, Any] = field(default_factory=dict)
    brake: bool = False
    replan: bool = False
    events: tuple[dict[str, Any], ...] = ()
