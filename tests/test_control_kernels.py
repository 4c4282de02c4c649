"""The tracker's compiled per-step arithmetic (`mjnav.control.kernels`) against the NumPy code it
replaces, to the bit, on random inputs: a run with the kernels is the run without them."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from mjnav.config import LearningConfig, NMPCConfig, RobotConfig
from mjnav.control import kernels
from mjnav.control.ilc import IterativeLearner, projection
from mjnav.control.nmpc import NMPCProblem, NMPCTracker
from mjnav.maps.field import DistanceField
from mjnav.types import Plan, wrap_angle
from mjnav.world import Shape

DT = 0.1
BOUNDS = (0.0, 6.0, 0.0, 4.0)
SHAPES = [
    Shape("circle", 1.5, 1.2, radius=0.4),
    Shape("box", 4.0, 2.5, hx=0.5, hy=0.3, yaw=0.6),
    Shape("circle", 2.5, 3.0, radius=0.3),
]


@pytest.fixture(scope="module")
def problem():
    return NMPCProblem(NMPCConfig(), RobotConfig(), DT)


def test_wrap_is_wrap_angle():
    rng = np.random.default_rng(1)
    a = np.concatenate(
        [rng.uniform(-30, 30, 20000), np.pi * np.arange(-8, 9), [0.0, -0.0, 1e-300, -1e-17]]
    )
    expected = wrap_angle(a)
    got = np.array([kernels.wrap(x) for x in a])
    np.testing.assert_array_equal(got, expected)


def _random_plan(rng, steps):
    dt = rng.uniform(0.02, 0.2, steps)
    dt[rng.random(steps) < 0.1] = 0.0  # repeated times: zero spans
    times = rng.uniform(-1.0, 5.0) + np.concatenate([[0.0], np.cumsum(dt)])
    states = rng.normal(size=(steps + 1, 3)) * [3.0, 3.0, 4.0]
    commands = rng.normal(size=(steps, 2))
    return Plan(times, states, commands, np.zeros((steps + 1, 4)), "test", 0.0)


def test_horizon_reference_is_states_at_and_commands_at():
    rng = np.random.default_rng(2)
    n = 20
    for trial in range(300):
        plan = _random_plan(rng, int(rng.integers(1, 40)))
        t = rng.uniform(plan.times[0] - 1.0, plan.t_end + 0.5)
        if trial % 10 == 0:
            t = float(plan.times[rng.integers(len(plan.times))])  # on a knot
        dt = float(rng.choice([DT, rng.uniform(0.01, 0.3)]))
        tracker = SimpleNamespace(cfg=SimpleNamespace(horizon=n), dt=dt)
        z, v = NMPCTracker._reference(tracker, t, plan)
        z0, v0 = NMPCTracker._reference_numpy(tracker, t, plan)
        np.testing.assert_array_equal(z, z0)
        np.testing.assert_array_equal(v, v0)
    one = Plan(np.array([1.0]), np.array([[1.0, 2.0, 3.0]]), np.zeros((0, 2)), np.zeros((1, 4)),
               "test", 0.0)  # fmt: skip
    tracker = SimpleNamespace(cfg=SimpleNamespace(horizon=n), dt=DT, _reference_numpy=None)
    tracker._reference_numpy = lambda t, plan: NMPCTracker._reference_numpy(tracker, t, plan)
    z, v = NMPCTracker._reference(tracker, 0.5, one)
    assert z.shape == (n + 1, 3) and np.all(z == [1.0, 2.0, 3.0]) and np.all(v == 0.0)


def test_shifted_trajectories_are_the_numpy_interpolation():
    rng = np.random.default_rng(3)
    n = 20
    tracker = SimpleNamespace(cfg=SimpleNamespace(horizon=n), dt=DT)
    for trial in range(300):
        sol = SimpleNamespace(states=rng.normal(size=(n + 1, 3)), inputs=rng.normal(size=(n, 2)))
        t_sol = rng.uniform(0.0, 10.0)
        if trial % 3 == 0:  # whole steps later, as in the loop
            t = t_sol + DT * int(rng.integers(0, n + 3))
        else:
            t = t_sol + rng.uniform(-0.5, (n + 3) * DT)
        s, u = NMPCTracker._shifted(tracker, sol, t_sol, t)
        s0, u0 = NMPCTracker._shifted_reference(tracker, sol, t_sol, t)
        np.testing.assert_array_equal(s, s0)
        np.testing.assert_array_equal(u, u0)


def test_pack_guess_is_the_initial_guess(problem):
    rng = np.random.default_rng(4)
    n = problem.n
    for _ in range(50):
        x0, u_prev = rng.normal(size=3), rng.normal(size=2)
        states, inputs = rng.normal(size=(n + 1, 3)), rng.normal(size=(n, 2))
        np.testing.assert_array_equal(
            problem.initial_guess(x0, u_prev, states, inputs),
            problem.initial_guess_reference(x0, u_prev, states, inputs),
        )
    wide = rng.normal(size=(n + 3, 5))  # extra rows and columns are not read
    np.testing.assert_array_equal(
        problem.initial_guess(x0, u_prev, wide, wide),
        problem.initial_guess_reference(x0, u_prev, wide, wide),
    )
    one = rng.normal(size=(1, 3))  # a single row broadcasts, as NumPy's assignment does
    np.testing.assert_array_equal(
        problem.initial_guess(x0, u_prev, one, inputs),
        problem.initial_guess_reference(x0, u_prev, one, inputs),
    )


@pytest.mark.parametrize("from_mask", [False, True])
def test_half_planes_are_the_numpy_planes(problem, from_mask):
    field = DistanceField.from_shapes(BOUNDS, SHAPES, 0.05)
    if from_mask:  # no shapes: the gradient's direction
        gx, gy = np.meshgrid(*field.nodes())
        occupied = np.zeros(field.shape, dtype=bool)
        for sh in SHAPES:
            occupied |= sh.signed_distance(gx, gy) <= 0
        field = DistanceField.from_mask(occupied, BOUNDS, 0.05)
    rng = np.random.default_rng(5)
    fast = SimpleNamespace(problem=problem, field=field, _floor_shift=0.0)
    slow = SimpleNamespace(problem=problem, field=field, _floor_shift=0.0)
    shifted = 0
    for trial in range(400):
        pose = np.array([rng.uniform(-0.5, 6.5), rng.uniform(-0.5, 4.5), rng.uniform(-4, 4)])
        if trial % 4 == 0:  # at a surface: the floor is lowered
            pose[:2] = [1.5 + 0.4 + rng.uniform(-0.05, 0.05), 1.2]
        guess = rng.normal(size=problem.layout.size)
        guess[problem._x_at[:, 0]] = pose[0] + rng.normal(scale=0.5, size=problem.n + 1)
        guess[problem._x_at[:, 1]] = pose[1] + rng.normal(scale=0.5, size=problem.n + 1)
        warm = bool(trial % 2)
        planes = NMPCTracker._planes(fast, guess, pose, warm)
        planes0 = NMPCTracker._planes_reference(slow, guess, pose, warm)
        np.testing.assert_array_equal(planes, planes0)
        assert fast._floor_shift == slow._floor_shift
        shifted += slow._floor_shift > 0
    assert shifted > 20


@pytest.mark.parametrize("space", ["velocity", "state"])
@pytest.mark.parametrize("units", ["step", "second"])
def test_window_terms_are_window_error_and_projection(space, units):
    rng = np.random.default_rng(6)
    cfg = replace(LearningConfig(), space=space, gain_units=units)
    learner = IterativeLearner(cfg, DT)
    twin = IterativeLearner(cfg, DT)
    pose = np.zeros(3)
    for step in range(60):
        u = rng.normal(size=2)
        nxt = pose + rng.normal(scale=[0.05, 0.05, 0.4])
        nxt[2] = wrap_angle(nxt[2]) if step % 3 else nxt[2]  # wrapped and unwrapped headings
        for ln in (learner, twin):
            ln._push(pose, u, nxt, nxt)
        e, b, g = learner.window_terms()
        e0, b0 = twin.window_error()
        g0 = projection(b0, len(twin._inputs), twin.m, twin.scale, DT)
        np.testing.assert_array_equal(b, b0)
        np.testing.assert_array_equal(g, g0)
        np.testing.assert_array_equal(e, e0)
        assert b.flags.c_contiguous == b0.flags.c_contiguous  # the same BLAS call
        delta = rng.normal(size=learner.delta.size)
        learner.delta[:], twin.delta[:] = delta, delta
        pose = nxt


def test_the_learner_is_the_same_with_the_kernels_as_without():
    """Whole `observe` sequences: the compiled window against `window_error` + `projection`."""
    rng = np.random.default_rng(7)
    fast = IterativeLearner(LearningConfig(), DT)
    slow = IterativeLearner(LearningConfig(), DT)

    def reference(ln=slow):
        e, b = ln.window_error()
        return e, b, projection(b, len(ln._inputs), ln.m, ln.scale, DT)

    slow.window_terms = reference
    pose = np.zeros(3)
    for _ in range(80):
        u = rng.normal(size=2)
        nxt = pose + DT * np.array([u[0] * np.cos(pose[2]) + 0.1, u[0] * np.sin(pose[2]), u[1]])
        assert fast.observe(pose, u, nxt, nxt) == slow.observe(pose, u, nxt, nxt)
        np.testing.assert_array_equal(fast.delta, slow.delta)
        np.testing.assert_array_equal(fast.model_disturbance(), slow.model_disturbance())
        pose = nxt


def test_violation_and_finiteness_are_numpys():
    from mjnav.control.nmpc.problem import violation_reference

    rng = np.random.default_rng(8)
    for trial in range(400):
        n, m = int(rng.integers(0, 30)), int(rng.integers(0, 30))
        g, w = rng.normal(size=n), rng.normal(size=m)
        lbg, ubg = rng.normal(size=n) - 1.0, rng.normal(size=n) + 1.0
        lbx, ubx = rng.normal(size=m) - 1.0, rng.normal(size=m) + 1.0
        for a in (lbg, ubg, lbx, ubx):  # unbounded sides, equalities
            a[rng.random(a.size) < 0.2] = rng.choice([np.inf, -np.inf])
        if n:
            ubg[rng.random(n) < 0.2] = lbg[rng.random(n) < 0.2].sum() if trial % 7 else 0.0
        for a in (g, w):  # non-finite points: NaN wherever it shows, as NumPy's
            if trial % 5 == 0 and a.size:
                a[rng.integers(a.size)] = rng.choice([np.nan, np.inf, -np.inf])
        got = kernels.violation(lbg, g, ubg, lbx, w, ubx)
        expected = violation_reference(lbg, g, ubg, lbx, w, ubx)
        assert got == expected or (np.isnan(got) and np.isnan(expected)), (got, expected)
        for a in (g, w):
            assert kernels.all_finite(a) == bool(np.all(np.isfinite(a)))


def test_pairwise_sum_is_numpys_sum():
    rng = np.random.default_rng(7)
    for n in [*range(0, 300), 1000, 4097]:
        a = rng.normal(size=n) * 10.0 ** rng.integers(-9, 9, n)  # magnitudes that round
        assert kernels.pairwise_sum(a, 0, n) == np.sum(a), n  # exact
        if n > 3:
            assert kernels.pairwise_sum(a, 2, n - 3) == np.sum(a[2 : n - 1]), n


def test_slack_sums_are_the_numpy_expression():
    rng = np.random.default_rng(8)
    for n in (1, 7, 8, 9, 20, 40, 129):
        controls = rng.uniform(0.0, 0.3, (n, 4)) * (rng.random((n, 4)) < 0.6)  # zeros too
        got = kernels.slack_sums(controls, 2, 1e-3)
        for c in range(2):
            sl = controls[:, 2 + c]
            assert got[c] == float(np.sum(sl**2 + 1e-3 * sl)), (n, c)
