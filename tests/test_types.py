"""mjnav.types.Plan: interpolation of states, commands and measurements."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjnav.types import Plan, clip_float, wrap_angle

PI = math.pi


def _plan() -> Plan:
    """Two steps of 1 s: along +x, a quarter turn, then 2 m along +y."""
    return Plan(
        times=np.array([1.0, 2.0, 3.0]),
        states=np.array([[0.0, 0.0, 0.0], [1.0, 0.0, PI / 2], [1.0, 2.0, PI]]),
        commands=np.array([[1.0, PI / 2], [2.0, PI / 2]]),
        measurements=np.array([[5.0, 0.4, 2.0, -1.0], [4.0, 0.8, 1.0, 1.0], [2.0, 1.2, 3.0, 0.0]]),
        planner="test",
        wall_time_s=0.0,
    )


def test_plan_properties():
    p = _plan()
    assert p.steps == 2
    assert p.t_end == 3.0
    assert p.length_m == pytest.approx(3.0, abs=1e-12)


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (1.0, (0.0, 0.0, 0.0)),
        (1.5, (0.5, 0.0, PI / 4)),
        (1.25, (0.25, 0.0, PI / 8)),
        (2.0, (1.0, 0.0, PI / 2)),
        (2.25, (1.0, 0.5, 5 * PI / 8)),
        (2.75, (1.0, 1.5, 7 * PI / 8)),
        (3.0, (1.0, 2.0, PI)),
    ],
)
def test_state_at_interpolates(t, expected):
    np.testing.assert_allclose(_plan().state_at(t), expected, atol=1e-12)


@pytest.mark.parametrize(("t", "row"), [(-5.0, 0), (0.999, 0), (3.001, 2), (100.0, 2)])
def test_state_at_clips(t, row):
    p = _plan()
    np.testing.assert_array_equal(p.state_at(t), p.states[row])


def test_state_at_returns_a_copy():
    p = _plan()
    s = p.state_at(1.0)
    s[0] = 99.0
    assert p.states[0, 0] == 0.0


@pytest.mark.parametrize(
    ("a", "expected"),
    [(0.25, PI - 0.1), (0.5, PI), (0.75, -PI + 0.1), (1.0, -PI + 0.2)],
)
def test_heading_interpolates_across_the_seam(a, expected):
    """From 180 - 11.5 degrees to -180 + 11.5 degrees is a 23 degree turn through +-pi, not a
    337 degree turn through 0."""
    p = Plan(
        times=np.array([0.0, 1.0]),
        states=np.array([[0.0, 0.0, PI - 0.2], [-1.0, 0.0, -PI + 0.2]]),
        commands=np.array([[1.0, 0.4]]),
        measurements=np.zeros((2, 4)),
        planner="test",
        wall_time_s=0.0,
    )
    th = p.state_at(a)[2]
    assert -PI < th <= PI
    assert wrap_angle(th - expected) == pytest.approx(0.0, abs=1e-12)
    assert abs(th) > PI - 0.2 - 1e-12  # never swings through 0
    assert p.state_at(a)[0] == pytest.approx(-a, abs=1e-12)


def test_heading_interpolates_across_the_seam_the_other_way():
    p = Plan(
        times=np.array([0.0, 2.0]),
        states=np.array([[0.0, 0.0, -PI + 0.1], [0.0, 0.0, PI - 0.3]]),
        commands=np.array([[0.0, -0.2]]),
        measurements=np.zeros((2, 4)),
        planner="test",
        wall_time_s=0.0,
    )
    assert p.state_at(1.0)[2] == pytest.approx(PI - 0.1, abs=1e-12)


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (-1.0, (1.0, PI / 2)),  # before the start: the first command
        (1.0, (1.0, PI / 2)),
        (1.999, (1.0, PI / 2)),
        (2.0, (2.0, PI / 2)),  # a step boundary starts the next command
        (2.999, (2.0, PI / 2)),
        (3.0, (0.0, 0.0)),  # the end: stop
        (50.0, (0.0, 0.0)),
    ],
)
def test_command_at(t, expected):
    np.testing.assert_array_equal(_plan().command_at(t), expected)


def test_command_at_empty_plan_is_zero():
    p = Plan(np.array([0.0]), np.zeros((1, 3)), np.zeros((0, 2)), np.zeros((1, 4)), "t", 0.0)
    np.testing.assert_array_equal(p.command_at(0.0), (0.0, 0.0))
    np.testing.assert_array_equal(p.state_at(4.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (0.0, (5.0, 0.4, 2.0, -1.0)),  # clipped
        (1.5, (4.5, 0.6, 1.5, 0.0)),
        (2.5, (3.0, 1.0, 2.0, 0.5)),
        (2.75, (2.5, 1.1, 2.5, 0.25)),
        (9.0, (2.0, 1.2, 3.0, 0.0)),  # clipped
    ],
)
def test_measurement_at(t, expected):
    np.testing.assert_allclose(_plan().measurement_at(t), expected, atol=1e-12)


def test_measurement_bearings_interpolate_across_the_seam():
    p = Plan(
        times=np.array([0.0, 1.0]),
        states=np.zeros((2, 3)),
        commands=np.zeros((1, 2)),
        measurements=np.array([[4.0, PI - 0.2, 2.0, -PI + 0.1], [2.0, -PI + 0.2, 1.0, PI - 0.3]]),
        planner="test",
        wall_time_s=0.0,
    )
    m = p.measurement_at(0.75)
    assert m[0] == pytest.approx(2.5, abs=1e-12)
    assert m[2] == pytest.approx(1.25, abs=1e-12)
    assert m[1] == pytest.approx(-PI + 0.1, abs=1e-12)
    assert m[3] == pytest.approx(PI - 0.2, abs=1e-12)


def test_single_state_plan_holds():
    p = Plan(
        np.array([2.0]),
        np.array([[1.0, 2.0, 0.5]]),
        np.zeros((0, 2)),
        np.array([[3.0, 0.1, 4.0, -0.1]]),
        "t",
        0.0,
    )
    np.testing.assert_array_equal(p.state_at(0.0), (1.0, 2.0, 0.5))
    np.testing.assert_array_equal(p.measurement_at(7.0), (3.0, 0.1, 4.0, -0.1))
    assert p.steps == 0
    assert p.length_m == 0.0


def test_states_and_commands_at_many_times_equal_the_one_at_a_time_reference():
    """The tracker's horizon lookup (one vectorised pass) against `state_at` / `command_at`
    called per time: before, inside, at the knots and after the plan, heading across +-pi."""
    rng = np.random.default_rng(3)
    n = 30
    times = 2.0 + np.cumsum(rng.uniform(0.05, 0.2, n + 1))
    heading = np.cumsum(rng.uniform(-0.6, 0.6, n + 1)) + 3.0  # crosses pi
    states = np.column_stack([rng.normal(size=(n + 1, 2)).cumsum(axis=0), heading])
    states[:, 2] = (states[:, 2] + np.pi) % (2 * np.pi) - np.pi
    plan = Plan(times, states, rng.normal(size=(n, 2)), np.zeros((n + 1, 4)), "test", 0.0)
    ts = np.concatenate([rng.uniform(times[0] - 1, times[-1] + 1, 500), times, [times[-1]]])
    z = plan.states_at(ts)
    v = plan.commands_at(ts)
    for k, t in enumerate(ts):
        ref = plan.state_at(float(t))
        np.testing.assert_allclose(z[k, :2], ref[:2], rtol=0, atol=1e-12)
        assert abs(np.angle(np.exp(1j * (z[k, 2] - ref[2])))) < 1e-12
        np.testing.assert_array_equal(v[k], plan.command_at(float(t)))
    one = Plan(times[:1], states[:1], np.zeros((0, 2)), np.zeros((1, 4)), "test", 0.0)
    np.testing.assert_array_equal(one.states_at([0.0, 5.0]), np.tile(states[0], (2, 1)))
    np.testing.assert_array_equal(one.commands_at([0.0]), np.zeros((1, 2)))


# ---------------------------------------------------------------- the scalar paths, to the bit


def _bits_equal(a, b):
    return (a == b and math.copysign(1, a) == math.copysign(1, b)) or (a != a and b != b)


def _scalar_edges():
    rng = np.random.default_rng(0)
    vals = [*rng.normal(0, 5, 20000), *rng.normal(0, 1e6, 2000), *rng.uniform(-1e-300, 1e-300, 200)]
    vals += [k * PI for k in range(-40, 41)] + [np.nextafter(k * PI, 0.0) for k in range(-40, 41)]
    return [*vals, 0.0, -0.0, math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324]


def test_wrap_angle_of_one_float_is_the_numpy_form():
    with np.errstate(invalid="ignore"):
        for v in _scalar_edges():
            ref = float(np.pi - np.mod(np.pi - np.asarray(v, dtype=float), 2 * np.pi))
            for x in (float(v), np.float64(v)):
                got = wrap_angle(x)
                assert type(got) is float and _bits_equal(got, ref), (v, got, ref)


@pytest.mark.parametrize(
    ("lo", "hi"),
    [(-1.5, 1.5), (-0.0, 0.0), (0.0, -0.0), (0.0, 1.0), (-1.0, -0.0), (2.0, 1.0),
     (-math.inf, math.inf), (math.nan, 1.0), (0.0, math.nan)],
)  # fmt: skip
def test_clip_float_is_numpys_clip_with_scalar_bounds(lo, hi):
    vals = [*_scalar_edges()[::7], lo, hi, 0.0, -0.0]
    arr = np.clip(np.array(vals), lo, hi)
    for x, a in zip(vals, arr, strict=True):
        got = clip_float(float(x), lo, hi)
        assert _bits_equal(got, float(np.clip(x, lo, hi))) and _bits_equal(got, float(a))


def _index_numpy(plan, t):
    """`Plan._index` as it was, in NumPy."""
    tt = float(np.clip(t, plan.times[0], plan.times[-1]))
    i = int(np.clip(np.searchsorted(plan.times, tt, side="right") - 1, 0, len(plan.times) - 2))
    span = plan.times[i + 1] - plan.times[i]
    return i, 0.0 if span <= 0 else (tt - plan.times[i]) / span


@pytest.mark.parametrize("seed", range(20))
def test_plan_index_and_interpolation_are_the_numpy_forms(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 40))
    times = np.cumsum(rng.uniform(0.0 if seed % 3 == 0 else 0.05, 0.2, n)) + rng.uniform(0, 5)
    states = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-PI, PI, n)])
    meas = rng.uniform(-PI, PI, (n, 4))
    plan = Plan(times, states, np.zeros((n - 1, 2)), meas, "test", 0.0)
    for t in [*rng.uniform(times[0] - 1, times[-1] + 1, 50), *times, times[0] - 0.0, -0.0]:
        i, a = plan._index(t)
        ri, ra = _index_numpy(plan, t)
        assert i == ri and _bits_equal(float(a), float(ra))
        z0, z1 = states[ri], states[ri + 1]
        th = z0[2] + ra * wrap_angle(z1[2] - z0[2])
        ref = np.array([z0[0] + ra * (z1[0] - z0[0]), z0[1] + ra * (z1[1] - z0[1]),
                        wrap_angle(th)])  # fmt: skip
        assert np.array_equal(plan.state_at(t), ref)


def test_plan_read_in_python_floats_is_numpys_interpolation():
    """`state_at`, `measurement_at` and `command_at` of a float64 plan (Python floats and
    bisect) against the same plan read through NumPy (its float rows hidden), to the bit:
    repeated times, the ends, outside the plan, NaN."""
    rng = np.random.default_rng(31)
    for trial in range(400):
        n = int(rng.integers(2, 40))
        t0, dt = rng.uniform(0, 20), float(rng.choice([0.1, 0.02, 0.05]))
        times = t0 + dt * np.arange(n)
        if trial % 7 == 0:
            times[n // 2] = times[n // 2 - 1]  # a step of zero length
        args = (times, rng.normal(size=(n, 3)) * 3, rng.normal(size=(n - 1, 2)),
                rng.normal(size=(n, 4)) * 3, "test", 0.0)  # fmt: skip
        fast, slow = Plan(*args), Plan(*args)
        object.__setattr__(slow, "_rows", None)  # NumPy's path
        assert fast._rows is not None
        for t in [*rng.uniform(t0 - 1, t0 + dt * n + 1, size=8), t0, times[-1], math.nan]:
            for name in ("state_at", "measurement_at", "command_at"):
                a, b = getattr(fast, name)(t), getattr(slow, name)(t)
                np.testing.assert_array_equal(a, b)
