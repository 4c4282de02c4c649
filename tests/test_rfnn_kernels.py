"""The RFNN rollout's fast kernel variants equal their references to the bit.

`forward_ws` and `ekf_update_split` (no heap allocations; the EKF on G's two nonzero halves)
against `forward` and `ekf_update`, `firing_ws` then `output_ws` (the forward pass split where
the weights enter, the firing computed once per rollout step) against `forward`,
`first_blocking_bounded` (samples skipped where a Lipschitz bound keeps an obstacle beyond R)
against `first_blocking`, `wrap` (no modulo where at most one period comes off) against
`wrap_reference`, and `rollout_steps` (compiled without reference counting) against the same
function compiled with it, whole rollouts. Equality here is exact: the same bits, the sign of a
zero included.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools

import numpy as np
import pytest
from helpers import with_crossing_circle
from numba import njit

from mjnav.config import RFNNConfig, RobotConfig, load_config
from mjnav.maps import static_field
from mjnav.planning.rfnn.geometry import SceneGeometry
from mjnav.planning.rfnn.kernels import geometry as K
from mjnav.planning.rfnn.kernels.network import (
    ekf_update,
    ekf_update_split,
    ekf_work,
    firing_ws,
    forward,
    forward_ws,
    network_arrays,
    output_ws,
)
from mjnav.planning.rfnn.network import N_W, RFNN
from mjnav.scenarios.clutter import barn_like_field
from mjnav.sensing.truth import scene_at
from mjnav.world import World


def _same(x, y) -> bool:
    x, y = np.asarray(x), np.asarray(y)
    return bool(np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y)))


@pytest.mark.parametrize(
    "consequent, firing",
    list(itertools.product(("sum", "sum_abs", "constant"), ("normalised", "product"))),
)
def test_forward_ws_equals_forward(consequent, firing):
    net = network_arrays(RFNN(RFNNConfig(consequent=consequent, firing=firing)))
    rng = np.random.default_rng(0)
    ws = np.empty(28)
    for _ in range(300):
        y = rng.normal([5.0, 0.0, 3.0, 0.0], [8.0, 2.0, 5.0, 2.0])  # saturates at times
        a = rng.normal(0.0, rng.choice([0.1, 1.0, 30.0]), N_W)
        s3p = rng.random(16) * rng.choice([0.0, 1.0])
        gamma = rng.choice([0.0, 0.3, 0.9])
        ref = [np.zeros(16), np.zeros(2), np.zeros(2)]
        new = [np.full(16, np.nan), np.full(2, np.nan), np.full(2, np.nan)]
        forward(y, a, s3p, net, gamma, *ref)
        forward_ws(y, a, s3p, net, gamma, *new, ws)
        for r, n in zip(ref, new, strict=True):
            assert _same(r, n)


@pytest.mark.parametrize(
    "consequent, firing",
    list(itertools.product(("sum", "sum_abs", "constant"), ("normalised", "product"))),
)
def test_firing_then_output_equals_forward(consequent, firing):
    """One firing, then several weight sets through it (as the EKF updates of one step)."""
    rfnn = RFNN(RFNNConfig(consequent=consequent, firing=firing))
    net = network_arrays(rfnn)
    rng = np.random.default_rng(1)
    ws = np.empty(28)
    for _ in range(200):
        y = rng.normal([5.0, 0.0, 3.0, 0.0], [8.0, 2.0, 5.0, 2.0])  # saturates at times
        s3p = rng.random(16) * rng.choice([0.0, 1.0])
        gamma = rng.choice([0.0, 0.3, 0.9])
        s3 = np.full(16, np.nan)
        total = firing_ws(y, s3p, net, gamma, s3, ws)
        for _ in range(4):
            a = rng.normal(0.0, rng.choice([0.1, 1.0, 30.0]), N_W)
            ref = [np.zeros(16), np.zeros(2), np.zeros(2)]
            forward(y, a, s3p, net, gamma, *ref)
            out, gain = np.full(2, np.nan), np.full(2, np.nan)
            output_ws(a, s3, total, rfnn.eta, out, gain)
            for r, n in zip(ref, (s3, out, gain), strict=True):
                assert _same(r, n)


@pytest.mark.parametrize("seed", range(4))
def test_ekf_update_split_equals_ekf_update(seed):
    """Long chains of updates (each from the last one's a and P), every mask, G's halves
    with exact zeros and both signs, errors and Jacobians over several scales."""
    rng = np.random.default_rng(seed)
    p0 = float(rng.choice([1e-3, 1.0, 10.0, 1e3]))
    q = float(rng.choice([0.0, 1e-2, 10.0]))
    a_ref = rng.normal(0.0, 0.5, N_W)
    a_new = a_ref.copy()
    P_ref = p0 * np.eye(N_W)
    P_new = P_ref.copy()
    W = ekf_work()
    masks = list(itertools.product((False, True), repeat=3))
    for k in range(400):
        scale = rng.choice([1e-3, 0.1, 1.0, 5.0])
        g0 = rng.random(16) * scale * rng.choice([-1.0, 1.0])
        g1 = rng.normal(0.0, scale, 16)
        g0[rng.random(16) < 0.1] = 0.0
        g1[rng.random(16) < 0.1] = -0.0 if k % 2 else 0.0
        Gm = np.zeros((2, N_W))
        Gm[0, 0::2] = g0
        Gm[1, 1::2] = g1
        Jv = rng.normal(0.0, rng.choice([0.01, 0.2, 1.0]), (3, 2))
        Jv[[0, 2], 1] = 0.0  # as the rollout's rows 0 and 2
        e = rng.normal(0.0, rng.choice([1e-3, 0.1, 2.0]), 3)
        mask = np.array(masks[k % len(masks)])
        ekf_update(a_ref, P_ref, Gm, Jv, e, mask, q)
        ekf_update_split(a_new, P_new, g0, g1, Jv, e, mask, q, W)
        assert _same(a_ref, a_new), k
        assert _same(P_ref, P_new), k
    assert np.isfinite(P_ref).all()


@njit
def _wrap_both(xs, fast, ref):
    for i in range(xs.size):
        fast[i] = K.wrap(xs[i])
        ref[i] = K.wrap_reference(xs[i])


def test_wrap_equals_wrap_reference():
    """At the edges of its fast ranges (pi - a at -2 pi, 0, 2 pi, 4 pi exactly and a few ulps
    either side), at multiples of pi/2, zeros of both signs, subnormals, inf, NaN, huge
    angles and millions of ordinary ones."""
    xs = [0.0, -0.0, 5e-324, -5e-324, 1e-300, np.inf, -np.inf, np.nan, 1e300, -1e300]
    for v in [*xs[:6], *(np.pi * np.arange(-8, 9) / 2)]:
        for direction in (np.inf, -np.inf):
            x = v
            for _ in range(6):
                xs.append(x)
                x = np.nextafter(x, direction)
    for edge in (0.0, 2 * np.pi, -2 * np.pi, 4 * np.pi):
        a = np.pi - edge  # pi - a == edge
        xs += [a + d * np.spacing(a) for d in range(-5, 6)]
    rng = np.random.default_rng(0)
    xs = np.concatenate([xs, rng.uniform(-20.0, 20.0, 10**6), rng.uniform(-1e6, 1e6, 10**4)])
    fast, ref = np.empty_like(xs), np.empty_like(xs)
    _wrap_both(xs, fast, ref)
    nan = np.isnan(ref)
    assert np.array_equal(np.isnan(fast), nan)
    assert _same(fast[~nan], ref[~nan])


@functools.cache
def _scenes():
    """SceneArrays over the cases first_blocking meets: the field with moving circles, boxes
    and moving robots, dense clutter with a swept crossing circle, and no field at all."""
    out = []
    for name in ("paper-dynamic", "paper-indoor"):
        cfg = load_config(name)
        world = World(cfg.world)
        out.append((scene_at(world, 0.0, static_field(world, 0.05)), False))
    cfg = with_crossing_circle(barn_like_field(np.random.default_rng(3)))
    world = World(cfg.world)
    out.append((scene_at(world, 0.0, static_field(world, 0.05)), True))
    out.append((scene_at(world, 0.0), True))  # every obstacle analytic
    return out


@pytest.mark.parametrize("which", range(4))
def test_first_blocking_bounded_equals_first_blocking(which):
    scene, sweep = _scenes()[which]
    G = K.scene_arrays(SceneGeometry(scene, 3.0, 1.0, sweep))
    m = max(len(G.dyn), 1)
    dwork, kwork = np.zeros(m), np.zeros(m, dtype=np.int64)
    b = scene.bounds
    rng = np.random.default_rng(which)
    n = G.c.shape[0]
    hits = 0
    for _ in range(3000):
        px, py = rng.uniform(b[0], b[1]), rng.uniform(b[2], b[3])
        ang, dist = rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 6.0)
        gx, gy = px + dist * np.cos(ang), py + dist * np.sin(ang)
        reach = rng.uniform(0.1, 4.0)
        R = rng.choice([0.2, 0.45, 0.8])
        tau = rng.choice([0.0, 0.6, 1.7, 5.0])
        exclude = -1 if rng.random() < 0.5 else int(rng.integers(n))
        ref = K.first_blocking(px, py, gx, gy, reach, R, tau, exclude, G)
        new = K.first_blocking_bounded(px, py, gx, gy, reach, R, tau, exclude, G, dwork, kwork)
        assert ref == new, (px, py, gx, gy, reach, R, tau, exclude)
        hits += ref >= 0
    assert 300 < hits < 2700  # both answers were given often


@pytest.fixture(scope="module")
def counted_rollout_steps():
    """`rollout_steps` compiled as plain njit: with numba's reference counting."""
    from mjnav.planning.rfnn.kernels import rollout as RK

    return njit(RK.rollout_steps.py_func)


@pytest.mark.parametrize("which", range(4))
def test_rollout_steps_without_reference_counting_equals_it_with(
    which, counted_rollout_steps, monkeypatch
):
    """Every start of rollouts from several poses (the arguments the planner passes to
    `rollout_all`, captured): states, commands, ys, weights and the outcome to the bit."""
    from mjnav.planning.rfnn import RFNNPlanner
    from mjnav.planning.rfnn.kernels import rollout as RK

    scene, sweep = _scenes()[which]
    calls = []
    real = RK.rollout_all

    def spy(*args):
        calls.append(args)
        return real(*args)

    monkeypatch.setattr(RK, "rollout_all", spy)
    planner = RFNNPlanner(
        RFNNConfig(sweep=sweep, time_budget=60.0), RobotConfig(), 0.2, 10.0,
        np.random.default_rng(which),
    )  # fmt: skip
    geo = SceneGeometry(scene, 3.0, 1.0, sweep)
    rng = np.random.default_rng(which)
    b = scene.bounds
    poses = 0
    while poses < 3:
        pose = np.array([rng.uniform(b[0], b[1]), rng.uniform(b[2], b[3]), rng.uniform(-3, 3)])
        if geo.clearance(pose[None, :2])[0] > 0.5:
            planner.rollout(pose, dataclasses.replace(scene, t=0.0))
            poses += 1
    assert len(calls) >= 3  # (and the warm-up rollout of the first planner made)
    for pose, target, a0, coins, n_explore, speeds, G, bounds, params, net, n in calls:
        for s in range(a0.shape[0]):
            runs = []
            for steps in (RK.rollout_steps, counted_rollout_steps):
                out = (np.full((n + 1, 3), np.nan), np.full((n, 2), np.nan),
                       np.full((n + 1, 4), np.nan), np.full((n + 1, N_W), np.nan))  # fmt: skip
                res = steps(pose, target, a0[s], np.ascontiguousarray(coins[:, s]),
                            s >= n_explore, speeds[s], G, bounds, params, net, *out,
                            RK.rollout_work(len(G.dyn)), ekf_work())  # fmt: skip
                runs.append((res, out))
            (res, out), (res_ref, out_ref) = runs
            assert res == res_ref
            for x, y in zip(out, out_ref, strict=True):
                nan = np.isnan(y)
                assert np.array_equal(np.isnan(x), nan) and _same(x[~nan], y[~nan])


def test_the_rollout_steps_compile_without_reference_counting_on_this_numba():
    """The installed numba takes the private option (else `rollout_steps` compiles with the
    counting: the same results, slower; `_without_refcounts` says which)."""
    from mjnav.planning.rfnn.kernels import rollout as RK

    assert RK._without_refcounts() == {"_nrt": False}
    assert RK.rollout_steps.targetoptions.get("_nrt") is False


@pytest.mark.parametrize(("given", "expected"), [(None, "PASSIVE"), ("active", "active")])
def test_the_rollouts_openmp_threads_sleep_unless_the_user_says_otherwise(given, expected):
    """Importing the rollout kernels sets OpenMP's wait policy to PASSIVE (idle workers sleep
    between plans instead of spinning on the other cores), and keeps a value already set."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if given is not None:
        env["OMP_WAIT_POLICY"] = given
    code = "import os, mjnav.planning.rfnn.kernels.rollout; print(os.environ['OMP_WAIT_POLICY'])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)  # fmt: skip
    assert out.stdout.strip() == expected
