"""PD-type iterative online learning of the persistent disturbance (section 3.2.2, eqs. 26-33).

Each iteration K is the latest window of k transitions along the path ("dynamic iterative
route", Fig. 4): start and end move one control step per iteration, and position i of the
window plays the role of the trial time of classical ILC. With sigma = z - x (eq. 27) the
window is lifted as (eq. 28-29)

    sigma_K = sigma_0 - B Delta_K,        B_ij = d x_{i+1} / d Delta_j  (j <= i, else 0),

where sigma_0 collects the known terms (sigma_1, the plan's increments A_bar v and the applied
inputs A u) and Delta_K = [Delta_1 .. Delta_k] is the disturbance over the window. The learner
(eq. 30) is

    Delta_{K+1} = lambda_f Delta_K + G [lambda_p R_LL + lambda_d (I - R_LL)] e_K,

R_LL the block shift (lower triangular Toeplitz of [0, I, 0, ...], I of size n2 = 3).
With ``grow = true`` (default) learning starts at the first step on a window that grows to k
(the law restricted to its leading positions); ``false`` waits for k transitions.

How the estimate is expressed (``space``). The injected disturbance of section 5.2-5.3 is
added to the applied body velocities, so by default Delta_j = w_j in [m/s, rad/s] and
``B_ij = dt A(theta_j)`` (A of eq. 52, theta_j measured: exact for the kinematic plant). With
``space = "state"`` Delta_j is a world-frame state rate [m/s, m/s, rad/s], ``B_ij = dt I``
(a body-frame bias then turns with the robot, so this estimate lags in turns). The estimate
fed to the NMPC model is the mean of Delta_{K+1} over the window (its persistent part).

Sigma lives in state space, Delta in velocity space: G = blockdiag(s * pinv(B_ii)) maps the
first to the second, so ``G_i B_ii = s I``. ``gain_units = "step"``: s = 1, the gains are
dimensionless; ``"second"``: s = dt, the gains are per second (the reading under which
Table 1's lambda_d = 3 is stable at dt = 0.1 s).

The error e_K (eq. 31, ``error``): ``"prediction"`` (default) takes sigma_d as the sigma the
model predicts with the current estimate, sigma_d = sigma_0 - B Delta_K, so
e_K = sigma_d - sigma_K = B (Delta_true - Delta_K): the plan cancels and e is the window's
prediction residual. Then (eq. 32, with our sign)

    Delta_{K+1} = (lambda_f I - G L B) Delta_K + G L B Delta_true,
    L = lambda_p R_LL + lambda_d (I - R_LL),

and the iteration converges iff rho(lambda_f I - G L B) < 1 (eq. 33). Since (I - R_LL) B is
block diagonal (B_ii) and R_LL B strictly block lower triangular, the eigenvalues are all
lambda_f - s lambda_d. The fixed point for a constant bias is
(I (1 - lambda_f) + G L B)^-1 G L B Delta_true: forgetting (lambda_f < 1) makes it fall short of
the bias; `bias_capture` reports the fraction (mean over the window). ``"tracking"`` is the
paper's literal sigma_d = 0, e = x - z (integral action on the tracking error; it converges
only through the closed loop and eq. 33 then describes nothing).

Table 1's gains (lambda_f 0.9, lambda_p 0.1, lambda_d 3): eq. 33 taken literally (B of eq. 28
with identity blocks, so (I - R_LL) B = I, and I in place of lambda_f I) gives
rho = 1 + lambda_d = 4, and with lambda_f I, 3.9: the literal law diverges. In our convention
with ``gain_units = "step"`` rho = |0.9 - 3| = 2.1 (diverges); with ``"second"`` at dt = 0.1 s
rho = |0.9 - 0.3| = 0.6, but the fixed point keeps only about 0.8 of a constant bias
(`bias_capture` 0.78 for k = 10, 0.80 for k = 20: more than 20% short, or just at it).
The defaults (lambda_f = 1, lambda_p = 0.002, lambda_d = 0.15, "step", k = 10) converge to the
bias itself: rho = 1 - lambda_d = 0.85, bias_capture 1. Noise sets the gains: under
disturbance 2 the per-step velocity noise (std 0.17) is larger than the bias (0.1), so no
estimator is within 20% of the bias at every step after 20 samples (its std would be at least
0.17 / sqrt(20) = 0.04); the estimate averages over tens of steps (std about 0.03 per step).
The learner is linear and the NMPC cost acts on u + w_hat, so with the same noise draws the
d2 run's estimate is the d1 run's plus a response to the bias alone: that response is
seed-independent and 92% of the bias after two windows (tests/test_ilc.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjnav.config import LearningConfig
from mjnav.control.kernels import window_terms
from mjnav.types import wrap_angle

N2 = 3  # state dimension [x, y, theta]


def shift_matrix(k: int, n: int = N2) -> np.ndarray:
    """R_LL: the (k n x k n) lower triangular block Toeplitz matrix of [0, I, 0, ..., 0]."""
    return np.kron(np.eye(k, k, -1), np.eye(n))


def body_jacobian(theta: float, dt: float) -> np.ndarray:
    """dt A(theta) of eq. 52: d x_next / d [v, omega] (3 x 2)."""
    return dt * np.array([[np.cos(theta), 0.0], [np.sin(theta), 0.0], [0.0, 1.0]])


def lifted_b(headings: np.ndarray, dt: float, space: str) -> np.ndarray:
    """B of eq. 28 for a window whose transitions start at ``headings`` (k,): (3k x m k),
    block (i, j) the step's B_j (`body_jacobian`, or dt I in state space) for i >= j."""
    th = np.asarray(headings, dtype=float)
    k = len(th)
    m = 2 if space == "velocity" else N2
    blocks = np.zeros((k, N2, m))
    if space == "velocity":
        blocks[:, 0, 0], blocks[:, 1, 0], blocks[:, 2, 1] = dt * np.cos(th), dt * np.sin(th), dt
    else:
        blocks[:] = dt * np.eye(N2)
    lower = np.tril(np.ones((k, k)))  # row block i, column block j: i >= j
    return np.einsum("ij,jab->iajb", lower, blocks).reshape(N2 * k, m * k)


def projection(b: np.ndarray, k: int, m: int, scale: float, dt: float) -> np.ndarray:
    """G = blockdiag(scale * pinv(B_ii)): state-space errors -> the estimate's space.

    Every diagonal block has orthogonal columns of length dt (B_ii' B_ii = dt^2 I), so
    pinv(B_ii) = B_ii' / dt^2.
    """
    diag = np.einsum("iaib->iba", b[: N2 * k, : m * k].reshape(k, N2, k, m))  # (k, m, 3)
    out = np.zeros((k, m, k, N2))
    at = np.arange(k)
    out[at, :, at, :] = (scale / dt**2) * diag
    return out.reshape(m * k, N2 * k)


def learning_operator(k: int, lambda_p: float, lambda_d: float) -> np.ndarray:
    """L = lambda_p R_LL + lambda_d (I - R_LL) of eq. 30 (3k x 3k)."""
    r = shift_matrix(k)
    return lambda_p * r + lambda_d * (np.eye(N2 * k) - r)


def ilc_update(
    delta: np.ndarray, e: np.ndarray, g: np.ndarray, lambda_f: float, lam: np.ndarray
) -> np.ndarray:
    """Eq. 30: Delta_{K+1} = lambda_f Delta_K + G L e_K (``lam`` = L, ``g`` = G)."""
    return lambda_f * delta + g @ (lam @ e)


def iteration_matrix(b: np.ndarray, g: np.ndarray, lam: np.ndarray, lambda_f: float) -> np.ndarray:
    """The closed-loop iteration matrix of eqs. 32-33 (our sign): lambda_f I - G L B."""
    return lambda_f * np.eye(b.shape[1]) - g @ lam @ b


def spectral_radius(a: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(a))))


class IterativeLearner:
    """The moving-window learner; `observe` once per control step, `estimate` for the model."""

    def __init__(self, cfg: LearningConfig, dt: float) -> None:
        self.cfg, self.dt = cfg, dt
        self.k = cfg.window
        self.m = 2 if cfg.space == "velocity" else N2
        self.scale = 1.0 if cfg.gain_units == "step" else dt
        self.lam = learning_operator(self.k, cfg.lambda_p, cfg.lambda_d)
        # eq. 33 on a straight window (its eigenvalues do not depend on the headings)
        b0 = lifted_b(np.zeros(self.k), dt, cfg.space)
        g0 = projection(b0, self.k, self.m, self.scale, dt)
        m_iter = iteration_matrix(b0, g0, self.lam, cfg.lambda_f)
        self.rho = spectral_radius(m_iter)
        glb = g0 @ self.lam @ b0
        bias = np.tile(np.ones(self.m), self.k)
        fixed = np.linalg.solve((1.0 - cfg.lambda_f) * np.eye(len(bias)) + glb, glb @ bias)
        self.bias_capture = float(np.mean(fixed))
        self.delta = np.zeros(self.m * self.k)  # Delta_K, position-major
        self.updates = 0
        self._filled = 0  # window positions updated so far
        self._estimate: np.ndarray | None = None  # `estimate` of this Delta (None: not yet)
        # the window, oldest first: n transitions, n + 1 poses (rows [:n + 1], [:n], [:n])
        self._n = 0
        self._pose_buf = np.zeros((self.k + 1, N2))
        self._input_buf = np.zeros((self.k, 2))
        self._ref_buf = np.zeros((self.k, N2))
        self._terms: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # window_terms'

    @property
    def _poses(self) -> np.ndarray:
        """The window's poses (n + 1, 3), oldest first (none before the first transition)."""
        return self._pose_buf[: self._n + 1] if self._n else self._pose_buf[:0]

    @property
    def _inputs(self) -> np.ndarray:
        """The window's applied commands (n, 2), oldest first."""
        return self._input_buf[: self._n]

    @property
    def _refs(self) -> np.ndarray:
        """The window's references at the new poses (n, 3), oldest first."""
        return self._ref_buf[: self._n]

    # ------------------------------------------------------------------ data
    def interrupt(self) -> None:
        """The window must be contiguous: drop it (a brake or a gap in time); keep Delta."""
        self._n = 0

    def observe(
        self,
        pose_prev: np.ndarray,
        u_applied: np.ndarray,
        pose: np.ndarray,
        z_now: np.ndarray,
    ) -> list[dict[str, Any]]:
        """Add the transition ``pose_prev --u_applied--> pose`` of one period ``dt``
        (reference ``z_now`` at the new pose) and run one iteration of eq. 30 on the window
        (from the first transition with ``grow``, else once it holds k). Returns the events
        to log."""
        self._push(pose_prev, u_applied, pose, z_now)
        if self._n < self.k and not self.cfg.grow:
            return []
        return self._iterate()

    def _push(
        self, pose_prev: np.ndarray, u_applied: np.ndarray, pose: np.ndarray, z_now: np.ndarray
    ) -> None:
        """The transition into the window (the oldest leaves a full one)."""
        n, poses, inputs, refs = self._n, self._pose_buf, self._input_buf, self._ref_buf
        if n == 0:
            poses[0] = pose_prev
        if n == self.k:
            poses[:-1] = poses[1:]
            inputs[:-1] = inputs[1:]
            refs[:-1] = refs[1:]
            n -= 1
        poses[n + 1], inputs[n], refs[n] = pose, u_applied, z_now
        self._n = n + 1

    def window_error(self) -> tuple[np.ndarray, np.ndarray]:
        """(e_K (3n,), B (3n x m n)) of the current window of n <= k transitions (eq. 31)."""
        poses = np.array(self._poses)
        headings = poses[:-1, 2]
        b = lifted_b(headings, self.dt, self.cfg.space)
        if self.cfg.error == "tracking":  # sigma_d = 0: e = x - z
            refs = np.array(self._refs)
            e = poses[1:] - refs
            e[:, 2] = wrap_angle(e[:, 2])
            return e.ravel(), b
        # "prediction": e = (sigma_0 - B Delta_K) - sigma_K = measured - modelled displacement
        steps = np.diff(poses, axis=0)
        steps[:, 2] = wrap_angle(steps[:, 2])
        moved = np.cumsum(steps, axis=0)
        inputs = np.array(self._inputs)
        dt = self.dt  # body_jacobian(theta, dt) @ u at every step, rounded as that product
        nominal = np.column_stack(
            [(dt * np.cos(headings)) * inputs[:, 0], (dt * np.sin(headings)) * inputs[:, 0],
             dt * inputs[:, 1]]
        )  # fmt: skip
        e = moved - np.cumsum(nominal, axis=0) - (b @ self.delta[: b.shape[1]]).reshape(-1, N2)
        return e.ravel(), b

    def window_terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(e_K, B, G) of the current window: `window_error` and `projection`, the elementwise
        part compiled (`mjnav.control.kernels.window_terms`, "prediction" error; the same
        arithmetic, the tests hold it to them), the product with Delta_K NumPy's. B and G
        are the learner's buffers for this window length: valid until the next call."""
        n = self._n
        if self.cfg.error != "prediction":
            e, b = self.window_error()
            return e, b, projection(b, n, self.m, self.scale, self.dt)
        mn = self.m * n
        bufs = self._terms.get(n)
        if bufs is None:  # (the kernel writes every entry; one set per window length)
            bufs = self._terms[n] = (np.empty((N2 * n, mn)), np.empty((mn, N2 * n)),
                                     np.empty((n, N2)))  # fmt: skip
        b, g, known = bufs
        velocity, coef = self.cfg.space == "velocity", self.scale / self.dt**2
        window_terms(self._poses, self._inputs, n, self.dt, velocity, coef, b, g, known)
        e = known - (b @ self.delta[:mn]).reshape(-1, N2)
        return e.ravel(), b, g

    def _iterate(self) -> list[dict[str, Any]]:
        e, _, g = self.window_terms()
        n = self._n
        lam = self.lam if n == self.k else self.lam[: N2 * n, : N2 * n]  # leading positions
        head = self.delta[: self.m * n]
        self.delta[: self.m * n] = ilc_update(head, e, g, self.cfg.lambda_f, lam)  # eq. 30
        self._filled = max(self._filled, n)
        self._estimate = None
        self.updates += 1
        est = self.estimate
        vals = est.tolist()
        if not all(map(math.isfinite, vals)) or max(map(abs, vals)) > self.cfg.estimate_limit:
            self.delta = np.zeros_like(self.delta)
            self._filled = 0
            self._estimate = None
            return [
                {
                    "event": "ilc_reset",
                    "estimate": [float(x) if np.isfinite(x) else None for x in est],
                    "limit": self.cfg.estimate_limit,
                    "rho": self.rho,
                }
            ]
        return []

    # ------------------------------------------------------------------ outputs
    @property
    def estimate(self) -> np.ndarray:
        """The persistent disturbance: mean of Delta_{K+1} over the window (m,); computed once
        per update of Delta (by `_iterate`, the only writer of ``delta``), a fresh copy each
        read."""
        if self._estimate is None:
            if self._filled == 0:
                self._estimate = np.zeros(self.m)
            else:
                # NumPy's mean over the window's positions: its sum (add.reduce, row by row)
                # over their count, without `mean`'s Python wrapper
                rows = self.delta.reshape(self.k, self.m)[: self._filled]
                self._estimate = np.add.reduce(rows, axis=0) / self._filled
        return self._estimate.copy()

    def model_disturbance(self) -> np.ndarray:
        """[w_v, w_omega, w_x, w_y, w_theta] for the NMPC model (the unused space is zero)."""
        out = np.zeros(5)
        if self.m == 2:
            out[:2] = self.estimate
        else:
            out[2:] = self.estimate
        return out

    def info(self) -> dict[str, Any]:
        return {
            "ilc_rho": self.rho,
            "ilc_bias_capture": self.bias_capture,
            "ilc_updates": self.updates,
        }
