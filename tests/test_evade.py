"""mjnav.control.evade and the NMPC's evasive rung: out of a moving obstacle's path, not
stopped in it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mjnav.config import LearningConfig, NMPCConfig, RobotConfig
from mjnav.control import evade
from mjnav.control.nmpc import NMPCTracker
from mjnav.maps import DistanceField
from mjnav.types import Plan
from mjnav.world import Shape

ROBOT = RobotConfig()
DT = 0.1
CROSSER = Shape("circle", 0.0, -1.5, radius=0.35)  # to the robot's right, coming at it
UP = np.array([[0.0, 0.6]])  # [m/s]


def test_threatened_only_by_what_comes_at_a_standing_robot():
    kw = dict(radius=0.25, keep=0.05, dt=DT, steps=20)  # 2 s ahead
    assert evade.threatened(np.zeros(3), [CROSSER], UP, **kw)  # within 0.05 m at 1.4 s
    assert not evade.threatened(np.zeros(3), [CROSSER], -UP, **kw)  # driving away
    assert not evade.threatened(np.zeros(3), [CROSSER], None, **kw)  # speed unknown
    assert not evade.threatened(np.zeros(3), [CROSSER], np.zeros((1, 2)), **kw)  # standing
    far = replace(CROSSER, cy=-5.0)
    assert not evade.threatened(np.zeros(3), [far], UP, **kw)  # not within the horizon


def test_escape_leaves_the_path_and_keeps_off_the_static_world():
    wall = DistanceField.from_shapes((-3.0, 3.0, -3.0, 3.0), (Shape("box", 1.0, 0.0, hx=0.1,
                                                                    hy=3.0),), 0.05)  # fmt: skip
    u, clear = evade.escape(np.zeros(3), np.zeros(2), [CROSSER], UP, ROBOT, dt=DT, steps=20,
                            field=wall)  # fmt: skip
    assert clear > 0.05  # the best command keeps the footprint clear for the whole horizon
    # the robot faces +x, the obstacle comes up the y axis at x = 0 and a wall stands at
    # x = 0.9: the way out is backwards (or a turn), not forwards into the wall
    assert u[0] < 0
    again = evade.escape(np.zeros(3), np.zeros(2), [CROSSER], UP, ROBOT, dt=DT, steps=20,
                         field=wall)  # fmt: skip
    np.testing.assert_array_equal(u, again[0])  # deterministic


def test_a_fast_robot_escapes_forwards_it_cannot_reverse_in_time():
    """Driving at 0.8 m/s with a mover coming down just ahead: a robot that could reverse at
    once would back away; within the rate limits (1.5 m/s^2) reversing first carries it on
    under the mover while it brakes, so the fan keeps going forwards and turns away."""
    down = Shape("circle", 0.3, 1.1, radius=0.35)
    vel = np.array([[0.0, -0.5]])
    moving = np.array([0.8, 0.0])
    kw = dict(dt=DT, steps=20)
    u_instant, _ = evade.escape(np.zeros(3), moving, [down], vel, ROBOT, **kw)
    u, clear = evade.escape(np.zeros(3), moving, [down], vel, ROBOT, accel=(1.5, 6.0), **kw)
    assert u_instant[0] < 0  # the instant model backs away
    assert u[0] > 0.5 and u[1] < 0 and clear > 0.25  # the rate-limited one drives on, right


def _hold_plan(steps=50):
    t = DT * np.arange(steps + 1)
    return Plan(t, np.zeros((steps + 1, 3)), np.zeros((steps, 2)), np.zeros((steps + 1, 4)),
                "test", 0.0)  # fmt: skip


@pytest.mark.parametrize("coming", [True, False])
def test_a_failing_tracker_evades_a_crossing_obstacle_and_stops_when_nothing_comes(coming):
    """A tracker whose every solve fails (max_iter = 1): with an obstacle coming at the
    standing robot the rung is evade and the robot keeps clear; with none, a safe stop."""
    vel = UP if coming else -UP

    def obstacles(t):
        return [replace(CROSSER, cy=CROSSER.cy + vel[0, 1] * t)]

    # fatrop starved of iterations fails at every step; the SQP would not (at rest on a hold
    # plan the guess already meets its KKT test)
    cfg = replace(NMPCConfig(), solver="fatrop", max_iter=1)
    tracker = NMPCTracker(cfg, LearningConfig(enabled=False), ROBOT, DT, obstacles=obstacles)
    plan = _hold_plan()
    tracker.reset(plan)
    pose, rungs, gaps = np.zeros(3), [], []
    for k in range(30):
        t = DT * k
        c = tracker.track(pose, t, plan)
        rungs.append(c.info["rung"])
        u = np.zeros(2) if c.brake else c.u
        pose = pose + DT * np.array([u[0] * np.cos(pose[2]), u[0] * np.sin(pose[2]), u[1]])
        gaps.append(obstacles(t + DT)[0].signed_distance(*pose[:2]) - ROBOT.radius)
    if coming:
        assert "evade" in rungs and min(gaps) > 0.0  # never hit
        assert [e["event"] for e in c.events] in (["nmpc_evade"], ["nmpc_safe_stop"])
    else:
        assert set(rungs) == {"safe_stop"}
        np.testing.assert_array_equal(pose, np.zeros(3))  # it stood still


def test_a_threatened_robot_evades_at_the_first_failure_not_on_the_stale_fallback():
    """The solver fails once while a feasible earlier solution still has inputs left (the
    fallback rung would apply them): with an obstacle coming at the robot the rung is evade
    at that very step, not the fallback planned before the obstacle came."""
    vel = UP

    def obstacles(t):
        return [replace(CROSSER, cy=CROSSER.cy + vel[0, 1] * t)]

    tracker = NMPCTracker(NMPCConfig(), LearningConfig(enabled=False), ROBOT, DT,
                          obstacles=obstacles)  # fmt: skip
    plan = _hold_plan()
    tracker.reset(plan)
    first = tracker.track(np.zeros(3), 0.0, plan)
    assert first.info["rung"] == "solution"  # a feasible solution, inputs for N steps
    failed = replace(tracker._last, ok=False, success=False)
    tracker.problem.solve = lambda p, guess: failed  # every later solve fails
    c = tracker.track(np.zeros(3), DT, plan)
    assert c.info["rung"] == "evade"
    assert [e["event"] for e in c.events] == ["nmpc_evade"]
