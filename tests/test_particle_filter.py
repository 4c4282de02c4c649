"""mjnav.sensing.particle_filter: resampling against filterpy, ESS, KLD counts, the odometry
motion model, the likelihood-field beam model, random-particle recovery, health, bad scans,
and the update that `mjnav bench` times."""

import numpy as np
import pytest
from filterpy.monte_carlo import resampling as filterpy_resampling
from filterpy.monte_carlo import systematic_resample as filterpy_systematic

from mjnav.config import config_from_dict
from mjnav.maps.field import searchsorted_right
from mjnav.sensing.lidar import Scan, beam_angles
from mjnav.sensing.occupancy import build_occupancy
from mjnav.sensing.particle_filter import (
    ParticleFilter,
    _systematic_draws,
    beam_sums,
    effective_sample_size,
    kld_count,
    move_particles,
    move_particles_numpy,
    ordered_row_sums,
    systematic_resample,
)
from mjnav.world import Shape

BOUNDS = (-1.0, 4.0, -2.0, 2.0)
SHAPES = [Shape("circle", 2.0, -0.5, radius=0.3)]
TRUE = np.array([0.3, 0.2, 0.4])


def make_pf(seed=0, **loc):
    cfg = config_from_dict({"sensing": {"localization": loc}})
    grid = build_occupancy(BOUNDS, SHAPES, cfg.sensing.localization.resolution)
    pf = ParticleFilter(cfg.sensing.localization, grid, np.random.default_rng(seed), max_range=10.0)
    return pf, cfg


def ray_scan(pose, n=360, noise=0.0, rng=None, offset=(0.1, 0.0)):
    """An exact scan of BOUNDS and SHAPES from ``pose`` (analytic ray casting)."""
    cfg = config_from_dict({"sensing": {"lidar": {"beams": n}}}).sensing.lidar
    angles = beam_angles(cfg)
    x, y, th = pose
    p = np.array([x + np.cos(th) * offset[0], y + np.sin(th) * offset[0]])
    xmin, xmax, ymin, ymax = BOUNDS
    out = []
    for a in th + angles:
        u = np.array([np.cos(a), np.sin(a)])
        ts = [
            (hi - p[i]) / u[i] if u[i] > 0 else (lo - p[i]) / u[i]
            for i, (lo, hi) in enumerate(((xmin, xmax), (ymin, ymax)))
            if u[i] != 0
        ]
        best = min(ts)
        sh = SHAPES[0]
        w = p - np.array([sh.cx, sh.cy])
        b, c = w @ u, w @ w - sh.radius**2
        if b * b - c >= 0 and -b - np.sqrt(b * b - c) > 0:
            best = min(best, -b - np.sqrt(b * b - c))
        out.append(best)
    r = np.array(out)
    if noise:
        r = r + noise * rng.standard_normal(len(r))
    return Scan(0.0, angles, r, np.ones(n, bool), 10.0, offset)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_systematic_resample_equals_filterpy_given_the_same_offset(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    w = rng.random(500) ** 4
    w /= w.sum()
    u = float(rng.random())
    # filterpy draws its offset from numpy's global random(), imported into its module
    monkeypatch.setattr(filterpy_resampling, "random", lambda *a, **k: u)
    assert np.array_equal(systematic_resample(w, len(w), u), filterpy_systematic(w))


def test_resampling_is_low_variance_and_survives_round_off():
    w = np.array([0.5, 0.25, 0.125, 0.125])
    idx = systematic_resample(w, 8, 0.999)
    assert np.bincount(idx, minlength=4).tolist() == [4, 2, 1, 1]
    short = np.full(10, 0.1 - 1e-12)  # sums below 1 (filterpy PR #186)
    assert systematic_resample(short, 10, 0.9999999).max() == 9
    rng = np.random.default_rng(3)
    w = rng.random(100)
    w /= w.sum()
    counts = np.bincount(systematic_resample(w, 1000, 0.37), minlength=100)
    assert np.all(np.abs(counts - 1000 * w) < 1.0 + 1e-9)


def test_effective_sample_size_and_kld_counts():
    assert effective_sample_size(np.full(400, 1 / 400)) == pytest.approx(400)
    assert effective_sample_size(np.array([1.0, 0, 0])) == pytest.approx(1.0)
    n = kld_count(np.array([1, 2, 10, 100]), 0.02, 2.33)
    assert n[0] == 1 and np.all(np.diff(n) > 0)
    # Fox 2003 eq. 12 with k = 100, eps = 0.02, z = 2.33 (1 - delta = 0.99)
    k = 99
    a = 2 / (9 * k)
    assert n[3] == np.ceil(k / 0.04 * (1 - a + np.sqrt(a) * 2.33) ** 3)
    pf, _ = make_pf(particles_min=100, particles_max=3000)
    pf.init_gaussian(TRUE, (0.01, 0.01, 0.01))
    assert 100 <= pf.kld_size() <= 300  # a few bins: near the minimum
    pf.init_uniform()
    assert pf.kld_size() >= 2500  # the whole arena: close to the maximum


def test_odometry_motion_model_exact_without_noise_and_spread_as_alphas():
    pf, _ = make_pf(alpha=(0.0, 0.0, 0.0, 0.0))
    pf.init_gaussian(np.zeros(3), (0.0, 0.0, 0.0))
    pf.predict(1.0, np.pi / 2)  # an arc of a quarter circle: chord at pi/4, turn pi/2
    assert np.allclose(pf.particles, [np.cos(np.pi / 4), np.sin(np.pi / 4), np.pi / 2])
    pf, _ = make_pf(alpha=(0.0, 0.0, 0.04, 0.0), particles_max=20000)
    pf.init_gaussian(np.zeros(3), (0.0, 0.0, 0.0))
    pf.predict(0.5, 0.0)
    assert pf.particles[:, 0].std() == pytest.approx(0.2 * 0.5, rel=0.03)  # sqrt(a3) |trans|
    assert np.abs(pf.particles[:, 1:]).max() == 0.0
    pf, _ = make_pf(alpha=(0.01, 0.0, 0.0, 0.0), particles_max=20000)
    pf.init_gaussian(np.zeros(3), (0.0, 0.0, 0.0))
    pf.predict(0.0, 1.0)  # two half turns, each with std 0.1 * 0.5
    assert pf.particles[:, 2].std() == pytest.approx(np.sqrt(2) * 0.05, rel=0.03)


def test_likelihood_field_beam_model_values_and_peak_at_the_truth():
    pf, cfg = make_pf()
    loc = cfg.sensing.localization
    scan = ray_scan(TRUE)
    p = pf.beam_likelihoods(TRUE[None, :], scan)
    peak = loc.z_hit / (np.sqrt(2 * np.pi) * loc.sigma_hit) + loc.z_rand / 10.0
    assert p.shape == (1, 60)
    assert np.all(p <= peak + 1e-12) and np.median(p) > 0.6 * peak
    offsets = np.array([[0, 0, 0], [0.1, 0, 0], [0, -0.1, 0], [0, 0, 0.1], [0.3, 0.3, 0]])
    logl = np.log(pf.beam_likelihoods(TRUE + offsets, scan)).sum(axis=1)
    assert np.argmax(logl) == 0 and np.all(logl[1:] < logl[0] - 10)


def drive(pf, start, steps, rng, ds=0.05, dth=0.02, noise=0.01):
    """Move the truth along an arc, feed the filter odometry and exact-ish scans."""
    pose = np.array(start, float)
    for _ in range(steps):
        h = pose[2] + dth / 2
        pose = pose + np.array([ds * np.cos(h), ds * np.sin(h), dth])
        pf.predict(ds, dth)
        pf.update(ray_scan(pose, noise=noise, rng=rng))
    return pose


def test_filter_converges_from_03_m_and_02_rad():
    rng = np.random.default_rng(5)
    pf, _ = make_pf(seed=1)
    pf.init_gaussian(TRUE + np.array([0.25, -0.2, 0.15]), (0.3, 0.3, 0.2))
    pose = drive(pf, TRUE, 15, rng)
    est = pf.estimate()
    assert np.hypot(*(est[:2] - pose[:2])) < 0.03
    assert abs(est[2] - pose[2]) < 0.02
    h = pf.health
    assert not h.lost and h.likelihood > 2.0 and h.beams == 60
    assert 200 <= h.particles < 2000  # KLD shrank the set
    assert h.ess > 0


def test_kidnapped_filter_reports_lost_and_injects_random_particles():
    rng = np.random.default_rng(6)
    pf, _ = make_pf(seed=2)
    pf.init_gaussian(TRUE, (0.05, 0.05, 0.05))
    pose = drive(pf, TRUE, 10, rng)
    assert not pf.lost
    kidnapped = np.array([2.8, 1.2, -2.0])
    injected, lost_after = 0, None
    for k in range(20):
        pose = drive(pf, kidnapped if k == 0 else pose, 1, rng)
        injected += pf.health.injected
        if pf.lost and lost_after is None:
            lost_after = k + 1
    assert lost_after is not None and lost_after <= 5  # updates (10 Hz: 0.5 s)
    assert injected > 100


@pytest.mark.parametrize(
    "bad",
    [
        "nan",
        "empty",
        "max",
    ],
)
def test_bad_scans_neither_crash_nor_move_the_estimate(bad):
    rng = np.random.default_rng(7)
    pf, _ = make_pf(seed=3)
    pf.init_gaussian(TRUE, (0.05, 0.05, 0.05))
    drive(pf, TRUE, 5, rng, ds=0.0, dth=0.0)
    before = pf.estimate()
    good = ray_scan(TRUE)
    if bad == "nan":
        scan = Scan(0.0, good.angles, np.full(360, np.nan), np.ones(360, bool), 10.0, good.offset)
    elif bad == "empty":
        scan = Scan(0.0, np.zeros(0), np.zeros(0), np.zeros(0, bool), 10.0, good.offset)
    else:
        scan = Scan(0.0, good.angles, np.full(360, 10.0), np.zeros(360, bool), 10.0, good.offset)
    for _ in range(5):
        pf.predict(0.0, 0.0)
        h = pf.update(scan)
    assert h.beams == 0 and not h.resampled
    assert np.all(np.isfinite(pf.estimate()))
    assert np.allclose(pf.estimate(), before)
    pf.predict(float("nan"), 0.0)  # bad odometry is ignored too
    assert np.allclose(pf.estimate(), before)


def test_update_of_1000_particles_by_60_beams_resamples_and_finds_the_pose():
    """The configuration `mjnav bench` times (goal: <= 2 ms per update; a timing is a
    benchmark's, not a test's): spread particles, one scan, the weights pull them in."""
    pf, _ = make_pf(particles_max=1000)
    scan = ray_scan(TRUE)
    pf.init_gaussian(TRUE, (0.3, 0.3, 0.2))
    before = np.hypot(*(pf.particles[:, :2] - TRUE[:2]).T).mean()
    pf.predict(0.0, 0.0)
    h = pf.update(scan)
    assert pf.health.resampled and h.beams == 60
    after = np.hypot(*(pf.particles[:, :2] - TRUE[:2]).T).mean()
    assert after < 0.6 * before  # the resampled cloud is nearer the true pose
    assert np.hypot(*(pf.estimate()[:2] - TRUE[:2])) < 0.1


# ---------------------------------------------------------------- kernels against their NumPy form


def _cloud(rng, n, spread):
    """A particle cloud of ``n`` around (1, 0, 3) with ``spread`` [m] (heading 3 x that)."""
    return np.column_stack(
        [rng.normal(1.0, spread, n), rng.normal(0.0, spread, n), rng.normal(3.0, 3 * spread, n)]
    )


@pytest.mark.parametrize("seed", range(40))
def test_kld_kernel_gives_the_numpy_count_to_the_particle(seed):
    pf, cfg = make_pf(seed)
    rng = np.random.default_rng(seed)
    n = int(rng.integers(10, cfg.sensing.localization.particles_max + 1))
    p = _cloud(rng, n, [0.01, 0.1, 0.5, 3.0][seed % 4])
    if seed % 5 == 1:  # on the bins' edges, headings at +-pi
        p[:, :2] = np.round(p[:, :2] / 0.5) * 0.5
        p[: n // 2, 2] = np.pi * rng.choice([-1.0, 1.0], n // 2)
    w = rng.random(n) ** 3
    pf.particles, pf.weights = p, w / w.sum()
    pf.rng = np.random.default_rng(seed + 100)
    got = pf.kld_size()
    ref = np.random.default_rng(seed + 100)  # the same two draws, to the NumPy path
    u = float(ref.random())
    assert got == pf.kld_size_numpy(u, ref.permutation(cfg.sensing.localization.particles_max))


def test_kld_kernel_leaves_a_non_finite_particle_to_the_numpy_path():
    pf, _ = make_pf(0)
    p = _cloud(np.random.default_rng(0), 300, 0.2)
    p[:, 0] = np.nan  # every draw: the kernel stops at the first
    pf.particles, pf.weights = p, np.full(300, 1 / 300)
    pf.rng = np.random.default_rng(5)
    ref = np.random.default_rng(5)
    u = float(ref.random())
    with np.errstate(invalid="ignore"):
        assert pf.kld_size() == pf.kld_size_numpy(u, ref.permutation(2000))


@pytest.mark.parametrize("seed", range(30))
def test_systematic_draws_and_search_are_numpys(seed):
    rng = np.random.default_rng(seed)
    m, n = int(rng.integers(1, 2500)), int(rng.integers(1, 2500))
    w = rng.random(m) ** int(rng.integers(1, 8))
    w[rng.random(m) < 0.3] = 0.0
    w[0] += 1e-9
    w /= w.sum()
    u = float(rng.random())
    assert np.array_equal(_systematic_draws(w, n, u), systematic_resample(w, n, u))
    arr = rng.random(m)  # out of order, with a NaN: NumPy's own walk of the search
    arr[int(rng.integers(0, m))] = np.nan
    keys = rng.random(n) * 1.2 - 0.1
    if seed % 2:
        keys.sort()
    assert np.array_equal(searchsorted_right(arr, keys), np.searchsorted(arr, keys, side="right"))


def test_systematic_draws_where_the_forced_last_sum_falls_below_the_one_before():
    w = np.full(10, 0.1 + 1e-12)  # cumsum[-2] > 1.0 = the forced cumsum[-1]
    for u in (0.0, 0.5, 0.9999999):
        assert np.array_equal(_systematic_draws(w, 37, u), systematic_resample(w, 37, u))


@pytest.mark.parametrize("seed", range(10))
def test_beam_sums_are_the_row_sums_of_the_beam_likelihoods_and_their_logs(seed):
    pf, _ = make_pf(seed)
    rng = np.random.default_rng(seed)
    pts = _cloud(rng, int(rng.integers(1, 500)), 0.3)
    scan = ray_scan(TRUE, noise=0.02, rng=rng)
    idx = pf.subsample(scan)
    g = pf.grid
    logw, p_sum = beam_sums(
        pts, scan.ranges[idx], scan.angles[idx], scan.offset[0], scan.offset[1], g.origin[0],
        g.origin[1], pf._inv_res, g.shape[0], g.shape[1], pf._prob, pf._log_prob,
    )  # fmt: skip
    p = pf.beam_likelihoods(pts, scan)
    assert np.array_equal(logw, ordered_row_sums(np.log(p)))
    assert np.array_equal(p_sum, ordered_row_sums(p))


def _weighted_cloud_pf(seed: int):
    """A filter holding 1-3000 seeded particles (tight, medium or wide) with random weights."""
    pf, _ = make_pf(seed)
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 3000))
    pf.particles = _cloud(rng, n, [0.05, 0.5, 2.0][seed % 3])
    w = rng.random(n)
    pf.weights = w / w.sum()
    return pf


@pytest.mark.parametrize("seed", range(10))
def test_covariance_kernel_is_the_numpy_covariance(seed):
    pf = _weighted_cloud_pf(seed)
    assert np.array_equal(pf.covariance(), pf.covariance_numpy())
    mu = pf.estimate()
    assert np.array_equal(pf.covariance(mu), pf.covariance_numpy(mu))


def test_a_filtered_run_is_the_same_with_the_kld_kernel_as_with_numpy(monkeypatch):
    """15 updates, resampling every time: the same particles and weights either way."""

    def run(numpy_path):
        pf, _ = make_pf(3)
        pf.init_gaussian(TRUE, (0.2, 0.2, 0.1))
        if numpy_path:
            monkeypatch.setattr(
                pf, "kld_size", lambda: pf.kld_size_numpy(float(pf.rng.random()),
                                                          pf.rng.permutation(2000))
            )  # fmt: skip
        rng = np.random.default_rng(9)
        for _ in range(15):
            pf.predict(0.03, 0.01)
            pf.update(ray_scan(TRUE, noise=0.02, rng=rng))
        return pf.particles.copy(), pf.weights.copy()

    (p1, w1), (p2, w2) = run(False), run(True)
    assert np.array_equal(p1, p2) and np.array_equal(w1, w2)


@pytest.mark.parametrize("seed", range(10))
def test_estimate_kernel_is_the_numpy_estimate(seed):
    pf = _weighted_cloud_pf(seed)
    assert np.array_equal(pf.estimate(), pf.estimate_numpy())


@pytest.mark.parametrize("seed", range(8))
def test_motion_kernel_moves_every_particle_as_numpy_does(seed):
    """`move_particles` against its NumPy reference, to the bit, on seeded clouds with headings
    near +-pi (where the wrap flips) and odometry steps from zero to a fast turn."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 3000))
    cloud = _cloud(rng, n, [0.05, 0.5, 2.0][seed % 3])
    cloud[: n // 4, 2] = np.pi - rng.uniform(0.0, 0.01, n // 4)  # about to wrap
    noise = rng.standard_normal((n, 3))
    rot, trans = [(0.0, 0.0), (0.004, 0.013), (-0.05, 0.02), (0.3, -0.01)][seed % 4]
    s_rot, s_trans = float(rng.uniform(0, 0.05)), float(rng.uniform(0, 0.05))
    fast, slow = cloud.copy(), cloud.copy()
    move_particles(fast, noise, rot, trans, s_rot, s_trans)
    move_particles_numpy(slow, noise, rot, trans, s_rot, s_trans)
    assert np.array_equal(fast, slow)
    assert np.array_equal(np.signbit(fast), np.signbit(slow))
    assert not np.array_equal(fast, cloud) or (s_rot == s_trans == rot == trans == 0.0)
