"""An AMCL-style particle filter on the static map (Thrun, Burgard and Fox, *Probabilistic
Robotics*, ch. 4.3, 5.4, 6.4, 8.3; Fox 2003 for KLD sampling).

One update (`ParticleFilter.predict` then `ParticleFilter.update`):

1. motion: the wheel encoders' arc ``(ds, dtheta)`` split as ``rot1 = rot2 = dtheta / 2``,
   ``trans = ds``, each sampled with the four alpha noise parameters (PR table 5.6, with AMCL's
   standard-deviation form ``std = sqrt(a1 rot^2 + a2 trans^2)``);
2. measurement: the likelihood field (PR table 6.3) on an even subsample of the scan's beams,
   ``p = z_hit N(dist; 0, sigma_hit) + z_rand / z_max`` per beam, multiplied over beams (summed
   in logs); beams without a return are skipped (PR 6.4);
3. the fast and slow averages of the mean beam likelihood (PR table 8.3, augmented MCL): the
   fast one below ``lost_likelihood``, or below ``lost_ratio`` times the slow one, is the
   "lost" flag; while lost, resampling keeps ``particles_max`` particles and injects uniformly
   drawn ones with probability ``max(0, 1 - w_fast / w_slow)`` (ours: PR injects at any
   deficit; the slow average rises at the fast rate and holds while lost, see `update`);
4. resampling when the effective sample size ``1 / sum w^2`` falls below ``resample_ess`` times
   the particle count: the count from KLD sampling (Fox 2003, eq. 12), the draw by low-variance
   (systematic) resampling with the run's Generator (PR table 4.4; filterpy's
   ``systematic_resample`` with the same offset gives the same indices, tested).

Every random draw comes from the Generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mjnav.config import LocalizationConfig
from mjnav.maps.field import searchsorted_right
from mjnav.sensing.lidar import Scan
from mjnav.sensing.occupancy import OccupancyGrid


@njit(cache=True)
def ordered_sum(a: np.ndarray) -> float:
    """sum(a) in index order. NumPy's SIMD sums and BLAS dots may group the terms by the
    array's memory alignment, so the same values at another address can sum to another last
    bit; these loops do not (numba keeps strict float order), and a same-seed run stays
    bit-identical."""
    s = 0.0
    for x in a:
        s += x
    return s


@njit(cache=True)
def ordered_dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b in index order (see `ordered_sum`)."""
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * b[i]
    return s


@njit(cache=True)
def ordered_row_sums(a: np.ndarray) -> np.ndarray:
    """The sum of each row of a 2-D array, in index order (see `ordered_sum`)."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        s = 0.0
        for j in range(a.shape[1]):
            s += a[i, j]
        out[i] = s
    return out


@njit(cache=True)
def beam_cells(particles, ranges, angles, ox, oy, x0, y0, inv_res, rows, cols):
    """(n_particles, n_beams) flat index of the cell each beam's end falls in, seen from each
    particle (beams of ``ranges`` at ``angles`` from the sensor at ``ox, oy`` in the robot
    frame). In scalar loops: NumPy's vectorised cos and sin may take another code path for
    the same value at another address, and one ulp moves a beam end across a cell edge now
    and then (a same-seed run must stay bit-identical)."""
    n, m = particles.shape[0], ranges.shape[0]
    bx, by = np.empty(m), np.empty(m)
    for k in range(m):
        bx[k] = ox + ranges[k] * math.cos(angles[k])
        by[k] = oy + ranges[k] * math.sin(angles[k])
    out = np.empty((n, m), dtype=np.intp)
    for i in range(n):
        c, s = math.cos(particles[i, 2]), math.sin(particles[i, 2])
        px, py = particles[i, 0], particles[i, 1]
        for k in range(m):
            ex = px + c * bx[k] - s * by[k]
            ey = py + s * bx[k] + c * by[k]
            # truncation equals floor here: anything below cell 1 is clipped to the ring anyway
            j = int(min(max((ex - x0) * inv_res, 0.0), cols - 1))
            r = int(min(max((ey - y0) * inv_res, 0.0), rows - 1))
            out[i, k] = r * cols + j
    return out


@njit(cache=True)
def beam_sums(particles, ranges, angles, ox, oy, x0, y0, inv_res, rows, cols, prob, log_prob):
    """Per particle, the sums over beams (in beam order) of ``log_prob`` and of ``prob`` at
    the cells `beam_cells` gives: ``ordered_row_sums(np.log(prob[cells]))`` and
    ``ordered_row_sums(prob[cells])`` without the (n_particles, n_beams) arrays, with
    ``log_prob = np.log(prob)`` taken once (the same elementwise logs). The cells are
    `beam_cells`' expressions, operation for operation (tested)."""
    n, m = particles.shape[0], ranges.shape[0]
    bx, by = np.empty(m), np.empty(m)
    for k in range(m):
        bx[k] = ox + ranges[k] * math.cos(angles[k])
        by[k] = oy + ranges[k] * math.sin(angles[k])
    log_sum, sum_ = np.empty(n), np.empty(n)
    for i in range(n):
        c, s = math.cos(particles[i, 2]), math.sin(particles[i, 2])
        px, py = particles[i, 0], particles[i, 1]
        sl, sp = 0.0, 0.0
        for k in range(m):
            ex = px + c * bx[k] - s * by[k]
            ey = py + s * bx[k] + c * by[k]
            j = int(min(max((ex - x0) * inv_res, 0.0), cols - 1))
            r = int(min(max((ey - y0) * inv_res, 0.0), rows - 1))
            cell = r * cols + j
            sl += log_prob[cell]
            sp += prob[cell]
        log_sum[i] = sl
        sum_[i] = sp
    return log_sum, sum_


@njit(cache=True)
def _estimate_sums(w, p):
    """``ordered_dot(w, .)`` of x, y, sin(theta), cos(theta): four sums in index order."""
    sx = sy = ss = sc = 0.0
    for i in range(w.shape[0]):
        sx += w[i] * p[i, 0]
        sy += w[i] * p[i, 1]
        ss += w[i] * np.sin(p[i, 2])
        sc += w[i] * np.cos(p[i, 2])
    return sx, sy, ss, sc


@njit(cache=True)
def _wrap1(x: float) -> float:
    """`wrap` of one value as NumPy computes it: ``pi - mod(pi - x, 2 pi)``, NumPy's mod
    being fmod (exact) moved to the divisor's sign (``npy_divmod``), +0 for a zero."""
    two_pi = 2 * np.pi
    mod = np.fmod(np.pi - x, two_pi)
    if mod != 0.0:  # (NaN too: it stays NaN)
        if mod < 0.0:
            mod += two_pi
    else:
        mod = 0.0
    return np.pi - mod


@njit(cache=True)
def move_particles(p, noise, rot, trans, s_rot, s_trans):
    """`move_particles_numpy` particle by particle, in place: the same operations in the same
    order (libm's cos and sin, as NumPy's on this build; `_wrap1` as NumPy's `wrap`)."""
    for k in range(p.shape[0]):
        r1 = rot + s_rot * noise[k, 0]
        tr = trans + s_trans * noise[k, 1]
        r2 = rot + s_rot * noise[k, 2]
        heading = p[k, 2] + r1
        p[k, 0] += tr * np.cos(heading)
        p[k, 1] += tr * np.sin(heading)
        p[k, 2] = _wrap1(heading + r2)


def move_particles_numpy(p, noise, rot, trans, s_rot, s_trans) -> None:
    """The odometry motion model's step of every particle (PR table 5.6, rot1 = rot2 = rot),
    in place; ``noise`` (n, 3) standard normal draws. The reference of `move_particles`."""
    r1 = rot + s_rot * noise[:, 0]
    tr = trans + s_trans * noise[:, 1]
    r2 = rot + s_rot * noise[:, 2]
    heading = p[:, 2] + r1
    p[:, 0] += tr * np.cos(heading)
    p[:, 1] += tr * np.sin(heading)
    p[:, 2] = wrap(heading + r2)


@njit(cache=True)
def _covariance(p: np.ndarray, w: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """`ParticleFilter.covariance` about ``mu``: d = p - mu (heading wrapped), the sums of
    (w d_i) d_j over particles in index order, as its NumPy form takes them."""
    n = p.shape[0]
    d = np.empty((n, 3))
    wd = np.empty((n, 3))
    for k in range(n):
        d[k, 0] = p[k, 0] - mu[0]
        d[k, 1] = p[k, 1] - mu[1]
        d[k, 2] = _wrap1(p[k, 2] - mu[2])
        for i in range(3):
            wd[k, i] = d[k, i] * w[k]
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(n):
                s += wd[k, i] * d[k, j]
            out[i, j] = s
    return out


@njit(cache=True)
def _systematic_draws(weights: np.ndarray, n: int, u: float) -> np.ndarray:
    """`systematic_resample` in one kernel: the cumulative sum in index order, the positions
    ``(u + k) / n``, NumPy's search (`searchsorted_right`)."""
    m = weights.shape[0]
    cumsum = np.empty(m)
    s = 0.0
    for i in range(m):
        s += weights[i]
        cumsum[i] = s
    cumsum[m - 1] = 1.0
    positions = np.empty(n)
    for k in range(n):
        positions[k] = (u + float(k)) / n
    ordered = True  # then every search gives the one answer: a merge of the sorted positions
    for i in range(1, m):
        if not cumsum[i - 1] <= cumsum[i]:  # (NaN too)
            ordered = False
            break
    if ordered and m > 0 and cumsum[0] == cumsum[0]:
        for k in range(1, n):
            if not positions[k - 1] <= positions[k]:
                ordered = False
                break
    if ordered:
        idx = np.empty(n, dtype=np.intp)
        j = 0
        for k in range(n):
            while j < m and cumsum[j] <= positions[k]:  # how many are <= the position
                j += 1
            idx[k] = j
    else:
        idx = searchsorted_right(cumsum, positions)
    for k in range(n):
        if idx[k] > m - 1:
            idx[k] = m - 1
    return idx


@njit(cache=True)
def _kld_kernel(weights, particles, u, perm, bin_xy, bin_th, table, n_min):
    """`ParticleFilter.kld_size` after its two draws (offset ``u``, permutation ``perm``):
    the same bins, keys and count; -1 when a value is not finite (the caller then takes the
    NumPy path, whose float-to-int casts of NaN are NumPy's own)."""
    n_max = perm.shape[0]
    draws = _systematic_draws(weights, n_max, u)
    keys = np.empty(n_max, dtype=np.int64)
    size = 1
    while size < 2 * n_max:
        size *= 2
    mask = size - 1
    used = np.zeros(size, dtype=np.bool_)
    table_keys = np.empty(size, dtype=np.int64)
    k = 0
    for i in range(n_max):
        j = draws[perm[i]]
        x, y, th = particles[j, 0], particles[j, 1], particles[j, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            return -1
        wth = _wrap1(th)
        fx, fy = math.floor(x / bin_xy), math.floor(y / bin_xy)
        ft = math.floor((wth + np.pi) / bin_th)
        if not (abs(fx) < 2.0**62 and abs(fy) < 2.0**62 and abs(ft) < 2.0**62):
            return -1
        bx, by, bt = np.int64(fx), np.int64(fy), np.int64(ft)
        keys[i] = ((bx + (1 << 20)) << 40) | ((by + (1 << 20)) << 16) | bt
        # k(n): the bins among the first n draws, counted as they come (an open-addressing
        # set of the keys seen): the first n that satisfies the bound ends the count
        z = np.uint64(keys[i])  # splitmix64's finaliser: every bit of the key moves the slot
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        h = np.int64((z ^ (z >> np.uint64(31))) & np.uint64(mask))
        while used[h] and table_keys[h] != keys[i]:
            h = (h + 1) & mask
        if not used[h]:
            used[h] = True
            table_keys[h] = keys[i]
            k += 1
        n = i + 1
        if float(n) >= table[k] and n >= n_min:
            return n
    return n_max


_WARM = [False]


def warm_up() -> None:
    """Load the filter's kernels (numba caches them on disk) once per process, on the
    argument types the filter passes, before a run's first update rather than inside it."""
    if _WARM[0]:
        return
    w, p, r = np.full(2, 0.5), np.zeros((2, 3)), np.ones(1)
    beam_sums(p, r, r, 0.0, 0.0, 0.0, 0.0, 1.0, 2, 2, np.ones(4), np.zeros(4))
    _kld_kernel(w, p, 0.5, np.arange(2), 0.5, 0.5, np.ones(3), 1)
    _systematic_draws(w, 2, 0.5)
    _covariance(p, w, np.zeros(3))
    move_particles(p, p, 0.0, 0.0, 0.0, 0.0)
    _estimate_sums(w, p)
    ordered_dot(w, w)
    ordered_sum(w)
    _WARM[0] = True


UPDATE_MIN_D = 0.01  # [m] weights change only after this much travel (AMCL update_min_d) ...
UPDATE_MIN_A = 0.02  # [rad] ... or this much turning: a repeated scan is not new evidence


def wrap(a: np.ndarray | float) -> np.ndarray | float:
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2 * np.pi)


def systematic_resample(weights: np.ndarray, n: int, u: float) -> np.ndarray:
    """Indices of ``n`` low-variance draws from normalised ``weights`` at offset ``u`` in [0, 1).

    Positions ``(u + k) / n``; the last cumulative weight is forced to 1 (filterpy PR #186).
    """
    cumsum = np.cumsum(weights)
    cumsum[-1] = 1.0
    positions = (u + np.arange(n)) / n
    return np.minimum(np.searchsorted(cumsum, positions, side="right"), len(weights) - 1)


def effective_sample_size(weights: np.ndarray) -> float:
    """``1 / sum w_i^2`` of normalised weights (Liu 1996; PR sec. 4.3.4)."""
    w = np.ascontiguousarray(weights, dtype=float)
    return float(1.0 / ordered_dot(w, w))


def kld_count(k: np.ndarray | int, err: float, z: float) -> np.ndarray:
    """Particles needed for ``k`` occupied bins (Fox 2003, eq. 12, Wilson-Hilferty)."""
    k = np.asarray(k, dtype=float)
    km1 = np.maximum(k - 1.0, 1.0)
    a = 2.0 / (9.0 * km1)
    n = km1 / (2.0 * err) * (1.0 - a + np.sqrt(a) * z) ** 3
    return np.where(k <= 1, 1.0, np.ceil(n))


@dataclass(frozen=True)
class Health:
    """The filter's health after an update, logged every step."""

    ess: float  # effective sample size [-]
    particles: int
    likelihood: float  # [1/m] mean beam likelihood of this scan (weighted over particles)
    w_fast: float  # [1/m]
    w_slow: float  # [1/m]
    lost: bool
    resampled: bool
    injected: int  # random particles put in by the last resampling
    beams: int  # beams weighed

    def as_dict(self) -> dict[str, float | int | bool]:
        return dict(self.__dict__)


class ParticleFilter:
    """Particles ``(n, 3)`` [m, m, rad] and normalised weights on an `OccupancyGrid`."""

    def __init__(
        self,
        cfg: LocalizationConfig,
        grid: OccupancyGrid,
        rng: np.random.Generator,
        *,
        max_range: float,
        free_clearance: float = 0.0,
    ) -> None:
        if cfg.particles_min > cfg.particles_max:
            raise ValueError(
                f"sensing.localization.particles_min = {cfg.particles_min} must not exceed "
                f"particles_max = {cfg.particles_max}"
            )
        self.cfg, self.grid, self.rng = cfg, grid, rng
        warm_up()
        self.max_range = max_range
        a = cfg.alpha
        self.alpha = tuple(float(x) for x in a)
        p_hit = (
            cfg.z_hit
            / (np.sqrt(2 * np.pi) * cfg.sigma_hit)
            * np.exp(-0.5 * (grid.distance / cfg.sigma_hit) ** 2)
        )
        self._p_rand = cfg.z_rand / max_range  # [1/m]
        prob = p_hit + self._p_rand
        # the outermost ring stands for everything off the grid (indices are clipped to it)
        prob[0, :] = prob[-1, :] = prob[:, 0] = prob[:, -1] = max(self._p_rand, 1e-300)
        self._prob = prob.ravel()
        self._log_prob = np.log(self._prob)  # `beam_sums`: the logs update would take
        self._cols = grid.shape[1]
        self._inv_res = 1.0 / grid.resolution
        self._free = grid.free_cells(free_clearance)
        if len(self._free) == 0:
            raise ValueError("the map has no free cell to place random particles in")
        self.particles = np.zeros((cfg.particles_max, 3))
        self.weights = np.full(cfg.particles_max, 1.0 / cfg.particles_max)
        self.w_slow = 0.0
        self.w_fast = 0.0
        self._since_d = self._since_a = 0.0  # [m, rad] travel, turn since the last weight update
        self._first = True
        self.health = Health(float(len(self.weights)), len(self.weights), 0.0, 0.0, 0.0, False,
                             False, 0, 0)  # fmt: skip

    # ------------------------------------------------------------------ initialisation

    def init_gaussian(self, mean: np.ndarray, std: tuple[float, float, float]) -> None:
        """Particles ~ N(mean, diag(std^2)), as many as ``particles_max``."""
        n = self.cfg.particles_max
        self.particles = np.asarray(mean, float) + self.rng.standard_normal((n, 3)) * np.asarray(
            std, float
        )
        self.particles[:, 2] = wrap(self.particles[:, 2])
        self.weights = np.full(n, 1.0 / n)
        self.w_slow = self.w_fast = 0.0
        self._first = True

    def random_particles(self, n: int) -> np.ndarray:
        """``n`` poses uniform over the free cells (jittered within the cell), any heading."""
        res = self.grid.resolution
        pick = self._free[self.rng.integers(0, len(self._free), n)]
        xy = pick + (self.rng.random((n, 2)) - 0.5) * res
        th = self.rng.uniform(-np.pi, np.pi, n)
        return np.column_stack([xy, th])

    def init_uniform(self) -> None:
        n = self.cfg.particles_max
        self.particles = self.random_particles(n)
        self.weights = np.full(n, 1.0 / n)
        self.w_slow = self.w_fast = 0.0
        self._first = True

    # ------------------------------------------------------------------ motion

    def predict(self, ds: float, dtheta: float) -> None:
        """Move every particle by the odometry arc ``ds`` [m], ``dtheta`` [rad] with noise."""
        ds, dtheta = float(ds), float(dtheta)
        if not (math.isfinite(ds) and math.isfinite(dtheta)):
            return
        a1, a2, a3, a4 = self.alpha
        n = len(self.particles)
        rot = dtheta / 2  # rot1 = rot2: the arc's chord leaves at half the turn (PR 5.4)
        trans = ds
        # (Python floats: NumPy's arithmetic; sqrt is correctly rounded in both)
        s_rot = math.sqrt(a1 * rot * rot + a2 * trans * trans)
        s_trans = math.sqrt(a3 * trans * trans + a4 * 2 * rot * rot)
        noise = self.rng.standard_normal((n, 3))
        p = self.particles
        if p.dtype == np.float64 and p.flags.c_contiguous:
            move_particles(p, noise, rot, trans, s_rot, s_trans)  # (Python floats, as typed)
        else:
            move_particles_numpy(p, noise, rot, trans, s_rot, s_trans)
        self._since_d += abs(ds)
        self._since_a += abs(dtheta)

    # ------------------------------------------------------------------ measurement

    def beam_likelihoods(self, particles: np.ndarray, scan: Scan) -> np.ndarray:
        """(n_particles, n_beams) likelihood-field beam likelihoods [1/m] (PR table 6.3)."""
        cells = beam_cells(*self._beam_inputs(particles, scan, self.subsample(scan)))
        return self._prob[cells]

    def _beam_inputs(self, particles: np.ndarray, scan: Scan, idx: np.ndarray) -> tuple:
        """The arguments `beam_cells` and `beam_sums` share: the particles, the beams ``idx``
        (ranges, angles), the sensor's offset and the grid's origin, inverse cell and shape."""
        g = self.grid
        return (
            np.ascontiguousarray(particles, dtype=float),
            np.ascontiguousarray(scan.ranges[idx], dtype=float),
            np.ascontiguousarray(scan.angles[idx], dtype=float),
            float(scan.offset[0]),
            float(scan.offset[1]),
            g.origin[0],
            g.origin[1],
            self._inv_res,
            *g.shape,
        )

    def subsample(self, scan: Scan) -> np.ndarray:
        """Indices of an even subsample of ``beams`` beams, those with a finite return."""
        n = len(scan.ranges)
        step = max(n // self.cfg.beams, 1)
        idx = np.arange(0, n, step)[: self.cfg.beams]
        ok = scan.valid[idx] & np.isfinite(scan.ranges[idx]) & np.isfinite(scan.angles[idx])
        ok &= (scan.ranges[idx] > 0) & (scan.ranges[idx] < self.max_range)
        return idx[ok]

    def update(self, scan: Scan) -> Health:
        """Weigh the particles by ``scan``, update the health, resample when the ESS is low."""
        cfg = self.cfg
        idx = self.subsample(scan)
        if len(idx) == 0:  # nothing to weigh: the estimate stays as it is
            self.health = Health(
                self.ess, len(self.weights), 0.0, self.w_fast, self.w_slow,
                self.lost, False, 0, 0,
            )  # fmt: skip
            return self.health
        # sum over beams of log p (the particle's log likelihood) and of p: `beam_sums`, as
        # ordered_row_sums(np.log(p)) and ordered_row_sums(p) of p = beam_likelihoods(...)
        logw, p_sum = beam_sums(
            *self._beam_inputs(self.particles, scan, idx), self._prob, self._log_prob
        )
        w_avg = ordered_dot(self.weights, p_sum) / len(idx)  # [1/m] mean beam
        if self._first or self.w_slow == 0.0:
            self.w_slow = self.w_fast = w_avg
        else:
            # ours: the slow average rises at the fast rate (the prior's poor start would
            # otherwise hold it low for long) and falls at the slow one; while lost it holds,
            # so the flag and the injection last until the filter fits the map again
            rate = cfg.alpha_fast if w_avg > self.w_slow else cfg.alpha_slow
            if not self.lost:
                self.w_slow += rate * (w_avg - self.w_slow)
            self.w_fast += cfg.alpha_fast * (w_avg - self.w_fast)
        moved = self._first or self._since_d >= UPDATE_MIN_D or self._since_a >= UPDATE_MIN_A
        resampled, injected = False, 0
        if moved:
            logw = logw + np.log(np.maximum(self.weights, 1e-300))
            w = np.exp(logw - logw.max())
            self.weights = w / ordered_sum(w)
            self._since_d = self._since_a = 0.0
            self._first = False
            if self.ess < cfg.resample_ess * len(self.weights):
                injected = self.resample()
                resampled = True
        self.health = Health(
            self.ess, len(self.weights), w_avg, self.w_fast, self.w_slow, self.lost,
            resampled, injected, len(idx),
        )  # fmt: skip
        return self.health

    @property
    def ess(self) -> float:
        return effective_sample_size(self.weights)

    @property
    def lost(self) -> bool:
        cfg = self.cfg
        return bool(self.w_fast < cfg.lost_likelihood or self.w_fast < cfg.lost_ratio * self.w_slow)

    # ------------------------------------------------------------------ resampling

    def kld_size(self) -> int:
        """Particle count by KLD sampling: draws in random order until ``n >= kld(k(n))`` and
        ``n >= particles_min``, ``k(n)`` the bins the first ``n`` draws occupy (Fox 2003).

        One kernel (`_kld_kernel`) after the two draws; `kld_size_numpy` is the reference it
        is held equal to (tests) and the path for non-finite particles."""
        cfg = self.cfg
        n_max = cfg.particles_max
        u = float(self.rng.random())
        perm = self.rng.permutation(n_max)
        n = _kld_kernel(
            np.ascontiguousarray(self.weights, dtype=float),
            np.ascontiguousarray(self.particles, dtype=float),
            u,
            perm,
            float(cfg.kld_bin[0]),
            float(cfg.kld_bin[1]),
            self._kld_table(),
            int(cfg.particles_min),
        )
        if n < 0:
            return self.kld_size_numpy(u, perm)
        return max(cfg.particles_min, min(n, n_max))  # (particles_min <= particles_max)

    def _kld_table(self) -> np.ndarray:
        """`kld_count` of 0 .. particles_max bins, computed once (as one array: the same
        elementwise values `kld_count` gives the bin counts of a draw)."""
        cfg = self.cfg
        key = (cfg.particles_max, cfg.kld_err, cfg.kld_z)
        if getattr(self, "_kld_key", None) != key:
            self._kld_key = key
            self._kld_tab = kld_count(np.arange(cfg.particles_max + 1), cfg.kld_err, cfg.kld_z)
        return self._kld_tab

    def kld_size_numpy(self, u: float, perm: np.ndarray) -> int:
        """`kld_size` in NumPy, given its draws: offset ``u`` and permutation ``perm``."""
        cfg = self.cfg
        n_max = cfg.particles_max
        draws = systematic_resample(self.weights, n_max, u)
        draws = draws[perm]
        q = self.particles[draws]
        bx = np.floor(q[:, 0] / cfg.kld_bin[0]).astype(np.int64)
        by = np.floor(q[:, 1] / cfg.kld_bin[0]).astype(np.int64)
        bt = np.floor((wrap(q[:, 2]) + np.pi) / cfg.kld_bin[1]).astype(np.int64)
        key = ((bx + (1 << 20)) << 40) | ((by + (1 << 20)) << 16) | bt  # one int per bin
        _, first = np.unique(key, return_index=True)
        first.sort()
        ns = np.arange(1, n_max + 1)
        k = np.searchsorted(first, ns, side="left")  # bins among the first n draws
        ok = (ns >= kld_count(k, cfg.kld_err, cfg.kld_z)) & (ns >= cfg.particles_min)
        n = int(ns[np.argmax(ok)]) if ok.any() else n_max
        return int(np.clip(n, cfg.particles_min, n_max))

    def resample(self) -> int:
        """Low-variance resampling to the KLD count, with random particles injected when the
        fast likelihood average fell below the slow one (PR table 8.3). Returns how many."""
        lost = self.lost
        # ours: inject only while lost (a small deficit of w_fast is noise, occlusion by moving
        # obstacles; random particles then only blur a good estimate), and then the full set
        p_inject = max(0.0, 1.0 - self.w_fast / self.w_slow) if lost and self.w_slow > 0 else 0.0
        n = self.cfg.particles_max if lost else self.kld_size()
        # (`systematic_resample` in one kernel: the same indices, tested)
        idx = _systematic_draws(
            np.ascontiguousarray(self.weights, dtype=float), n, float(self.rng.random())
        )
        new = self.particles[idx]
        inject = self.rng.random(n) < p_inject
        m = int(inject.sum())
        if m:
            new[inject] = self.random_particles(m)
        self.particles = new
        self.weights = np.full(n, 1.0 / n)
        return m

    # ------------------------------------------------------------------ estimate

    def estimate(self) -> np.ndarray:
        """[m, m, rad] weighted mean pose (heading: circular mean)."""
        w, p = self.weights, self.particles
        # the four `ordered_dot`s in one kernel (`_estimate_sums`: each its own sum in order,
        # the headings' sines and cosines libm's, as NumPy's on this build)
        sx, sy, ss, sc = _estimate_sums(
            np.ascontiguousarray(w, dtype=float), np.ascontiguousarray(p, dtype=float)
        )
        return np.array([sx, sy, math.atan2(ss, sc)])

    def estimate_numpy(self) -> np.ndarray:
        """`estimate` with one `ordered_dot` per sum (the reference)."""
        w, p = self.weights, self.particles
        th = np.arctan2(ordered_dot(w, np.sin(p[:, 2])), ordered_dot(w, np.cos(p[:, 2])))
        return np.array([ordered_dot(w, p[:, 0].copy()), ordered_dot(w, p[:, 1].copy()), th])

    def covariance(self, mu: np.ndarray | None = None) -> np.ndarray:
        """[m^2, rad^2] weighted covariance of the particles about ``mu``, by default the
        `estimate` (pass it when at hand: the same value). `_covariance` computes it as
        `covariance_numpy` does (tested)."""
        mu = self.estimate() if mu is None else mu
        return _covariance(
            np.ascontiguousarray(self.particles, dtype=float),
            np.ascontiguousarray(self.weights, dtype=float),
            np.ascontiguousarray(mu, dtype=float),
        )

    def covariance_numpy(self, mu: np.ndarray | None = None) -> np.ndarray:
        """`covariance` in NumPy (the reference)."""
        w, p = self.weights, self.particles
        mu = self.estimate() if mu is None else mu
        d = p - mu
        d[:, 2] = wrap(d[:, 2])
        wd = d * w[:, None]
        return np.array(
            [[ordered_dot(wd[:, i].copy(), d[:, j].copy()) for j in range(3)] for i in range(3)]
        )
