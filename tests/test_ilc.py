"""Iterative learning (eqs. 26-33): the law, its spectral radius, convergence, closed loop."""

from dataclasses import replace

import numpy as np
import pytest

from mjnav.build import build_navigator
from mjnav.config import LearningConfig, load_config
from mjnav.control.ilc import (
    IterativeLearner,
    body_jacobian,
    ilc_update,
    iteration_matrix,
    learning_operator,
    lifted_b,
    projection,
    shift_matrix,
    spectral_radius,
)
from mjnav.loop import run_episode
from mjnav.metrics import run_metrics

DT = 0.1
TABLE1 = replace(LearningConfig(), lambda_f=0.9, lambda_p=0.1, lambda_d=3.0)


def test_shift_matrix_is_the_block_shift():
    r = shift_matrix(3)
    i3 = np.eye(3)
    z3 = np.zeros((3, 3))
    expected = np.block([[z3, z3, z3], [i3, z3, z3], [z3, i3, z3]])
    np.testing.assert_array_equal(r, expected)


def test_eq30_by_hand_state_space():
    # k = 2, estimate as a world-frame state rate, gains per step: G = blockdiag(I / dt)
    b = lifted_b(np.zeros(2), DT, "state")
    np.testing.assert_allclose(b, DT * np.kron(np.tril(np.ones((2, 2))), np.eye(3)))
    g = projection(b, 2, 3, 1.0, DT)
    lam = learning_operator(2, 0.1, 3.0)
    delta = np.array([0.1, 0.2, 0.3, -0.1, 0.0, 0.1])
    e = np.array([0.01, -0.02, 0.03, 0.02, 0.01, -0.01])
    out = ilc_update(delta, e, g, 0.9, lam)
    # by hand: L e = [3 e1 ; 0.1 e1 + 3 (e2 - e1)] = [0.03 -0.06 0.09 ; 0.031 0.088 -0.117],
    # times 1/dt, plus 0.9 Delta
    np.testing.assert_allclose(out, [0.39, -0.42, 1.17, 0.22, 0.88, -1.08], atol=1e-12)


def test_eq30_by_hand_velocity_space():
    # headings 0 and pi/2: pinv(dt A) picks (x, theta) then (y, theta), divided by dt
    b = lifted_b(np.array([0.0, np.pi / 2]), DT, "velocity")
    g = projection(b, 2, 2, 1.0, DT)
    lam = learning_operator(2, 0.1, 3.0)
    delta = np.array([0.1, 0.2, -0.1, 0.0])
    e = np.array([0.01, -0.02, 0.03, 0.02, 0.01, -0.01])
    out = ilc_update(delta, e, g, 0.9, lam)
    np.testing.assert_allclose(out, [0.39, 1.08, 0.79, -1.17], atol=1e-12)
    # the same with gains per second: G scaled by dt
    g_s = projection(b, 2, 2, DT, DT)
    np.testing.assert_allclose(
        ilc_update(delta, e, g_s, 0.9, lam), [0.12, 0.27, -0.002, -0.117], atol=1e-12
    )


@pytest.mark.parametrize("space", ["velocity", "state"])
def test_lifted_b_and_projection_against_their_blocks(space):
    """B of eq. 28 and G block by block (the slow, obvious construction), and G B_ii = I."""
    rng = np.random.default_rng(8)
    k, m = 7, 2 if space == "velocity" else 3
    headings = rng.uniform(-np.pi, np.pi, k)
    want = np.zeros((3 * k, m * k))
    for j in range(k):
        blk = body_jacobian(headings[j], DT) if space == "velocity" else DT * np.eye(3)
        for i in range(j, k):
            want[3 * i : 3 * i + 3, m * j : m * j + m] = blk
    b = lifted_b(headings, DT, space)
    np.testing.assert_array_equal(b, want)
    g = projection(b, k, m, 1.0, DT)
    g_want = np.zeros((m * k, 3 * k))
    for i in range(k):
        rows, cols = slice(3 * i, 3 * i + 3), slice(m * i, m * i + m)
        g_want[cols, rows] = np.linalg.pinv(want[rows, cols])
    np.testing.assert_allclose(g, g_want, atol=1e-9)
    blockdiag = np.zeros_like(b)
    for i in range(k):
        blockdiag[3 * i : 3 * i + 3, m * i : m * i + m] = b[3 * i : 3 * i + 3, m * i : m * i + m]
    np.testing.assert_allclose(g @ blockdiag, np.eye(m * k), atol=1e-12)


def test_spectral_radius_of_eq33_against_numpy():
    rng = np.random.default_rng(3)
    k, lf, lp, ld = 3, 0.95, 0.02, 0.4
    headings = rng.uniform(-np.pi, np.pi, k)
    # the matrices built from first principles
    r = np.kron(np.eye(k, k, -1), np.eye(3))
    b = np.zeros((3 * k, 2 * k))
    for j in range(k):
        for i in range(j, k):
            b[3 * i : 3 * i + 3, 2 * j : 2 * j + 2] = body_jacobian(headings[j], DT)
    g = np.zeros((2 * k, 3 * k))
    for i in range(k):
        g[2 * i : 2 * i + 2, 3 * i : 3 * i + 3] = np.linalg.pinv(
            b[3 * i : 3 * i + 3, 2 * i : 2 * i + 2]
        )
    m = lf * np.eye(2 * k) - g @ (lp * r + ld * (np.eye(3 * k) - r)) @ b
    rho_numpy = np.max(np.abs(np.linalg.eigvals(m)))
    ours = iteration_matrix(
        lifted_b(headings, DT, "velocity"),
        projection(lifted_b(headings, DT, "velocity"), k, 2, 1.0, DT),
        learning_operator(k, lp, ld),
        lf,
    )
    np.testing.assert_allclose(ours, m, atol=1e-12)
    assert spectral_radius(ours) == pytest.approx(rho_numpy, abs=1e-9)
    assert rho_numpy == pytest.approx(abs(lf - ld), abs=1e-6)  # block triangular, diag lf - ld
    learner = IterativeLearner(
        replace(LearningConfig(), window=k, lambda_f=lf, lambda_p=lp, lambda_d=ld), DT
    )
    assert learner.rho == pytest.approx(rho_numpy, abs=1e-9)


def test_table1_gains_in_numbers():
    # eq. 33 literally: B of eq. 28 with identity blocks, I in place of lambda_f I
    k = 10
    b28 = np.kron(np.tril(np.ones((k, k))), np.eye(3))
    lam = learning_operator(k, 0.1, 3.0)
    assert spectral_radius(np.eye(3 * k) + lam @ b28) == pytest.approx(4.0)
    step = IterativeLearner(replace(TABLE1, window=k), DT)
    second = IterativeLearner(replace(TABLE1, window=k, gain_units="second"), DT)
    assert step.rho == pytest.approx(2.1)  # diverges
    assert second.rho == pytest.approx(0.6)  # converges, ...
    assert second.bias_capture == pytest.approx(0.776, abs=1e-3)  # ... to 78% of a bias
    defaults = IterativeLearner(LearningConfig(), DT)
    assert defaults.rho == pytest.approx(1.0 - LearningConfig().lambda_d)
    assert defaults.bias_capture == pytest.approx(1.0)


def feed(learner, steps, bias, rng=None, std=0.0, omega=0.3):
    """Transitions of the kinematic unicycle with body-velocity disturbance bias + noise."""
    pose = np.zeros(3)
    est, events = [], []
    for n in range(steps):
        u = np.array([0.5, omega * np.sin(0.05 * n)])
        w = bias + (std * rng.standard_normal(2) if rng is not None else 0.0)
        vel = u + w
        new = pose + DT * np.array([vel[0] * np.cos(pose[2]), vel[0] * np.sin(pose[2]), vel[1]])
        events += learner.observe(pose, u, new, new)
        pose = new
        est.append(learner.estimate.copy())
    return np.array(est), events


def test_first_iteration_from_zero_is_g_l_b_w():
    # from Delta = 0 one iteration gives G L B w: lambda_d w in the first position and
    # lambda_d w + lambda_p (i - 1) w (straight path) in position i
    cfg = replace(LearningConfig(), window=4, lambda_p=0.01, lambda_d=0.2, grow=False)
    learner = IterativeLearner(cfg, DT)
    bias = np.array([0.1, 0.0])  # no omega bias: the path stays straight
    est, _ = feed(learner, 4, bias, omega=0.0)
    assert learner.updates == 1
    per_position = learner.delta.reshape(4, 2)
    expected = np.array([(0.2 + 0.01 * i) * bias for i in range(4)])
    np.testing.assert_allclose(per_position, expected, atol=1e-12)
    np.testing.assert_allclose(est[-1], expected.mean(axis=0), atol=1e-12)
    np.testing.assert_array_equal(est[:3], np.zeros((3, 2)))  # waits for the full window


def test_converges_to_the_bias_noise_free():
    bias = np.array([0.1, 0.1])
    est, events = feed(IterativeLearner(LearningConfig(), DT), 300, bias)
    assert not events
    np.testing.assert_allclose(est[-1], bias, atol=1e-4)
    # Table 1's gains per second converge to bias_capture * bias (forgetting), not the bias
    second = IterativeLearner(replace(TABLE1, gain_units="second"), DT)
    straight = np.array([0.1, 0.0])  # bias_capture is computed for a straight window
    est2, _ = feed(second, 300, straight, omega=0.0)
    np.testing.assert_allclose(est2[-1], second.bias_capture * straight, atol=1e-9)
    assert abs(est2[-1][0] - 0.1) > 0.2 * 0.1  # more than 20% short of the bias


def test_table1_per_step_diverges_and_is_reset():
    learner = IterativeLearner(TABLE1, DT)
    est, events = feed(learner, 60, np.array([0.1, 0.1]))
    assert events and events[0]["event"] == "ilc_reset"
    assert events[0]["rho"] == pytest.approx(2.1)
    assert np.max(np.abs(est)) <= TABLE1.estimate_limit


def test_d2_noise_estimate_within_20_percent_after_two_windows():
    rng = np.random.default_rng(11)
    cfg = LearningConfig()
    bias = np.array([0.1, 0.1])
    est, _ = feed(IterativeLearner(cfg, DT), 400, bias, rng=rng, std=np.sqrt(0.03))
    after = est[2 * cfg.window :]
    assert np.all(np.abs(after.mean(axis=0) - bias) <= 0.2 * bias)
    # the estimate is an average: its spread is far below the noise (std 0.17)
    assert np.all(after.std(axis=0) < 0.05)


def test_interrupt_keeps_the_estimate_and_drops_the_window():
    learner = IterativeLearner(LearningConfig(), DT)
    feed(learner, 30, np.array([0.1, 0.1]))
    before = learner.estimate.copy()
    learner.interrupt()
    np.testing.assert_array_equal(learner.estimate, before)
    assert len(learner._inputs) == 0 and len(learner._poses) == 0
    updates = learner.updates
    feed(learner, 1, np.array([0.1, 0.1]))  # the window starts again from one transition
    assert len(learner._inputs) == 1 and learner.updates == updates + 1


# ------------------------------------------------------------------ closed loop (Fig. 10)

SHORT = [  # the paper's navigator: RFNN plans (no fallback: a failed plan fails the test)
    'tracker.kind="nmpc"',
    'planner.kind="rfnn"',
    'loop.fallback="none"',
    'plant.kind="kinematic"',
    "world.obstacles=[]",
    "world.target.position=[4.0, 2.0]",
]


def _runs(extra, seeds):
    cfg = load_config("paper-static", SHORT + extra)
    out = []
    for seed in seeds:
        ep = run_episode(cfg, build_navigator(cfg, seed))
        est = np.array([i["estimate"] for i in ep.tracker_info])
        out.append((run_metrics(cfg, ep, seed), est))
    return cfg, out


@pytest.mark.slow
def test_learning_restores_d1_tracking_under_d2():
    seeds = range(6)
    _, d1 = _runs(['disturbance.model="d1"'], seeds)
    cfg, on = _runs(['disturbance.model="d2"'], seeds)
    _, off = _runs(['disturbance.model="d2"', "tracker.learning.enabled=false"], seeds)
    track = {
        k: np.mean([m["tracking_error_m"] for m, _ in v])
        for k, v in (("d1", d1), ("on", on), ("off", off))
    }
    assert all(m["success"] for m, _ in d1 + on)
    assert track["on"] <= 1.25 * track["d1"]
    assert track["off"] >= 1.5 * track["on"] or not all(m["success"] for m, _ in off)
    # the learned estimate after the first two windows, pooled over the runs
    k = cfg.tracker.learning.window
    pooled = np.mean([e[2 * k :].mean(axis=0) for _, e in on], axis=0)
    assert np.all(np.abs(pooled - 0.1) <= 0.2 * 0.1)
    # same seeds, same noise draws: d2 - d1 is the estimate's response to the bias alone,
    # within 20% of it once two windows have passed, and the same for every seed (to 1%)
    for (_, e2), (_, e1) in zip(on, d1, strict=True):
        response = e2[2 * k] - e1[2 * k]
        assert np.all(np.abs(response - 0.1) <= 0.2 * 0.1)
        np.testing.assert_allclose(response, on[0][1][2 * k] - d1[0][1][2 * k], atol=1e-3)


def test_the_window_holds_the_last_k_transitions_oldest_first():
    """The moving window against a list of every transition: after each `observe`, the last
    k poses, inputs and references in order; an interrupt empties it, keeping Delta."""
    learner = IterativeLearner(LearningConfig(), 0.1)
    rng = np.random.default_rng(41)
    poses, inputs, refs = [rng.normal(size=3)], [], []
    for step in range(3 * learner.k + 5):
        if step == learner.k + 3:  # a gap: the window starts again from the next pose
            learner.interrupt()
            assert len(learner._poses) == len(learner._inputs) == len(learner._refs) == 0
            poses, inputs, refs = [poses[-1]], [], []
        pose, u, z = rng.normal(size=3), rng.normal(size=2), rng.normal(size=3)
        learner.observe(poses[-1], u, pose, z)
        poses.append(pose)
        inputs.append(u)
        refs.append(z)
        n = min(len(inputs), learner.k)
        np.testing.assert_array_equal(learner._poses, poses[-(n + 1) :])
        np.testing.assert_array_equal(learner._inputs, inputs[-n:])
        np.testing.assert_array_equal(learner._refs, refs[-n:])
    assert learner._n == learner.k and learner.updates == 3 * learner.k + 5
