"""mjnav.planning.rfnn: network (eqs. 6-11), EKF (12-15, 41), Jacobians (16, 38), rollout.

Every reference value here is computed independently of the module: the network by hand in
plain Python, the EKF step from eqs. 12-15 and 41 written out with numpy, the Jacobians by
central finite differences, the numba kernel against the NumPy reference rollout.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from mjnav.config import Config, RFNNConfig, RobotConfig, config_from_dict, load_config
from mjnav.errors import ConfigError, PlannerTimedOut, PlanningFailure
from mjnav.maps import static_field
from mjnav.planning.rfnn import RFNNPlanFailed, RFNNPlanner
from mjnav.planning.rfnn.ekf import ekf_update, ekf_update_factored
from mjnav.planning.rfnn.geometry import SceneGeometry
from mjnav.planning.rfnn.network import RFNN
from mjnav.scenarios.clutter import barn_like_field, solvable_fields
from mjnav.sensing.truth import scene_at
from mjnav.types import Scene, wrap_angle
from mjnav.world import Shape, World

TABLE1_C = ((0.0, 0.0, -math.pi / 2, -math.pi / 2), (10.0, 5.0, math.pi / 2, math.pi / 2))
# widths that differ per column, so that a wrong column mapping shows
SIGMA = (2.5, 1.2, 0.9, 1.1)
# Table 1's column used by each input of eq. 53 [d_g, theta_g, d_o, theta_o]
COLUMN_OF_INPUT = {
    "dg_do_thg_tho": (0, 2, 1, 3),  # columns read as [d_g, d_o, theta_g, theta_o]
    "eq53": (0, 1, 2, 3),
}
CLUTTER_BASE = {
    "world": {
        "bounds": [0.0, 10.0, 0.0, 10.0],
        "start": [1.0, 1.0, 0.0],
        "target": {"position": [9.0, 9.0]},
    }
}


def _planner(cfg: RFNNConfig, seed: int = 0, robot: RobotConfig | None = None) -> RFNNPlanner:
    return RFNNPlanner(cfg, robot or RobotConfig(), 0.2, 10.0, np.random.default_rng(seed))


def _scene(target, shapes, bounds=(-2.0, 10.0, -5.0, 5.0), velocities=None) -> Scene:
    vel = np.zeros((len(shapes), 2)) if velocities is None else np.asarray(velocities, float)
    return Scene(0.0, np.asarray(target, float), tuple(shapes), bounds, vel)


# --------------------------------------------------------------------------- 1. eqs. 6-11


def _hand_forward(y, a, s3_prev, order, consequent, gamma, eta, firing="normalised"):
    """eqs. 6-11 for one input vector, in plain Python (eq. 7 normalised or as printed)."""
    col = COLUMN_OF_INPUT[order]
    c = [(TABLE1_C[0][col[i]], TABLE1_C[1][col[i]]) for i in range(4)]
    sg = [SIGMA[col[i]] for i in range(4)]
    x = list(y)
    for i in (0, 2):  # the distance inputs saturate to the span of their centres
        x[i] = min(max(x[i], min(c[i])), max(c[i]))
    mu = [[math.exp(-((x[i] - c[i][j]) ** 2) / sg[i] ** 2) for j in (0, 1)] for i in range(4)]
    rules = list(itertools.product((0, 1), repeat=4))  # first input most significant
    s2 = [math.prod(mu[i][rule[i]] for i in range(4)) for rule in rules]
    if firing == "normalised":
        s2 = [v / sum(s2) for v in s2]
    s3 = [(1.0 - gamma) * s2[r] + gamma * s3_prev[r] for r in range(16)]
    total = {"sum": sum(x), "sum_abs": sum(abs(v) for v in x), "constant": 1.0}[consequent]
    s4 = [total * sum(a[r][o] * s3[r] for r in range(16)) for o in range(2)]
    out = [s4[o] / (1.0 + eta[o] * abs(s4[o])) for o in range(2)]
    return x, mu, s2, s3, total, s4, out


@pytest.mark.parametrize("firing", ["normalised", "product"])
@pytest.mark.parametrize("consequent", ["sum", "sum_abs", "constant"])
@pytest.mark.parametrize("order", ["dg_do_thg_tho", "eq53"])
@pytest.mark.parametrize(
    "y",
    [
        (25.0, 0.4, 1.3, -0.7),  # far target: d_g 25 is treated as 10
        (3.0, -0.2, 7.5, 2.9),  # d_o beyond the span of its centres
    ],
)
def test_network_layers_match_hand_computation(y, order, consequent, firing):
    gamma, eta = 0.35, (0.3, 0.7)
    cfg = RFNNConfig(
        centers=TABLE1_C,
        sigma=SIGMA,
        column_order=order,
        gamma=gamma,
        eta=eta,
        consequent=consequent,
        firing=firing,
    )
    rng = np.random.default_rng(12)
    a = rng.normal(0.0, 5.0, size=(16, 2))
    s3_prev = rng.uniform(0.0, 0.1, size=16)
    x, mu, s2, s3, total, s4, out = _hand_forward(
        y, a.tolist(), s3_prev.tolist(), order, consequent, gamma, eta, firing
    )
    layers = RFNN(cfg).forward(np.array([y]), a[None], s3_prev[None])
    np.testing.assert_allclose(layers.inputs[0], x, rtol=1e-14, atol=0)
    np.testing.assert_allclose(layers.s1[0], mu, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(layers.s2[0], s2, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(layers.s3[0], s3, rtol=1e-12, atol=1e-300)
    assert layers.total[0] == pytest.approx(total, rel=1e-14)
    np.testing.assert_allclose(layers.s4[0], s4, rtol=1e-11)
    np.testing.assert_allclose(layers.out[0], out, rtol=1e-11)
    assert max(abs(v) for v in out) > 0.05  # a case where the output is not ~0


def test_distance_inputs_saturate_to_their_centres():
    net = RFNN(RFNNConfig(column_order="dg_do_thg_tho"))
    y = np.array([[25.0, 0.4, 7.5, -0.7], [-1.0, 3.0, -0.5, -3.0]])
    x = net.forward(y, np.zeros((2, 16, 2)), np.zeros((2, 16))).inputs
    assert x.tolist() == [[10.0, 0.4, 5.0, -0.7], [0.0, 3.0, 0.0, -3.0]]  # bearings untouched
    # read in eq. 53's order, d_o gets the bearing centres -pi/2, pi/2
    net = RFNN(RFNNConfig(column_order="eq53"))
    x = net.forward(y, np.zeros((2, 16, 2)), np.zeros((2, 16))).inputs
    assert x[:, 2].tolist() == [math.pi / 2, -0.5]
    assert x[:, 0].tolist() == [10.0, 0.0]


# --------------------------------------------------------------------------- 2. d s'' / d a


def test_output_jacobian_matches_finite_differences():
    net = RFNN(RFNNConfig(eta=(0.3, 0.7)))
    rng = np.random.default_rng(3)
    S = 3
    y = np.column_stack(
        [
            rng.uniform(0.5, 9.0, S),
            rng.uniform(-2, 2, S),
            rng.uniform(0.2, 4, S),
            rng.uniform(-2, 2, S),
        ]
    )
    a = rng.normal(0.0, 20.0, size=(S, 16, 2))
    s3_prev = rng.uniform(0.0, 0.1, size=(S, 16))
    layers = net.forward(y, a, s3_prev)
    assert np.abs(layers.s4).min() > 1e-2  # away from the kink of |s4| in eq. 11
    jac = net.output_jacobian(layers)
    assert jac.shape == (S, 2, 32)
    h = 1e-6 * np.abs(a).max()
    fd = np.zeros_like(jac)
    for j in range(32):
        r, o = divmod(j, 2)
        ap, am = a.copy(), a.copy()
        ap[:, r, o] += h
        am[:, r, o] -= h
        fd[:, :, j] = (net.forward(y, ap, s3_prev).out - net.forward(y, am, s3_prev).out) / (2 * h)
    rel = np.linalg.norm(jac - fd, axis=2) / np.linalg.norm(fd, axis=2)
    assert rel.max() < 1e-5  # measured ~1e-10
    # output o depends on column o of a only
    assert np.all(jac[:, 0, 1::2] == 0) and np.all(jac[:, 1, 0::2] == 0)


# --------------------------------------------------------------------------- 3. O = d o / d a

OBS_CASES = {
    # name: (obstacles, states (S, 3), expected ctx.avoid, expected clearance-row mask)
    "free": (
        [Shape("circle", 3.0, -2.5, radius=0.5)],
        [[0.5, 0.2, 0.3], [1.5, -0.4, -0.5]],
        [-1, -1],
        [False, False],
    ),
    # circle 0 blocks the way to the target; circle 1 (below, not on the way) is the nearest,
    # for start 0 closer than R: rows 1 and 2 see different obstacles, the clearance row is
    # active for start 0 and not for start 1
    "circle": (
        [Shape("circle", 2.6, 0.7, radius=0.5), Shape("circle", 1.0, -0.3, radius=0.3)],
        [[1.2, 0.4, 0.1], [1.3, 0.45, 0.6]],
        [0, 0],
        [True, False],
    ),
    # a rotated box ahead: start 0 sees a face (bearing gradient 0), start 1 a corner
    "box": (
        [Shape("box", 2.6, 0.6, hx=0.6, hy=0.3, yaw=0.5)],
        [[1.3, 0.0, 0.2], [1.4, 0.9, -0.1]],
        [0, 0],
        [False, False],
    ),
}


@pytest.mark.parametrize("case", list(OBS_CASES))
def test_observation_jacobian_matches_finite_differences(case):
    shapes, z, avoid, active = OBS_CASES[case]
    planner = _planner(RFNNConfig(backend="numpy"))
    target = np.array([6.0, 1.0])
    geo = SceneGeometry(_scene(target, shapes), 3.0, 1.0, False)
    z = np.asarray(z, float)
    S = len(z)
    y, _ = planner.measure(geo, target, z, 0.0)
    # both starts already go round obstacle 0 keeping it on their right (side -1, kept while
    # the threat lasts): away from circle 1 in the "circle" case, which is not grouped in
    side, side_of = np.full(S, -1.0), np.zeros(S, dtype=int)
    ctx = planner.context(z, y, geo, target, side, side_of, 0.0, np.full(S, 0.3))
    assert ctx.avoid.tolist() == avoid
    rng = np.random.default_rng(1)
    a = rng.normal(0.0, 1.0, size=(S, 32))
    s3_prev = rng.uniform(0.0, 0.2, size=(S, 16))
    s4 = planner.net.forward(ctx.y, a.reshape(S, 16, 2), s3_prev).s4
    a *= 0.4 / np.abs(s4).max(axis=1, keepdims=True)  # commands well inside their limits
    o, Ojac, mask = planner.observation_jacobian(ctx, a, s3_prev, geo, target)
    assert Ojac.shape == (S, 32, 3)
    assert mask[:, 2].tolist() == active and mask[:, :2].all()
    layers = planner.net.forward(ctx.y, a.reshape(S, 16, 2), s3_prev)
    z1 = planner.step_model(z, planner.out_scale * layers.out)
    progress = np.sum(
        (z1[:, :2] - z[:, :2]) * np.column_stack([np.cos(z[:, 2]), np.sin(z[:, 2])]), 1
    )
    np.testing.assert_allclose(o[:, 0], progress, rtol=1e-12)  # row 0: distance driven forward
    if case == "circle":  # row 2 sees circle 1, not the avoided circle 0
        assert geo.nearest(z1[:, :2], ctx.tau)[1].tolist() == [1, 1]
    if case == "box":  # the nearest point of z_{k+1}: face for start 0, corner for start 1
        assert geo.surfaces(z1[:, :2], ctx.tau).anchored[:, 0].tolist() == [False, True]
    h = 1e-6 * np.abs(a).max()
    fd = np.zeros_like(Ojac)
    for j in range(32):
        ap, am = a.copy(), a.copy()
        ap[:, j] += h
        am[:, j] -= h
        op = planner.observation_jacobian(ctx, ap, s3_prev, geo, target)[0]
        om = planner.observation_jacobian(ctx, am, s3_prev, geo, target)[0]
        fd[:, j, :] = (op - om) / (2 * h)
    rel = np.linalg.norm(Ojac - fd, axis=1) / np.linalg.norm(fd, axis=1)  # per start and row
    assert np.linalg.norm(fd, axis=1).min() > 1e-3
    assert rel.max() < 1e-5  # measured ~1e-8


# --------------------------------------------------------------------------- 4. EKF step


def _hand_ekf(a, P, O_, e, mask, q):
    """eqs. 12-15 and 41 on the active rows only, one filter at a time."""
    S, n, _ = O_.shape
    a_out, P_out, r_out = np.zeros_like(a), np.zeros_like(P), np.zeros(S)
    for s in range(S):
        act = np.flatnonzero(mask[s])
        Oa, ea, m = O_[s][:, act], e[s][act], len(act)
        OPO = Oa.T @ P[s] @ Oa
        r = 0.5 * (ea @ ea / (64.0 * m) + 3.0 * np.trace(OPO) / m)  # eq. 41
        K = P[s] @ Oa @ np.linalg.inv(r * np.eye(m) + OPO)  # eq. 14
        a_out[s] = a[s] - K @ ea  # eq. 12
        P_out[s] = q * np.eye(n) + (np.eye(n) - K @ Oa.T) @ P[s]  # eq. 15
        r_out[s] = r
    return a_out, P_out, r_out


def _ekf_problem(seed=5, S=3, n=32, M=3):
    rng = np.random.default_rng(seed)
    a = rng.normal(0.0, 1.0, (S, n))
    B = rng.normal(0.0, 1.0, (S, n, n))
    P = B @ np.transpose(B, (0, 2, 1)) / n + np.eye(n)
    G = rng.normal(0.0, 0.3, (S, 2, n))
    Jv = rng.normal(0.0, 0.3, (S, M, 2))
    e = rng.normal(0.0, 0.2, (S, M))
    mask = np.ones((S, M), dtype=bool)
    mask[1, 2] = False  # filter 1: the clearance row is inactive
    mask[2, 0] = False  # filter 2: another row inactive
    e[1, 2], e[2, 0] = 7.0, -3.0  # garbage in the inactive rows must not matter
    return a, P, G, Jv, e, mask


def test_ekf_update_matches_eqs_12_to_15_and_41():
    a, P, G, Jv, e, mask = _ekf_problem()
    O_ = np.transpose(Jv @ G, (0, 2, 1))  # (S, n, M)
    q = 0.5
    a1, P1, r1 = ekf_update(a, P, O_, e, mask, q)
    a2, P2, r2 = _hand_ekf(a, P, O_, e, mask, q)
    np.testing.assert_allclose(r1, r2, rtol=1e-12)
    assert np.abs(a1 - a2).max() < 1e-10
    assert np.abs(P1 - P2).max() < 1e-10 * np.abs(P).max()
    # the masked row: the same step as the filter without that row at all
    keep = [0, 1]
    a3, P3, r3 = ekf_update(
        a[1:2], P[1:2], O_[1:2][:, :, keep], e[1:2, keep], np.ones((1, 2), bool), q
    )
    assert np.abs(a3 - a1[1:2]).max() < 1e-12
    assert np.abs(P3 - P1[1:2]).max() < 1e-12 * np.abs(P).max()
    assert r3[0] == pytest.approx(r1[1], rel=1e-13)


def test_factored_ekf_equals_full_ekf():
    a, P, G, Jv, e, mask = _ekf_problem(seed=8)
    Jv[1, 2] = [40.0, -40.0]  # garbage in an inactive row
    O_ = np.transpose(Jv @ G, (0, 2, 1))  # O = (Jv G)^T, (S, n, M)
    q = 10.0
    full = ekf_update(a, P, O_, e, mask, q)
    fact = ekf_update_factored(a, P, G, Jv, e, mask, q)
    for x, y in zip(full, fact, strict=True):
        assert x.shape == y.shape
        assert np.abs(x - y).max() < 1e-10 * max(1.0, np.abs(x).max())


# --------------------------------------------------------------------------- 5. numba == numpy


@pytest.fixture(scope="module")
def clutter_fields() -> list[Config]:
    return solvable_fields(0, 5, config_from_dict(CLUTTER_BASE))


def _gap(nb, ref, s: int) -> np.ndarray:
    """Largest state or command difference at each step of numba start s (over its length)."""
    n = min(int(nb.steps[s]), len(ref.commands))
    d = np.abs(nb.states[: n + 1, s] - ref.states[: n + 1, s]).max(axis=1)
    d[1:] = np.maximum(d[1:], np.abs(nb.commands[:n, s] - ref.commands[:n, s]).max(axis=1))
    return d


def _pair(rcfg: RFNNConfig, robot, dt, max_range, seed):
    return [
        RFNNPlanner(
            dataclasses.replace(rcfg, backend=b, time_budget=60.0),
            robot,
            dt,
            max_range,
            np.random.default_rng(seed),
        )
        for b in ("numba", "numpy")
    ]


def _plan_or_failure(planner, pose, scene):
    try:
        return planner.plan(pose, 0.0, scene)
    except RFNNPlanFailed as exc:
        return str(exc)


def _barn_like(seed: int) -> Config:
    return barn_like_field(np.random.default_rng(seed))


@pytest.mark.parametrize("which", ["paper-static", 0, 1, 2, 3, 4])
@pytest.mark.parametrize("field", [False, True], ids=["shapes", "field"])
def test_numba_rollout_reproduces_numpy_reference(which, field, clutter_fields):
    cfg = load_config("paper-static") if which == "paper-static" else clutter_fields[which]
    world = World(cfg.world)
    scene = scene_at(world, 0.0, static_field(world, 0.05) if field else None)
    _numba_against_numpy(cfg, scene)


def test_numba_rollout_reproduces_numpy_reference_with_the_field_on_paper_indoor():
    """Boxes, walls and moving robots: the field for the static ones, analytic the others."""
    cfg = load_config("paper-indoor")
    world = World(cfg.world)
    assert world.has_moving and world.n_obstacles >= 5
    _numba_against_numpy(cfg, scene_at(world, 0.0, static_field(world, 0.05)))


@pytest.mark.parametrize("scenario", ["paper-static", "paper-indoor"])
def test_numba_rollout_reproduces_numpy_reference_with_the_papers_readings(scenario):
    """The paper's single layer (`route = "none"`: the product firing, the nearest obstacle,
    the clearance row recovering toward any obstacle, ...) in both backends."""
    cfg = load_config(scenario, ['planner.rfnn.route="none"'])
    assert cfg.planner.rfnn.clearance_recovery == "any"
    world = World(cfg.world)
    # the product firing carries rounding further than the normalised one (measured: 1.7e-10
    # after 109 steps of one start on paper-static, 1e-12 or less in the others)
    _numba_against_numpy(cfg, scene_at(world, 0.0, static_field(world, 0.05)), tol=1e-8)


@pytest.mark.parametrize("seed", [0, 1])
def test_field_queries_of_the_kernel_equal_the_numpy_reference_in_clutter(seed):
    """In dense clutter a rollout's one-sided clearance row sits at its bound (d = R), where
    rounding flips it, so whole rollouts part after a few dozen steps in numba and NumPy alike:
    the queries the rollout makes are compared one by one instead, at 1500 points."""
    from helpers import with_crossing_circle

    from mjnav.planning.rfnn.kernels import geometry as K

    cfg = with_crossing_circle(_barn_like(seed))
    world = World(cfg.world)
    assert world.n_obstacles > 150 and world.has_moving
    scene = scene_at(world, 0.0, static_field(world, 0.05))
    geo = SceneGeometry(scene, 3.0, 1.0, True)
    G = K.scene_arrays(geo)
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(-5.5, 1.5, 1500), rng.uniform(4.0, 10.5, 1500)])
    goal = np.array([-2.0, 13.0])
    for tau in (0.0, 1.7):
        near, index = geo.nearest(pts, tau)
        near_m, index_m = geo.nearest(pts, tau, swept=False)
        clear = geo.clearance(pts, tau)
        block = geo.first_blocking(pts, goal, np.full(len(pts), 2.0), 0.45, tau)
        other = geo.first_blocking(pts, goal, np.full(len(pts), 2.0), 0.45, tau, exclude=block)
        for k, (x, y) in enumerate(pts):
            j, d, nx, ny = K.near_surface(x, y, tau, G, True)
            assert (j, d, nx, ny) == (index[k], near.d[k], near.n[k, 0], near.n[k, 1])
            assert K.near_surface(x, y, tau, G, False)[:2] == (index_m[k], near_m.d[k])
            assert K.clearance(x, y, tau, np.asarray(scene.bounds), G) == clear[k]
            assert K.first_blocking(x, y, *goal, 2.0, 0.45, tau, -1, G) == block[k]
            assert K.first_blocking(x, y, *goal, 2.0, 0.45, tau, block[k], G) == other[k]
    assert (block >= 0).mean() > 0.3 and (other >= 0).mean() > 0.1  # both branches ran
    assert np.any(index == world.n_obstacles - 1)  # the moving one was nearest somewhere


def _numba_against_numpy(cfg: Config, scene: Scene, tol: float = 1e-10) -> None:
    pose = np.asarray(cfg.world.start, float)
    args = (cfg.planner.rfnn, cfg.robot, cfg.planner.dt, cfg.sensing.max_range, 4)
    nb_planner, np_planner = _pair(*args)
    nb, ref = nb_planner.rollout(pose, scene), np_planner.rollout(pose, scene)
    S = cfg.planner.rfnn.starts
    # every start agrees, all the way (measured: at most 7e-13 over the 13 cases here); none is
    # excluded (before M11 a start that chattered, bang-bang with r_k ~ 1e-4, could part at
    # rounding level and the test let half the starts go)
    for s in range(S):
        d = _gap(nb, ref, s)
        assert d.max() <= tol, (s, int(np.argmax(d > tol)), d.max())
        assert (nb.steps[s], nb.reached[s], nb.collided[s]) == (
            ref.steps[s],
            ref.reached[s],
            ref.collided[s],
        ), s
    # the chosen plans (fresh planners, the same seed) are the same
    nb_planner, np_planner = _pair(*args)
    p_nb = _plan_or_failure(nb_planner, pose, scene)
    p_np = _plan_or_failure(np_planner, pose, scene)
    if isinstance(p_nb, str) or isinstance(p_np, str):
        assert p_nb == p_np  # both fail, with the same counts
        return
    assert p_nb.states.shape == p_np.states.shape
    assert np.abs(p_nb.states - p_np.states).max() < 1e-8  # measured <= 1e-14
    assert np.abs(p_nb.commands - p_np.commands).max() < 1e-8
    assert p_nb.info["best_start"] == p_np.info["best_start"]


@pytest.mark.parametrize("sweep", [False, True])
def test_numba_matches_numpy_with_a_moving_obstacle(sweep):
    # a circle crossing the straight line: extrapolated 3 s ahead, swept or not
    scene = _scene(
        [6.0, 0.0],
        [Shape("circle", 3.0, 0.0, radius=0.4)],
        bounds=(-1.0, 8.0, -4.0, 4.0),
        velocities=[[0.0, 0.5]],
    )
    rcfg = RFNNConfig(starts=4, predict_moving=3.0, sweep=sweep)
    nb_planner, np_planner = _pair(rcfg, RobotConfig(), 0.2, 10.0, 0)
    nb = nb_planner.rollout(np.zeros(3), scene)
    ref = np_planner.rollout(np.zeros(3), scene)
    assert nb.steps.tolist() == ref.steps.tolist()
    assert nb.reached.tolist() == ref.reached.tolist()
    assert max(_gap(nb, ref, s).max() for s in range(4)) < 1e-8


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_numpy_reference_on_a_scene_without_obstacles():
    scene = _scene([4.0, 3.0], [], bounds=(-1.0, 6.0, -1.0, 6.0))
    nb_planner, np_planner = _pair(RFNNConfig(starts=2), RobotConfig(), 0.2, 10.0, 0)
    nb = nb_planner.rollout(np.zeros(3), scene)
    ref = np_planner.rollout(np.zeros(3), scene)
    assert nb.reached.all()
    assert np.isfinite(ref.weights).all()
    assert ref.steps.tolist() == nb.steps.tolist()
    assert max(_gap(nb, ref, s).max() for s in range(2)) < 1e-8


def test_scene_labels_are_remembered_per_field_and_static_set():
    """The labels mapped onto the scene's indices are computed once per field and set of
    static obstacles, and are what the mapping gives for each."""
    from mjnav.planning.rfnn.geometry import scene_labels

    cfg = load_config("paper-indoor")
    world = World(cfg.world)
    field = static_field(world, 0.05)
    n = len(field.shapes)  # the field's labels name its shapes 0 .. n - 1
    assert n >= 2
    for static in (range(n), range(1, n + 1), range(1, n + 1), range(n, 0, -1)):
        index = np.append(np.asarray(static), -1)
        labels = scene_labels(field, index)
        assert np.array_equal(labels, index[field.labels])
        assert scene_labels(field, index) is labels  # remembered
    other = static_field(world, 0.1)
    assert scene_labels(other, index).shape == other.labels.shape


# --------------------------------------------------------------------------- 6-7. plans


@pytest.fixture(scope="module")
def paper_static():
    cfg = load_config("paper-static")
    world = World(cfg.world)
    return cfg, world, scene_at(world, 0.0), np.asarray(cfg.world.start, float)


def _plan(cfg, scene, pose, seed):
    planner = RFNNPlanner(
        cfg.planner.rfnn,
        cfg.robot,
        cfg.planner.dt,
        cfg.sensing.max_range,
        np.random.default_rng(seed),
    )
    return planner, planner.plan(pose, 0.0, scene)


def test_plan_is_reproducible_from_its_seed(paper_static):
    cfg, _, scene, pose = paper_static
    _, a = _plan(cfg, scene, pose, 5)
    _, b = _plan(cfg, scene, pose, 5)
    _, c = _plan(cfg, scene, pose, 6)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.commands, b.commands)
    assert np.array_equal(a.info["weights"], b.info["weights"])
    if a.states.shape == c.states.shape:
        assert np.abs(a.states - c.states).max() > 1e-6
    assert not np.array_equal(a.info["weights"][0], c.info["weights"][0])  # eq. 42 draws


def test_paper_static_plan_is_feasible(paper_static):
    cfg, world, scene, pose = paper_static
    planner, plan = _plan(cfg, scene, pose, 0)
    z, v, dt = plan.states, plan.commands, planner.dt
    assert np.array_equal(z[0], pose)
    assert len(v) == len(z) - 1 and plan.times[1] - plan.times[0] == pytest.approx(dt)
    assert math.hypot(*(z[-1, :2] - scene.target)) <= cfg.planner.rfnn.terminal_radius
    clearance = min(world.clearance(p, 0.0)[0] for p in z[:, :2])
    assert clearance >= cfg.robot.radius
    # eq. 52: x_{k+1} = x_k + dt [v cos th, v sin th, w]
    step = np.column_stack([v[:, 0] * np.cos(z[:-1, 2]), v[:, 0] * np.sin(z[:-1, 2]), v[:, 1]])
    err = z[:-1] + dt * step - z[1:]
    err[:, 2] = wrap_angle(err[:, 2])
    assert np.abs(err).max() < 1e-9
    assert v[:, 0].min() >= 0.0 and v[:, 0].max() <= planner.v_max
    assert np.abs(v[:, 1]).max() <= planner.w_max
    # the limits lie inside the wheel-speed diamond |v| + b |w| <= wheel_speed_max
    r = cfg.robot
    assert planner.v_max + r.half_track * planner.w_max <= r.wheel_speed_max + 1e-12
    assert plan.info["predicted_distance_m"] == pytest.approx(
        np.hypot(*np.diff(z[:, :2], axis=0).T).sum(), rel=1e-12
    )


# --------------------------------------------------------------------------- 8. failures


def _ring_scene():
    angles = np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
    ring = [
        Shape("circle", 6 + 1.2 * math.cos(t), 6 + 1.2 * math.sin(t), radius=0.4) for t in angles
    ]  # neighbours overlap: no gap to the target
    return _scene([6.0, 6.0], ring, bounds=(0.0, 10.0, 0.0, 10.0))


# a plan's time budget (eq. 17, 0.5 s) where a test asks what the plan is, not how long it
# takes: a busy machine must not turn a behaviour test into a PlannerTimedOut
ROOMY = 30.0


def test_unreachable_target_raises_typed_failure():
    planner = _planner(RFNNConfig(time_budget=ROOMY))
    with pytest.raises(RFNNPlanFailed) as info:
        planner.plan(np.array([1.0, 1.0, 0.0]), 0.0, _ring_scene())
    assert isinstance(info.value, PlanningFailure)
    msg = str(info.value)
    assert msg.startswith("no RFNN rollout of 8 reached the target clear: ")
    assert msg.endswith(" ran out of steps (256)")


def test_unreachable_target_message_gives_the_step_limit_used():
    planner = _planner(RFNNConfig(time_budget=ROOMY))
    pose = np.array([1.0, 1.0, 0.0])
    limit = planner.step_limit(pose, np.array([6.0, 6.0]))
    assert limit == 256
    with pytest.raises(RFNNPlanFailed) as info:
        planner.plan(pose, 0.0, _ring_scene())
    assert f"({limit})" in str(info.value)


def test_time_budget_exceeded_raises_planner_timed_out():
    planner = _planner(RFNNConfig(time_budget=1e-6))
    with pytest.raises(PlannerTimedOut) as info:
        planner.plan(np.array([0.0, 0.0, 0.0]), 0.0, _scene([6.0, 1.0], []))
    assert isinstance(info.value, PlanningFailure)
    assert "planner.rfnn.time_budget = 1e-06 s (eq. 17)" in str(info.value)
    assert str(info.value).startswith("RFNN plan took ")


# --------------------------------------------------------------------------- 9. config


@pytest.mark.parametrize(
    ("rfnn", "message"),
    [
        ({"sigma": [2.5, 0, 1.0, 1.0]}, "planner.rfnn.sigma[1] = 0: allowed: > 0"),
        ({"sigma": [2.5, 1.0, -1.0, 1.0]}, "planner.rfnn.sigma[2] = -1.0: allowed: > 0"),
        ({"gamma": 1.0}, "planner.rfnn.gamma = 1.0: allowed: >= 0 and < 1"),
        ({"gamma": -0.1}, "planner.rfnn.gamma = -0.1: allowed: >= 0 and < 1"),
        ({"eta": [0.3, 0.0]}, "planner.rfnn.eta[1] = 0.0: allowed: > 0"),
        ({"eta": [-1, 0.3]}, "planner.rfnn.eta[0] = -1: allowed: > 0"),
    ],
)
def test_bad_rfnn_parameters_are_rejected(rfnn, message):
    raw = {**CLUTTER_BASE, "planner": {"rfnn": rfnn}}
    with pytest.raises(ConfigError) as info:
        config_from_dict(raw)
    assert str(info.value) == f"<dict>: {message}"
    assert info.value.key == message.split(" = ")[0]


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("planner.rfnn.sigma=[2.5, 0, 1, 1]", "planner.rfnn.sigma[1] = 0: allowed: > 0"),
        ("planner.rfnn.gamma=1", "planner.rfnn.gamma = 1: allowed: >= 0 and < 1"),
        ("planner.rfnn.gamma=-0.1", "planner.rfnn.gamma = -0.1: allowed: >= 0 and < 1"),
        ("planner.rfnn.eta=[0.3, 0]", "planner.rfnn.eta[1] = 0: allowed: > 0"),
    ],
)
def test_bad_rfnn_overrides_are_rejected(override, message):
    with pytest.raises(ConfigError) as info:
        load_config("paper-static", [override])
    assert str(info.value) == f"<built-in paper-static>: {message}"


def test_edge_values_are_accepted():
    cfg = load_config("paper-static", ["planner.rfnn.gamma=0", "planner.rfnn.eta=[1e-9, 5]"])
    assert cfg.planner.rfnn.gamma == 0.0 and cfg.planner.rfnn.eta == (1e-9, 5.0)
