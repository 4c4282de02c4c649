"""Tube NMPC: the problem (eqs. 22-25), the tube (eq. 24), the failure ladder, closed loop."""

from dataclasses import replace

import numpy as np
import pytest

from mjnav.build import build_navigator
from mjnav.config import LearningConfig, NMPCConfig, RobotConfig, load_config
from mjnav.control.nmpc import NMPCProblem, NMPCTracker, terminal_matrix
from mjnav.control.nmpc.problem import N_DIST
from mjnav.disturbance import Disturbance
from mjnav.loop import run_episode
from mjnav.metrics import run_metrics
from mjnav.plants.kinematic import KinematicPlant
from mjnav.types import Plan
from mjnav.world import Shape, World

KIN = 'plant.kind="kinematic"'  # these closed-loop tests are about the tracker

DT = 0.1
ROBOT = RobotConfig()
NO_LEARNING = LearningConfig(enabled=False)


def straight_plan(speed=0.5, steps=80, y=0.0, heading=0.0):
    t = DT * np.arange(steps + 1)
    c, s = np.cos(heading), np.sin(heading)
    states = np.column_stack([speed * t * c, y + speed * t * s, np.full(steps + 1, heading)])
    commands = np.tile([speed, 0.0], (steps, 1))
    return Plan(t, states, commands, np.zeros((steps + 1, 4)), "test", 0.0)


def solve_once(problem, x0, u_prev, z, v, dist=None, obstacles=None):
    dist = np.zeros(N_DIST) if dist is None else dist
    obstacles = np.zeros((0, 3)) if obstacles is None else obstacles
    p = problem.params(x0, u_prev, z, v, dist, obstacles)
    return problem.solve(p, problem.initial_guess(x0, u_prev, z, v))


def straight_reference(n, speed=0.5, heading=0.0, y0=0.0):
    k = np.arange(n + 1)
    z = np.column_stack(
        [
            speed * DT * k * np.cos(heading),
            y0 + speed * DT * k * np.sin(heading),
            np.full(n + 1, heading),
        ]
    )
    return z, np.tile([speed, 0.0], (n, 1))


@pytest.fixture(scope="module")
def problem():
    return NMPCProblem(NMPCConfig(), ROBOT, DT)


# ------------------------------------------------------------------ eqs. 22-25


def test_terminal_cost_satisfies_eq25_on_the_tube():
    cfg = NMPCConfig()
    p, k = terminal_matrix(cfg, DT)
    vr = cfg.design_speed
    a = np.array([[1, 0, 0], [0, 1, vr * DT], [0, 0, 1.0]])
    b = np.array([[DT, 0], [0, 0], [0, DT]])
    q = np.diag([cfg.q_position, cfg.q_position, cfg.q_heading])
    r = np.diag([cfg.r_linear, cfg.r_angular])
    # the linearisation: P is the LQ cost-to-go, eq. 25 with equality
    acl = a + b @ k
    np.testing.assert_allclose(p, q + k.T @ r @ k + acl.T @ p @ acl, atol=1e-8)
    # the nonlinear unicycle, states sampled in the terminal set {e'Pe <= d}
    d = np.array([0, cfg.tube_radius, 0]) @ p @ np.array([0, cfg.tube_radius, 0])
    rng = np.random.default_rng(7)

    def err(x, z):
        dx, dy = x[0] - z[0], x[1] - z[1]
        cz, sz = np.cos(z[2]), np.sin(z[2])
        return np.array([cz * dx + sz * dy, -sz * dx + cz * dy, np.sin(x[2] - z[2])])

    samples = []
    for _ in range(3000):
        e = rng.standard_normal(3)
        e *= np.sqrt(d / (e @ p @ e)) * rng.uniform() ** (1 / 3)
        th = rng.uniform(-np.pi, np.pi)
        z = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), th])
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        x = np.array([*(z[:2] + rot @ e[:2]), th + e[2]])
        u = np.array([vr, 0.0]) + k @ err(x, z)
        x1 = x + DT * np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])
        z1 = z + DT * np.array([vr * np.cos(th), vr * np.sin(th), 0.0])
        stage = (
            cfg.q_position * np.sum((x[:2] - z[:2]) ** 2)
            + cfg.q_heading * 2 * (1 - np.cos(x[2] - th))
            + cfg.r_linear * (u[0] - vr) ** 2
            + cfg.r_angular * u[1] ** 2
        )
        samples.append((err(x, z) @ p @ err(x, z), err(x1, z1) @ p @ err(x1, z1), stage))
    jf0, jf1, stage = np.array(samples).T

    def worst(c):  # eq. 25: c J'_f(f(x, u)) + l(x, u) <= c J'_f(x)
        return np.max(c * (jf1 - jf0) + stage)

    assert worst(cfg.terminal_scale) <= 0.0
    assert worst(1.0) > 0.0  # the margin is needed: c = 1 fails off the linearisation


def test_on_the_reference_costs_nothing_and_follows_the_plan(problem):
    n = problem.n
    z, v = straight_reference(n)
    sol = solve_once(problem, z[0], v[0], z, v)
    assert sol.ok and sol.violation <= 1e-6
    assert sol.cost == pytest.approx(0.0, abs=1e-6)  # x = z, u = v => J = 0 (eq. 22)
    np.testing.assert_allclose(sol.inputs[0], [0.5, 0.0], atol=1e-4)


def test_disturbance_estimate_enters_the_model(problem):
    n = problem.n
    z, v = straight_reference(n)
    dist = np.array([0.1, -0.2, 0.0, 0.0, 0.0])  # [w_v, w_omega] known to the model
    sol = solve_once(problem, z[0], v[0] - dist[:2], z, v, dist=dist)
    assert sol.ok
    np.testing.assert_allclose(sol.inputs[0], [0.4, 0.2], atol=1e-4)  # u = v_ref - w_hat
    assert sol.cost == pytest.approx(0.0, abs=1e-6)


def test_tube_level_is_the_j_min_of_a_tube_radius_offset(problem):
    n, r = problem.n, problem.cfg.tube_radius
    z, v = straight_reference(n)
    j = {}
    for frac in (0.5, 1.0, 2.0):
        x0 = np.array([0.0, frac * r, 0.0])
        j[frac] = solve_once(problem, x0, v[0], z, v).cost
    d = problem.tube_level
    assert j[1.0] == pytest.approx(d, rel=0.1)  # the LQ value vs the NMPC's J_min
    assert j[0.5] < d < j[2.0]
    assert j[2.0] / j[0.5] == pytest.approx(16.0, rel=0.15)  # quadratic in the offset


def test_wheel_and_acceleration_limits_hold(problem):
    n = problem.n
    # a reference that asks for v = 0.8 and omega = 2 at once: wheel speed 0.8 + 0.2*2 > 1
    z = np.zeros((n + 1, 3))
    for k in range(1, n + 1):
        th = z[k - 1, 2]
        z[k] = z[k - 1] + DT * np.array([0.8 * np.cos(th), 0.8 * np.sin(th), 2.0])
    v = np.tile([0.8, 2.0], (n, 1))
    sol = solve_once(problem, z[0], np.zeros(2), z, v)
    assert sol.ok
    u = sol.inputs
    b, wmax = ROBOT.half_track, ROBOT.wheel_speed_max
    assert np.max(np.abs(u[:, 0] + b * u[:, 1])) <= wmax + 1e-6
    assert np.max(np.abs(u[:, 0] - b * u[:, 1])) <= wmax + 1e-6
    cfg = problem.cfg
    du = np.abs(np.diff(np.vstack([np.zeros(2), u]), axis=0))
    assert np.max(du[:, 0]) <= cfg.accel_max * DT + 1e-6
    assert np.max(du[:, 1]) <= cfg.alpha_max * DT + 1e-6
    # the bounds are active: without them the first step would jump to the reference
    assert du[0, 0] == pytest.approx(cfg.accel_max * DT, abs=1e-4)


def test_heading_error_is_wrapped():
    # reference heading -pi + 0.05, robot at pi - 0.05: 0.1 rad apart across the wrap
    tracker = NMPCTracker(NMPCConfig(), NO_LEARNING, ROBOT, DT)
    plan = straight_plan(heading=-np.pi + 0.05)
    c = tracker.track(np.array([0.0, 0.0, np.pi - 0.05]), 0.0, plan)
    assert c.info["rung"] == "solution"
    assert abs(c.u[1]) < 1.0  # a small correction, not a 2 pi turn
    assert c.u[1] > 0.0  # turning through pi, the short way
    # the same offset away from the wrap costs the same and gets the same command
    plan0 = straight_plan(heading=0.05)
    c0 = NMPCTracker(NMPCConfig(), NO_LEARNING, ROBOT, DT).track(
        np.array([0.0, 0.0, -0.05]), 0.0, plan0
    )
    assert c.info["J_min"] == pytest.approx(c0.info["J_min"], rel=1e-4)
    assert c.u[1] == pytest.approx(c0.u[1], abs=1e-4)


def test_obstacle_constraint_keeps_clear(problem):
    n = problem.n
    z, v = straight_reference(n, speed=0.5)
    keep = 0.3 + ROBOT.radius
    obstacles = np.array([[1.5, -0.1, keep]])  # just off the reference, ahead
    sol = solve_once(problem, z[0], v[0], z, v, obstacles=obstacles)
    assert sol.ok
    gaps = np.hypot(sol.states[1:, 0] - 1.5, sol.states[1:, 1] + 0.1) - keep
    assert np.min(gaps) >= -1e-6
    free = solve_once(problem, z[0], v[0], z, v)
    assert np.min(np.hypot(free.states[1:, 0] - 1.5, free.states[1:, 1] + 0.1)) < keep


def test_an_obstacle_out_of_reach_is_left_out_and_the_optimum_is_the_same(problem):
    """With ``obstacle_rows = "within_reach"``, `within_reach` drops a row whose keep-out the
    robot cannot touch within the horizon, and the solve then takes the solver without obstacle
    rows: the same first input (to the interior-point tolerance) as the solver that states the
    row. The default states every slot and builds one solver only."""
    assert [v.m for v in problem._variants] == [3] and not problem.reach_only
    problem = NMPCProblem(replace(NMPCConfig(), obstacle_rows="within_reach"), ROBOT, DT)
    assert [v.m for v in problem._variants] == [0, 3]
    n = problem.n
    z, v = straight_reference(n, speed=0.5)
    keep = 0.3 + ROBOT.radius + problem.cfg.obstacle_margin
    span = n * DT
    # an obstacle coming head-on at 0.4 m/s, 0.05 m beyond the farthest its keep-out reaches
    # when both close at full speed; and one 0.05 m nearer than that
    reach = keep + (problem.soft - problem.hard) + 0.2 + (ROBOT.v_max + 0.4) * span
    far = reach + 0.1 + 0.05
    near = reach - 0.05
    for gap, kept in ((far, 0), (near, 1)):
        rows = np.array([[gap, 0.0, keep, -0.4, 0.0]])
        assert len(problem.within_reach(z[0], np.zeros(N_DIST), rows)) == kept
    p = problem.params(z[0], v[0], z, v, np.zeros(N_DIST), np.array([[far, 0.0, keep, -0.4, 0.0]]))
    guess = problem.initial_guess(z[0], v[0], z, v)
    assert problem._variant_for(p).m == 0
    sol = problem.solve(p, guess)
    stated = problem._variants[-1]
    assert stated.m == problem.n_obs == 3
    row = problem.unpack(p)
    row["obs"][0] = [far, 0.0, keep, -0.4, 0.0]  # the row put back: the full solver states it
    p_full = np.concatenate([np.ravel(a) for a in row.values()])  # unpack's order = params'
    assert problem._variant_for(p_full) is stated
    full = problem.solve(p_full, guess)
    assert sol.ok and full.ok
    assert np.max(np.abs(sol.inputs[0] - full.inputs[0])) < 1e-4
    # the obstacle indeed never came near: its keep-out is inactive in the full solution
    t = DT * np.arange(n + 1)
    gaps = np.hypot(full.states[:, 0] - (far - 0.4 * t), full.states[:, 1]) - keep
    assert gaps.min() > 0.3


def test_the_initial_guess_stacks_each_stage_as_the_layout_says(problem):
    """The vectorised guess against the stage-by-stage reading of the layout."""
    rng = np.random.default_rng(3)
    n = problem.n
    x0, u_prev = rng.normal(size=3), rng.normal(size=2)
    states, inputs = rng.normal(size=(n + 1, 3)), rng.normal(size=(n, 2))
    guess = problem.initial_guess(x0, u_prev, states, inputs)
    lay = problem.layout
    want = np.zeros(lay.size)
    prev = u_prev
    for k in range(n + 1):
        want[lay.x_idx[k]] = [*(x0 if k == 0 else states[k]), *prev]
        if k < n:
            want[lay.u_idx[k]] = [*inputs[k], 0.0, 0.0]
            prev = inputs[k]
    np.testing.assert_array_equal(guess, want)


def test_non_finite_parameters_are_a_failed_solve_not_a_call(monkeypatch):
    """fatrop given a NaN iterates to its limit printing warnings (minutes): no solver is
    called (neither the SQP nor the interior point behind it)."""
    problem = NMPCProblem(NMPCConfig(), ROBOT, DT)
    calls = []
    monkeypatch.setattr(problem, "_variant_for", lambda p: calls.append(1))
    n = problem.n
    z, v = straight_reference(n, speed=0.5)
    x0 = np.array([0.0, np.nan, 0.0])
    p = problem.params(x0, v[0], z, v, np.zeros(N_DIST), np.zeros((0, 3)))
    sol = problem.solve(p, problem.initial_guess(z[0], v[0], z, v))
    assert not sol.ok and sol.verdict == "error"
    # the far-away placeholders of the unused obstacle slots sit at the pose: NaN too
    assert sol.error == "ValueError: non-finite x0, obs: not solved"
    assert calls == []  # the solver was not run
    guess = problem.initial_guess(z[0], v[0], z, v)
    guess[4] = np.inf
    p = problem.params(z[0], v[0], z, v, np.zeros(N_DIST), np.zeros((0, 3)))
    assert problem.solve(p, guess).error == "ValueError: non-finite initial guess: not solved"
    assert calls == []


def _crossing_pass(problem):
    """A mover coming down across the reference at 0.3 m/s, ahead: the solution's least gap
    [m] at each stage (centre distance minus the hard keep-out) and the solution."""
    n = problem.n
    z, v = straight_reference(n, speed=0.5)
    keep = 0.35 + ROBOT.radius + problem.cfg.obstacle_margin
    cx, cy, vy = 0.6, 0.9, -0.3  # reaches the reference's line at 3 s: after the horizon
    sol = solve_once(problem, z[0], v[0], z, v, obstacles=np.array([[cx, cy, keep, 0.0, vy]]))
    t = DT * np.arange(n + 1)
    gaps = np.hypot(sol.states[:, 0] - cx, sol.states[:, 1] - (cy + vy * t)) - keep
    return gaps[1:], sol


def test_a_moving_obstacle_is_kept_at_the_soft_margin_that_grows_with_the_prediction(problem):
    grown = NMPCProblem(replace(NMPCConfig(), obstacle_speed_uncertainty=1.0), ROBOT, DT)
    flat = NMPCProblem(replace(NMPCConfig(), obstacle_speed_uncertainty=0.0), ROBOT, DT)
    g_flat, s_flat = _crossing_pass(flat)
    g_grown, s_grown = _crossing_pass(grown)
    assert s_flat.ok and s_grown.ok
    soft = max(ROBOT.safety_margin, NMPCConfig().obstacle_margin) - NMPCConfig().obstacle_margin
    # without growth the soft margin (0.03 m beyond the hard floor) holds at every stage
    assert g_flat.min() >= soft - 1e-3
    # with growth (1.0 x 0.3 m/s x t, at most 0.2 m) the robot keeps more room the later it
    # passes: every stage with controls (the last has the hard floor only) keeps the grown
    # keep-out, and the closest approach is farther than without growth
    # short of it only by the slack the solution reports (a few mm near the end, where the
    # terminal cost pulls towards the reference)
    grow = np.minimum(0.3 * DT * np.arange(1, len(g_grown)), 0.2)
    given_up = s_grown.obstacle_slack[1:]
    assert np.all(g_grown[:-1] >= soft + grow - given_up - 1e-4)
    assert given_up.max() < 0.01
    assert g_grown.min() > g_flat.min() + 0.05


# ------------------------------------------------------------------ the failure ladder


def drive(tracker, plan, steps, pose=None, world=None, on_step=None):
    """Run tracker + kinematic plant (no disturbance); returns the controls and states."""
    world = world or World(load_config("paper-static", ["world.obstacles=[]"]).world)
    from mjnav.config import DisturbanceConfig

    plant = KinematicPlant(
        ROBOT, world, Disturbance(DisturbanceConfig(), np.random.default_rng(0)), DT
    )
    state = plant.reset(np.zeros(3) if pose is None else pose)
    tracker.reset(plan)
    out = []
    for k in range(steps):
        if on_step:
            on_step(k, tracker)
        c = tracker.track(state.pose, state.t, plan)
        state = plant.step(c.u, brake=c.brake)
        out.append((c, state))
    return out


def test_obstacle_on_the_reference_takes_fallback_then_safe_stop():
    blocked = {"on": False}

    def obstacles(t):  # appears on the reference, over the robot, at step 3
        return [Shape("circle", 1.0, 0.0, radius=0.8)] if blocked["on"] else []

    cfg = NMPCConfig()
    tracker = NMPCTracker(cfg, NO_LEARNING, ROBOT, DT, obstacles=obstacles)
    plan = straight_plan()

    seen = {}

    def on_step(k, tr):
        blocked["on"] = k >= 3
        if k == 3:
            seen["last"] = tr._last  # the last feasible solution, from step 2

    out = drive(tracker, plan, 8, on_step=on_step)
    rungs = [c.info["rung"] for c, _ in out]
    assert rungs[:3] == ["solution"] * 3
    assert rungs[3:5] == ["fallback"] * (cfg.max_failures - 1)
    assert rungs[5:] == ["safe_stop"] * 3
    events = [e["event"] for c, _ in out for e in c.events]
    assert events == ["nmpc_fallback"] * 2 + ["nmpc_safe_stop"] * 3
    # the fallback is the last feasible solution's input for that time, re-timed
    last = seen["last"]
    np.testing.assert_allclose(out[3][0].u, last.inputs[1])
    np.testing.assert_allclose(out[4][0].u, last.inputs[2])
    assert tracker._last is None  # after the safe stop nothing is left to fall back on
    for c, state in out[5:]:
        assert c.brake and c.replan
        np.testing.assert_array_equal(state.velocity, [0.0, 0.0])  # the robot stopped
    assert out[5][0].events[0]["failures"] == cfg.max_failures
    assert out[3][0].info["violation"] > cfg.violation_tol


@pytest.mark.parametrize(
    ("solver", "starve"),
    [("fatrop", {"max_iter": 1}), ("ipopt", {"max_iter": 1}), ("ipopt", {"max_cpu_time": 1e-6})],
)
def test_starved_solver_takes_fallback_then_safe_stop(solver, starve):
    cfg = replace(NMPCConfig(), solver=solver)
    tracker = NMPCTracker(cfg, NO_LEARNING, ROBOT, DT)
    starved = NMPCProblem(replace(cfg, **starve), ROBOT, DT)

    def on_step(k, tr):
        if k == 2:
            tr.problem = starved  # from now on the solver has too little time

    out = drive(tracker, straight_plan(y=0.1), 6, on_step=on_step)
    rungs = [c.info["rung"] for c, _ in out]
    assert rungs == ["solution"] * 2 + ["fallback"] * 2 + ["safe_stop"] * 2
    assert all(not c.info["success"] for c, _ in out[2:])
    assert [e["event"] for c, _ in out for e in c.events] == (
        ["nmpc_fallback"] * 2 + ["nmpc_safe_stop"] * 2
    )
    assert out[-1][1].velocity.tolist() == [0.0, 0.0]
    assert out[-1][0].brake and out[-1][0].replan


def test_starved_from_the_start_stops_at_once():
    """The default solver starved: the SQP gives up after one iteration and fatrop, behind it,
    after one too (each step's status names both)."""
    cfg = replace(NMPCConfig(), max_iter=1, sqp_max_iter=1)
    tracker = NMPCTracker(cfg, NO_LEARNING, ROBOT, DT)
    out = drive(tracker, straight_plan(y=0.1), 2)
    assert [c.info["rung"] for c, _ in out] == ["safe_stop", "safe_stop"]
    assert all(c.brake and c.replan for c, _ in out)
    assert out[0][1].velocity.tolist() == [0.0, 0.0]
    assert [c.info["status"] for c, _ in out] == ["sqp max_iter; fatrop 1"] * 2


@pytest.mark.parametrize("solver", ["fatrop", "sqp"])
def test_solver_exception_never_leaves_track(monkeypatch, solver):
    """CasADi's own error is a failed solve (the ladder), strict or not; with the SQP, when
    it raises and so does the interior point that takes the step over."""
    tracker = NMPCTracker(replace(NMPCConfig(), solver=solver), NO_LEARNING, ROBOT, DT)
    assert tracker.strict  # the suite runs with MJNAV_STRICT=1 (conftest.py)

    def boom(*args, **kwargs):
        raise RuntimeError("Error in Function::call for 'nmpc' [FatropInterface]: boom")

    for variant in tracker.problem._variants:
        monkeypatch.setattr(getattr(variant, "fallback", variant), "_trigger", boom)
        if solver == "sqp":
            monkeypatch.setattr(type(variant.sqp), "__call__", boom)
    c = tracker.track(np.zeros(3), 0.0, straight_plan())
    assert c.brake and c.replan and c.info["status"] == "exception"
    assert c.events[0]["event"] == "nmpc_safe_stop"
    assert c.events[0]["verdict"] == "error"
    assert "boom" in c.events[0]["error"]


def test_a_bug_raises_when_strict_and_is_a_safe_stop_otherwise(monkeypatch):
    def crash(*args, **kwargs):
        raise ValueError("a bug outside the solver")

    monkeypatch.setenv("MJNAV_STRICT", "1")
    tracker = NMPCTracker(NMPCConfig(), NO_LEARNING, ROBOT, DT)
    monkeypatch.setattr(tracker, "_track", crash)
    with pytest.raises(ValueError, match=r"^a bug outside the solver$"):
        tracker.track(np.zeros(3), 0.1, straight_plan())

    monkeypatch.setenv("MJNAV_STRICT", "0")
    tracker = NMPCTracker(NMPCConfig(), NO_LEARNING, ROBOT, DT)
    monkeypatch.setattr(tracker, "_track", crash)
    c = tracker.track(np.zeros(3), 0.1, straight_plan())
    assert c.brake and c.replan and c.info["rung"] == "safe_stop"
    assert c.events[0] == {
        "event": "nmpc_safe_stop",
        "reason": "exception",
        "error": "ValueError: a bug outside the solver",
    }


# ------------------------------------------------------------------ closed loop


PAPERS = ['planner.kind="rfnn"', 'loop.fallback="none"']  # the paper's planner, alone


@pytest.mark.slow
def test_paper_static_d1_closed_loop_and_metrics():
    """The paper's navigator (RFNN plans, no fallback; tube NMPC with learning) under d1
    against Table 3's "ours": tracking error 0.040 m, terminal error 0.251 m."""
    cfg = load_config(
        "paper-static", ['tracker.kind="nmpc"', 'disturbance.model="d1"', *PAPERS, KIN]
    )
    runs = []
    for seed in range(3):
        ep = run_episode(cfg, build_navigator(cfg, seed))
        runs.append(run_metrics(cfg, ep, seed))
    assert all(r["success"] for r in runs)
    assert all(r["plans_by"] == {"rfnn": r["plans"]} for r in runs)  # the RFNN made every plan
    assert np.mean([r["tracking_error_m"] for r in runs]) <= 0.040  # Table 3, "ours"
    assert np.mean([r["terminal_error_m"] for r in runs]) <= 0.25
    for r in runs:
        assert 0 <= r["tube_exits"] < 0.2 * r["steps"]
        assert 0 < r["solve_time_ms_p50"] <= r["solve_time_ms_p99"]
    pid = load_config(
        "paper-static",
        ['disturbance.model="d1"', 'planner.kind="astar"', 'tracker.kind="pid"', KIN],
    )
    m = run_metrics(pid, run_episode(pid, build_navigator(pid, 0)), 0)
    assert "tube_exits" not in m and "solve_time_ms_p50" not in m


@pytest.mark.slow
def test_fifty_hertz_succeeds():
    cfg = load_config(
        "paper-static",
        [
            'tracker.kind="nmpc"',
            *PAPERS,
            KIN,
            'disturbance.model="d1"',
            "loop.control_period=0.02",
        ],
    )
    m = run_metrics(cfg, run_episode(cfg, build_navigator(cfg, 0)), 0)
    assert m["success"] and m["fallback_plans"] == 0
    assert m["tracking_error_m"] <= 0.040


def test_loop_takes_the_ladder_and_replans_when_the_reference_is_blocked():
    # an obstacle only the tracker knows of sits on the plan ahead of the robot from t = 1 s:
    # the loop sees fallbacks, safe stops with the wheels stopped, and the tracker's replans
    cfg = load_config(
        "paper-static",
        [
            'tracker.kind="nmpc"',
            'planner.kind="astar"',
            KIN,
            "world.obstacles=[]",
            "scenario.time_limit=4.0",
        ],
    )
    nav = build_navigator(cfg, 0)

    def obstacles(t):
        return [Shape("circle", 0.6, 0.6, radius=0.6)] if t >= 1.0 - 1e-9 else []

    nav.tracker.obstacles = obstacles
    ep = run_episode(cfg, nav)
    kinds = [e["event"] for e in ep.events]
    assert ep.outcome == "timeout"
    assert "nmpc_fallback" in kinds and "nmpc_safe_stop" in kinds
    first_stop = kinds.index("nmpc_safe_stop")
    assert kinds[first_stop + 1] == "replan" and ep.events[first_stop + 1]["reason"] == "tracker"
    stops = [i for i, info in enumerate(ep.tracker_info) if info["rung"] == "safe_stop"]
    assert stops and all(np.all(ep.velocities[i] == 0.0) for i in stops)
    assert ep.tracker_info[stops[0] - 1]["rung"] == "fallback"


# ------------------------------------------------------------------ the static world


def _box_pass(cfg: NMPCConfig):
    """A plan straight along y = 0 under a box whose lower face is at y = 0.1 (its corners
    at x = 1.5 and 2.5): followed exactly, the footprint (0.25 m) would cut 0.15 m into it."""
    from mjnav.maps import DistanceField

    box = Shape("box", 2.0, 0.6, hx=0.5, hy=0.5)
    bounds = (-1.0, 5.0, -2.0, 2.0)
    world = World(
        load_config(
            "paper-static",
            ["world.bounds=[-1.0, 5.0, -2.0, 2.0]",
             'world.obstacles=[{shape="box", center=[2.0, 0.6], size=[1.0, 1.0]}]',
             "world.target.position=[4.0, 0.0]"],
        ).world
    )  # fmt: skip
    field = DistanceField.from_shapes(bounds, (box,), 0.05)
    tracker = NMPCTracker(cfg, NO_LEARNING, ROBOT, DT, field=field)
    out = drive(tracker, straight_plan(speed=0.4, steps=100), 90, world=world)
    poses = np.array([s.pose for _, s in out])
    gap = box.signed_distance(poses[:, 0], poses[:, 1]) - ROBOT.radius  # footprint to the box
    return out, gap, poses


def test_the_field_keeps_the_footprint_the_safety_margin_off_a_box_corner():
    out, gap, poses = _box_pass(NMPCConfig())
    assert all(c.info["rung"] == "solution" for c, _ in out)  # no fallback needed
    assert poses[-1, 0] > 3.0  # it went past the box
    assert gap.min() >= ROBOT.safety_margin - 0.01  # the margin, to the linearisation's error
    assert gap.min() < ROBOT.safety_margin + 0.03  # and no more than needed: it tracks
    assert min(c.info["margin_slack"] for c, _ in out) == pytest.approx(0.0, abs=1e-6)


def test_without_the_field_the_tracker_skipping_boxes_runs_into_it():
    """What ``static = circles, boxes = skip`` gives up (its help says so)."""
    _, gap, _ = _box_pass(NMPCConfig(static="circles", boxes="skip"))
    assert gap.min() < -0.1  # the footprint cut into the box


def test_a_robot_pushed_inside_the_hard_floor_moves_off_instead_of_stopping():
    """Footprint 0.01 m from a box face, inside the 0.02 m hard floor (a disturbance put it
    there): every stage of the problem would be infeasible and the tracker would stop there for
    good; the floor is lowered to what the robot has, and the soft margin draws it off."""
    from mjnav.maps import DistanceField

    box = Shape("box", 1.0, 0.76, hx=1.5, hy=0.5)  # lower face at y = 0.26, x from -0.5
    bounds = (-1.0, 5.0, -2.0, 2.0)
    world = World(
        load_config(
            "paper-static",
            ["world.bounds=[-1.0, 5.0, -2.0, 2.0]",
             'world.obstacles=[{shape="box", center=[1.0, 0.76], size=[3.0, 1.0]}]',
             "world.target.position=[4.0, -0.3]"],
        ).world
    )  # fmt: skip
    field = DistanceField.from_shapes(bounds, (box,), 0.05)
    tracker = NMPCTracker(NMPCConfig(), NO_LEARNING, ROBOT, DT, field=field)
    out = drive(tracker, straight_plan(speed=0.4, steps=100, y=-0.05), 30, world=world)
    first = out[0][0]
    assert first.info["rung"] == "solution" and not first.brake
    assert [e["event"] for e in first.events] == ["nmpc_floor_lowered"]
    assert first.events[0]["deficit_m"] == pytest.approx(0.02 + 0.002 - 0.01, abs=0.002)
    poses = np.array([s.pose for _, s in out])
    gap = box.signed_distance(poses[:, 0], poses[:, 1]) - ROBOT.radius
    assert all(c.info["rung"] == "solution" for c, _ in out)
    assert gap[-1] >= ROBOT.safety_margin - 0.01  # off the face, at the margin
    assert poses[-1, 0] > 1.0  # and on its way
