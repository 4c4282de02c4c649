"""mjnav.control.pid.PIDTracker: the distance and heading loops, anti-windup, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjnav.config import PIDConfig, RobotConfig
from mjnav.control import PIDTracker
from mjnav.types import Plan

ROBOT = RobotConfig()  # v_max 0.8, omega_max 2.0


def _straight(
    speed: float = 0.5,
    heading: float = 0.0,
    start=(0.0, 0.0),
    duration: float = 20.0,
    dt: float = 0.2,
) -> Plan:
    n = round(duration / dt)
    t = np.arange(n + 1) * dt
    s = speed * t
    states = np.column_stack(
        [
            start[0] + s * math.cos(heading),
            start[1] + s * math.sin(heading),
            np.full(n + 1, heading),
        ]
    )
    commands = np.column_stack([np.full(n, speed), np.zeros(n)])
    return Plan(t, states, commands, np.zeros((n + 1, 4)), "test", 0.0)


def _tracker(**gains) -> PIDTracker:
    return PIDTracker(PIDConfig(**gains), ROBOT, dt=0.1)


@pytest.mark.parametrize("heading", [0.0, 0.7, -2.5, math.pi])
@pytest.mark.parametrize("speed", [0.3, 0.5])
def test_zero_error_gives_the_plan_command(speed, heading):
    plan = _straight(speed, heading, start=(1.0, -2.0))
    tr = _tracker()
    tr.reset(plan)
    for t in (0.0, 0.1, 0.2, 3.0):  # on the reference at its own time
        u = tr.track(plan.state_at(t), t, plan).u
        assert u[0] == pytest.approx(speed, abs=1e-12)
        assert u[1] == pytest.approx(0.0, abs=1e-12)


def test_zero_error_at_start_is_exact():
    plan = _straight(0.5)
    tr = _tracker()
    tr.reset(plan)
    ctl = tr.track(np.array([0.0, 0.0, 0.0]), 0.0, plan)
    np.testing.assert_array_equal(ctl.u, (0.5, 0.0))
    assert ctl.info == {"e_along": 0.0, "e_heading": 0.0}


def test_heading_error_hand_computed():
    """Facing 0.2 rad left of a path along +x: e_heading = -0.2, omega = kp * e = -0.8, and
    the speed is scaled by cos(e_heading)."""
    plan = _straight(0.5)
    tr = _tracker(kp_heading=4.0, kd_heading=0.1)
    tr.reset(plan)
    ctl = tr.track(np.array([0.0, 0.0, 0.2]), 0.0, plan)
    assert ctl.info["e_heading"] == pytest.approx(-0.2, abs=1e-12)
    np.testing.assert_allclose(ctl.u, (0.5 * math.cos(0.2), -0.8), atol=1e-12)


@pytest.mark.parametrize(
    ("pose", "sign"),
    [
        ((0.0, 0.0, 0.3), -1.0),  # heading left of the path: turn right
        ((0.0, 0.0, -0.3), 1.0),  # heading right of the path: turn left
        ((0.0, -0.2, 0.0), 1.0),  # right of the path, parallel: the carrot is to the left
        ((0.0, 0.2, 0.0), -1.0),  # left of the path: the carrot is to the right
        ((0.0, 0.0, 3.0), -1.0),  # nearly reversed, just left of pi: the short way is right
        ((0.0, 0.0, -3.0), 1.0),
    ],
)
def test_heading_error_sign_gives_turning_sign(pose, sign):
    plan = _straight(0.5)
    tr = _tracker()
    tr.reset(plan)
    w = tr.track(np.array(pose), 0.0, plan).u[1]
    assert np.sign(w) == sign
    assert abs(w) > 0.1


def test_distance_error_changes_speed():
    plan = _straight(0.5)
    behind = _tracker(ki_dist=0.0)
    behind.reset(plan)
    ahead = _tracker(ki_dist=0.0)
    ahead.reset(plan)
    # 0.1 m behind / ahead of the reference at t = 1 s (x = 0.5), on the path
    u_behind = behind.track(np.array([0.4, 0.0, 0.0]), 1.0, plan).u
    u_ahead = ahead.track(np.array([0.6, 0.0, 0.0]), 1.0, plan).u
    assert u_behind[0] == pytest.approx(0.5 + 1.5 * 0.1, abs=1e-12)
    assert u_ahead[0] == pytest.approx(0.5 - 1.5 * 0.1, abs=1e-12)


def test_integrator_clamped_at_integral_limit():
    """A constant heading error of 0.1 rad that never saturates omega: the integrator grows by
    0.01 per step and stops at integral_limit, so omega settles at kp e + ki limit."""
    plan = _straight(0.5, duration=60.0)
    tr = _tracker(kp_heading=1.0, ki_heading=0.1, kd_heading=0.0, integral_limit=0.5)
    tr.reset(plan)
    ws = [tr.track(np.array([0.0, 0.0, -0.1]), 0.1 * k, plan).u[1] for k in range(300)]
    assert ws[0] == pytest.approx(0.1, abs=1e-12)
    assert ws[10] == pytest.approx(0.1 + 0.1 * 0.1, abs=1e-12)  # 10 steps of 0.01
    assert ws[-1] == pytest.approx(0.1 + 0.1 * 0.5, abs=1e-12)  # clamped, not 0.1 + 0.1 * 3
    assert max(ws) == pytest.approx(0.15, abs=1e-12)


def test_anti_windup_under_long_saturated_error():
    """omega saturated at -2 for 10 s (e = -1 rad, kp = 4): integration stops while saturated,
    so once the error is gone the integral term is what one step added (-0.1), far inside
    ki * integral_limit (-0.5), and the robot is not thrown the other way."""
    plan = _straight(0.5, duration=60.0)
    tr = _tracker(kp_heading=4.0, ki_heading=1.0, kd_heading=0.0, integral_limit=0.5)
    tr.reset(plan)
    for k in range(100):
        u = tr.track(np.array([0.0, 0.0, 1.0]), 0.1 * k, plan).u
        assert u[1] == -2.0
    w_after = tr.track(np.array([0.0, 0.0, 0.0]), 10.0, plan).u[1]
    assert abs(w_after) <= 1.0 * 0.5
    assert w_after == pytest.approx(-0.1, abs=1e-12)


def test_reset_clears_the_integrators():
    plan = _straight(0.5, duration=60.0)
    tr = _tracker(kp_heading=1.0, ki_heading=0.1, kd_heading=0.0)
    tr.reset(plan)
    for k in range(100):
        tr.track(np.array([0.0, 0.0, -0.1]), 0.1 * k, plan)
    tr.reset(plan)
    assert tr.track(np.array([0.0, 0.0, 0.0]), 0.0, plan).u[1] == pytest.approx(0.0, abs=1e-12)


def test_derivative_term_uses_the_change_of_error():
    plan = _straight(0.5)
    tr = _tracker(kp_heading=0.0, ki_heading=0.0, kd_heading=0.1)
    tr.reset(plan)
    assert tr.track(np.array([0.0, 0.0, 0.0]), 0.0, plan).u[1] == 0.0  # no history yet
    # the error goes from 0 to -0.2 in one step of 0.1 s: kd * de/dt = 0.1 * -2
    w = tr.track(np.array([0.05, 0.0, 0.2]), 0.1, plan).u[1]
    assert w == pytest.approx(-0.2, abs=1e-12)


def test_outputs_within_robot_limits():
    robot = RobotConfig(v_max=0.6, omega_max=1.2)
    plan = _straight(0.9, heading=0.4, duration=30.0)  # faster than v_max
    tr = PIDTracker(
        PIDConfig(kp_dist=5.0, ki_dist=2.0, kp_heading=8.0, ki_heading=1.0), robot, dt=0.1
    )
    tr.reset(plan)
    rng = np.random.default_rng(2)
    vs, ws = [], []
    for k in range(400):
        t = 0.05 * k
        pose = plan.state_at(t) + rng.normal(0.0, [0.8, 0.8, 1.5])
        u = tr.track(pose, t, plan).u
        vs.append(u[0])
        ws.append(u[1])
    vs, ws = np.array(vs), np.array(ws)
    assert vs.min() >= 0.0 and vs.max() <= 0.6
    assert np.abs(ws).max() <= 1.2
    assert vs.max() == 0.6 and np.abs(ws).max() == 1.2  # the limits were reached
    # on the reference, a plan faster than v_max is clipped to v_max
    tr.reset(plan)
    np.testing.assert_allclose(tr.track(plan.state_at(1.0), 1.0, plan).u, (0.6, 0.0), atol=1e-12)
