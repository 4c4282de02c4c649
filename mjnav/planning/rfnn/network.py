"""The recurrent fuzzy neural network of eqs. 6-11, batched over several weight sets.

Layers, for inputs ``s' = y = [d_g, theta_g, d_o, theta_o]`` (n3 = 4) and outputs
``s'' = [v, omega]`` (n1 = 2):

    eq. 6   s1[i, j] = exp(-(s'_i - c[j, i])^2 / sigma_i^2)        two memberships per input
    eq. 7   s2[r]    = prod_i s1[i, rule[r, i]]                     2^4 = 16 rules
    eq. 8   s3[r]    = (1 - gamma) s2[r] + gamma s3_prev[r]         recurrent layer
    eq. 9   w[r, o]  = a[r, o] * sum_i s'_i                         TSK, a^1 = ... = a^n3 = a
    eq. 10  s4[o]    = sum_r w[r, o] s3[r]
    eq. 11  s''[o]   = s4[o] / (1 + eta_o |s4[o]|)

Table 1's ``c`` is read by columns [d_g, d_o, theta_g, theta_o] (``column_order =
"dg_do_thg_tho"``, the method notes' reading) or in eq. 53's order (``"eq53"``). Distance
inputs beyond the span of their centres are saturated to it: a far target or an empty
neighbourhood would otherwise make every rule fire ~0 and the output vanish.

The literal eq. 9 sum (``consequent = "sum"``) vanishes where the signed bearings cancel the
distances (e.g. d_g 0.66 m, d_o 2.15 m, theta_o -2.82 rad: the sum is 0); there the output and
its gradient vanish together and the EKF stalls, a plan stopping short of its target. The
default ``"sum_abs"`` (ours) sums the inputs' magnitudes, which vanishes only when every input
does; ``"constant"`` is the zero-order TSK rule (w = a).

Eq. 7's firing strengths are normalised to sum to one (``firing = "normalised"``, ours; the
weighted average of Takagi-Sugeno-Kang systems). With Table 1's memberships for d_o (centres 0
and 5 m, sigma 1 m) the product of eq. 7 is nearly zero for every rule between the centres
(both memberships are exp(-6.25) = 0.002 at 2.5 m): the output vanishes with its gradient,
the EKF can hardly move it, and a plan that passes an obstacle 2-3 m away slowed to 0.25 m/s
of its 0.6 (measured: `tests/test_rfnn.py::test_speed_does_not_stall_between_the_centres`).
Normalised, the rules that fire most take the output whatever their absolute strength.
``firing = "product"`` is eq. 7 as printed.

Everything is batched over a leading axis ``S`` (one row per random initial weight set of
eq. 42), so several rollouts cost about as much as one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjnav.config import RFNNConfig

N_IN, N_OUT, N_RULES = 4, 2, 16
N_W = N_RULES * N_OUT  # 32 weights (eq. 9's a)
FIRING_FLOOR = 1e-300  # the normalised firing's denominator never reaches 0
# rule r takes membership rule[r, i] (0 = first centre, 1 = second) of input i
RULES = np.array([[(r >> (N_IN - 1 - i)) & 1 for i in range(N_IN)] for r in range(N_RULES)])
# eq. 53 input index of each column of Table 1 under the two readings
_COLUMNS = {"dg_do_thg_tho": (0, 2, 1, 3), "eq53": (0, 1, 2, 3)}


@dataclass(frozen=True)
class Layers:
    """One forward pass (batched): every layer's output, for the Jacobian."""

    inputs: np.ndarray  # (S, 4) saturated s'
    s1: np.ndarray  # (S, 4, 2) memberships
    s2: np.ndarray  # (S, 16) rule firing
    s3: np.ndarray  # (S, 16) recurrent layer
    total: np.ndarray  # (S,) sum of the inputs (eq. 9)
    s4: np.ndarray  # (S, 2)
    out: np.ndarray  # (S, 2) bounded output s'' (eq. 11)


class RFNN:
    """Fixed structure (c, sigma, gamma, eta); the weights ``a`` (S, 16, 2) are passed in."""

    def __init__(self, cfg: RFNNConfig) -> None:
        cols = _COLUMNS[cfg.column_order]
        self.centers = np.zeros((2, N_IN))  # [membership, input in eq. 53 order]
        self.sigma = np.zeros(N_IN)
        for col, inp in enumerate(cols):
            self.centers[:, inp] = [cfg.centers[0][col], cfg.centers[1][col]]
            self.sigma[inp] = cfg.sigma[col]
        self.gamma = float(cfg.gamma)
        self.consequent = cfg.consequent
        self.normalised = cfg.firing == "normalised"
        self.eta = np.asarray(cfg.eta, dtype=float)
        # distances (inputs 0 and 2) saturate to the span of their centres
        self.lo = np.array([self.centers[:, 0].min(), -np.inf, self.centers[:, 2].min(), -np.inf])
        self.hi = np.array([self.centers[:, 0].max(), np.inf, self.centers[:, 2].max(), np.inf])

    def _total(self, x: np.ndarray) -> np.ndarray:
        if self.consequent == "sum":
            return x.sum(axis=1)
        if self.consequent == "sum_abs":
            return np.abs(x).sum(axis=1)
        return np.ones(x.shape[0])

    def forward(self, y: np.ndarray, a: np.ndarray, s3_prev: np.ndarray) -> Layers:
        """``y`` (S, 4), ``a`` (S, 16, 2), ``s3_prev`` (S, 16) -> all layers."""
        x = np.clip(y, self.lo, self.hi)
        s1 = np.exp(-((x[:, :, None] - self.centers.T[None]) ** 2) / self.sigma[None, :, None] ** 2)
        picked = s1[:, np.arange(N_IN)[None, :], RULES]  # (S, 16, 4)
        s2 = picked.prod(axis=2)
        if self.normalised:  # ours: the weighted average of TSK (see the module doc)
            s2 = s2 / np.maximum(s2.sum(axis=1, keepdims=True), FIRING_FLOOR)
        s3 = (1.0 - self.gamma) * s2 + self.gamma * s3_prev
        total = self._total(x)
        s4 = total[:, None] * np.einsum("sr,sro->so", s3, a)
        out = s4 / (1.0 + self.eta * np.abs(s4))
        return Layers(x, s1, s2, s3, total, s4, out)

    def output_jacobian(self, layers: Layers) -> np.ndarray:
        """d s'' / d a, shape (S, 2, 32) with ``a`` flattened row-major (rule, output).

        Output o depends on column o of ``a`` only: d s''_o / d a[r, o] =
        total * s3[r] / (1 + eta_o |s4_o|)^2 (eqs. 9-11).
        """
        S = layers.s3.shape[0]
        gain = layers.total[:, None] / (1.0 + self.eta * np.abs(layers.s4)) ** 2  # (S, 2)
        jac = np.zeros((S, N_OUT, N_RULES, N_OUT))
        for o in range(N_OUT):
            jac[:, o, :, o] = gain[:, o, None] * layers.s3
        return jac.reshape(S, N_OUT, N_RULES * N_OUT)
