"""The RFNN rollout compiled with numba: the same arithmetic as `planner.RFNNPlanner.rollout`
(the NumPy reference), one start at a time, in scalar loops.

The NumPy reference is batched over the starts and spends its time in the overhead of many
small array operations (about 1 ms per rollout step); this kernel does the same work in tens
of microseconds. `tests/test_rfnn.py` checks that both give the same rollouts. Only plain
loops are used (no np.linalg, no BLAS), so numba needs nothing beyond itself.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

PI = math.pi
TWO_PI = 2.0 * math.pi
N_RULES, N_OUT, N_W, N_IN = 16, 2, 32, 4


@njit(cache=True, fastmath=False)
def _wrap(a):
    return PI - ((PI - a) % TWO_PI)


@njit(cache=True)
def _surface(
    px, py, j, tau, geo_c, geo_v, geo_box, geo_r, geo_h, geo_cos, geo_sin, horizon, lead, swept
):
    """(d, nx, ny, ax, ay, anchored) of obstacle j seen from (px, py) (see geometry.py)."""
    s = min(max(tau, 0.0), horizon)
    cx = geo_c[j, 0] + s * geo_v[j, 0]
    cy = geo_c[j, 1] + s * geo_v[j, 1]
    anchored = True
    if swept and not geo_box[j]:
        span = min(max(tau, 0.0) + lead, horizon)
        segx, segy = geo_v[j, 0] * span, geo_v[j, 1] * span
        L2 = segx * segx + segy * segy
        if L2 > 1e-12:
            t = ((px - geo_c[j, 0]) * segx + (py - geo_c[j, 1]) * segy) / max(L2, 1e-12)
            t = min(max(t, 0.0), 1.0)
            cx, cy = geo_c[j, 0] + t * segx, geo_c[j, 1] + t * segy
            anchored = not (0.0 < t < 1.0)
    dx, dy = px - cx, py - cy
    if not geo_box[j]:
        dist = math.hypot(dx, dy)
        sd = max(dist, 1e-12)
        return dist - geo_r[j], dx / sd, dy / sd, cx, cy, anchored
    c, sn = geo_cos[j], geo_sin[j]
    lx, ly = c * dx + sn * dy, -sn * dx + c * dy
    qx, qy = abs(lx) - geo_h[j, 0], abs(ly) - geo_h[j, 1]
    ox, oy = max(qx, 0.0), max(qy, 0.0)
    out = math.hypot(ox, oy)
    d = out + min(max(qx, qy), 0.0)
    sx = 1.0 if lx >= 0 else -1.0
    sy = 1.0 if ly >= 0 else -1.0
    if out <= 1e-12:
        if qx >= qy:
            nlx, nly = sx, 0.0
        else:
            nlx, nly = 0.0, sy
    else:
        so = max(out, 1e-12)
        nlx, nly = sx * ox / so, sy * oy / so
    nx, ny = c * nlx - sn * nly, sn * nlx + c * nly
    axl, ayl = sx * geo_h[j, 0], sy * geo_h[j, 1]
    ax, ay = cx + c * axl - sn * ayl, cy + sn * axl + c * ayl
    return d, nx, ny, ax, ay, (ox > 0) and (oy > 0)


@njit(cache=True)
def _surf(px, py, j, tau, G, swept=True):
    geo_c, geo_v, geo_box, geo_r, geo_h, geo_cos, geo_sin, horizon, lead, sweep = G
    return _surface(
        px,
        py,
        j,
        tau,
        geo_c,
        geo_v,
        geo_box,
        geo_r,
        geo_h,
        geo_cos,
        geo_sin,
        horizon,
        lead,
        swept and sweep,
    )


@njit(cache=True)
def _nearest(px, py, tau, G, swept=True):
    best, bj = np.inf, -1
    for j in range(G[0].shape[0]):
        d = _surf(px, py, j, tau, G, swept)[0]
        if d < best:
            best, bj = d, j
    return bj


@njit(cache=True)
def _first_blocking(px, py, gx, gy, reach, R, tau, exclude, G):
    n = G[0].shape[0]
    if n == 0:
        return -1
    ux, uy = gx - px, gy - py
    L = max(math.hypot(ux, uy), 1e-9)
    ux, uy = ux / L, uy / L
    length = min(reach, L)
    samples = 16
    for k in range(1, samples):
        f = k / (samples - 1)
        qx, qy = px + f * length * ux, py + f * length * uy
        best, bj = np.inf, -1
        for j in range(n):
            if j == exclude:
                continue
            d = _surf(qx, qy, j, tau, G)[0]
            if d < R and d < best:
                best, bj = d, j
        if bj >= 0:
            return bj
    return -1


@njit(cache=True)
def _measure(z, tx, ty, tau, max_range, G):
    px, py, th = z[0], z[1], z[2]
    gx, gy = tx - px, ty - py
    y = np.empty(4)
    y[0] = math.hypot(gx, gy)
    y[1] = _wrap(math.atan2(gy, gx) - th)
    j = _nearest(px, py, tau, G, False)
    if j < 0:
        y[2], y[3] = max_range, 0.0
        return y
    d, nx, ny, _, _, _ = _surf(px, py, j, tau, G, False)
    if not d <= max_range:
        y[2], y[3] = max_range, 0.0
    else:
        y[2] = max(d, 0.0)
        y[3] = _wrap(math.atan2(-ny, -nx) - th)
    return y


@njit(cache=True)
def _clearance(px, py, tau, bounds, G):
    wall = min(px - bounds[0], bounds[1] - px, py - bounds[2], bounds[3] - py)
    for j in range(G[0].shape[0]):
        d = _surf(px, py, j, tau, G)[0]
        if d < wall:
            wall = d
    return wall


@njit(cache=True)
def _forward(y, a, s3_prev, centers, sigma, lo, hi, gamma, eta, consequent, rules, s3, out, gain):
    """eqs. 6-11 for one start; fills s3 (16), out (2) and gain (2) = total / (1+eta|s4|)^2."""
    x = np.empty(4)
    total = 0.0
    for i in range(N_IN):
        x[i] = min(max(y[i], lo[i]), hi[i])
        if consequent == 0:
            total += x[i]
        elif consequent == 1:
            total += abs(x[i])
    if consequent == 2:
        total = 1.0
    mem = np.empty((N_IN, 2))
    for i in range(N_IN):
        for m in range(2):
            mem[i, m] = math.exp(-((x[i] - centers[m, i]) ** 2) / sigma[i] ** 2)
    s4 = np.zeros(2)
    for r in range(N_RULES):
        s2 = 1.0
        for i in range(N_IN):
            s2 *= mem[i, rules[r, i]]
        s3[r] = (1.0 - gamma) * s2 + gamma * s3_prev[r]
        for o in range(N_OUT):
            s4[o] += a[r * N_OUT + o] * s3[r]
    for o in range(N_OUT):
        s4[o] *= total
        out[o] = s4[o] / (1.0 + eta[o] * abs(s4[o]))
        gain[o] = total / (1.0 + eta[o] * abs(s4[o])) ** 2


@njit(cache=True)
def _solve3(H, b, m):
    """Solve the SPD system H x = b (m x m, m <= 3) by Cholesky; b may have several columns."""
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = H[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(max(s, 1e-300))
            else:
                L[i, j] = s / L[j, j]
    x = b.copy()
    for c in range(b.shape[1]):
        for i in range(m):
            s = x[i, c]
            for k in range(i):
                s -= L[i, k] * x[k, c]
            x[i, c] = s / L[i, i]
        for i in range(m - 1, -1, -1):
            s = x[i, c]
            for k in range(i + 1, m):
                s -= L[k, i] * x[k, c]
            x[i, c] = s / L[i, i]
    return x


@njit(cache=True)
def _ekf(a, P, Gm, Jv, e, mask, q):
    """eqs. 12-15 and 41 through the command space (as ekf.ekf_update_factored)."""
    M = 3
    Jm = np.zeros((M, 2))
    em = np.zeros(M)
    m = 0
    for i in range(M):
        if mask[i]:
            m += 1
            em[i] = e[i]
            Jm[i, 0], Jm[i, 1] = Jv[i, 0], Jv[i, 1]
    m = max(m, 1)
    PG = np.zeros((N_W, 2))
    for i in range(N_W):
        for c in range(2):
            s = 0.0
            for k in range(N_W):
                s += P[i, k] * Gm[c, k]
            PG[i, c] = s
    A = np.zeros((2, 2))
    for c in range(2):
        for d in range(2):
            s = 0.0
            for k in range(N_W):
                s += Gm[c, k] * PG[k, d]
            A[c, d] = s
    OPO = np.zeros((M, M))
    for i in range(M):
        for j in range(M):
            s = 0.0
            for c in range(2):
                for d in range(2):
                    s += Jm[i, c] * A[c, d] * Jm[j, d]
            OPO[i, j] = s
    trace = OPO[0, 0] + OPO[1, 1] + OPO[2, 2]
    r = 0.5 * ((em[0] ** 2 + em[1] ** 2 + em[2] ** 2) / (64.0 * m) + 3.0 * trace / m)
    H = OPO.copy()
    for i in range(M):
        H[i, i] += max(r, 1e-12) if mask[i] else 1.0
    rhs = np.zeros((M, 3))
    for i in range(M):
        rhs[i, 0] = em[i]
        rhs[i, 1] = Jm[i, 0]
        rhs[i, 2] = Jm[i, 1]
    sol = _solve3(H, rhs, M)
    w = np.zeros(2)  # Jv^T H^-1 e
    Mid = np.zeros((2, 2))  # Jv^T H^-1 Jv
    for c in range(2):
        for i in range(M):
            w[c] += Jm[i, c] * sol[i, 0]
            Mid[c, 0] += Jm[i, c] * sol[i, 1]
            Mid[c, 1] += Jm[i, c] * sol[i, 2]
    for i in range(N_W):
        a[i] -= PG[i, 0] * w[0] + PG[i, 1] * w[1]
    T = np.zeros((N_W, 2))  # PG Mid
    for i in range(N_W):
        for d in range(2):
            T[i, d] = PG[i, 0] * Mid[0, d] + PG[i, 1] * Mid[1, d]
    for i in range(N_W):
        for j in range(i, N_W):
            v = P[i, j] - (T[i, 0] * PG[j, 0] + T[i, 1] * PG[j, 1])
            v2 = P[j, i] - (T[j, 0] * PG[i, 0] + T[j, 1] * PG[i, 1])
            avg = 0.5 * (v + v2)
            P[i, j] = avg
            P[j, i] = avg
    for i in range(N_W):
        P[i, i] += q


@njit(cache=True)
def rollout_one(
    pose,
    target,
    a0,
    coins,
    explore,
    G,
    bounds,
    params,
    centers,
    sigma,
    lo,
    hi,
    eta,
    rules,
    consequent,
    max_steps,
):
    """One start's rollout. Returns (states (K+1,3), commands (K,2), ys (K+1,4),
    weights (K+1,32), n_steps, reached, collided)."""
    (
        dt,
        speed,
        W,
        R,
        radius,
        threat_d,
        term_r,
        max_range,
        gamma,
        p0,
        q,
        v_max,
        w_max,
        scale_v,
        scale_w,
        updates,
    ) = params
    tx, ty = target[0], target[1]
    states = np.zeros((max_steps + 1, 3))
    commands = np.zeros((max_steps, 2))
    ys = np.zeros((max_steps + 1, 4))
    weights = np.zeros((max_steps + 1, N_W))
    a = a0.copy()
    P = np.zeros((N_W, N_W))
    for i in range(N_W):
        P[i, i] = p0
    z = pose.copy()
    y = _measure(z, tx, ty, 0.0, max_range, G)
    s3 = np.zeros(N_RULES)
    out = np.zeros(2)
    gain = np.zeros(2)
    zero16 = np.zeros(N_RULES)
    _forward(y, a, zero16, centers, sigma, lo, hi, 0.0, eta, consequent, rules, s3, out, gain)
    states[0], ys[0], weights[0] = z, y, a
    side, side_of = 0.0, -1
    tau = 0.0
    k = 0
    reached, collided = False, False
    desired = np.zeros(3)
    s3_new = np.zeros(N_RULES)
    Gm = np.zeros((2, N_W))
    Jv = np.zeros((3, 2))
    o = np.zeros(3)
    mask = np.zeros(3, dtype=np.bool_)
    reach = threat_d + radius + R
    while k < max_steps:
        if y[0] <= term_r:
            reached = True
            break
        # ---- context: threat test, side, desired observations
        px, py, th = z[0], z[1], z[2]
        dg, thg, do = y[0], y[1], y[2]
        V = min(speed, 0.5 * W * dg)
        avoid = _first_blocking(px, py, tx, ty, min(dg, reach + R), R, tau, -1, G)
        tha, da = 0.0, np.inf
        if avoid >= 0:
            d, nx, ny, _, _, _ = _surf(px, py, avoid, tau, G)
            if d - radius < threat_d:
                tha = _wrap(math.atan2(-ny, -nx) - th)
                da = d
            else:
                avoid = -1
        if avoid >= 0 and side_of != avoid:
            if explore:
                side = -1.0 if coins[k] < 0.5 else 1.0
            else:
                side = -1.0 if _wrap(thg - tha) > 0 else 1.0
        side_of = avoid
        if avoid < 0:
            side = 0.0
        t_star = side * math.asin(min(max(R / max(da, 1e-9), 0.0), 1.0))
        for _ in range(3):
            if avoid < 0:
                break
            hd = th + tha - t_star
            ax_, ay_ = px + reach * math.cos(hd), py + reach * math.sin(hd)
            other = _first_blocking(px, py, ax_, ay_, reach, R, tau, avoid, G)
            if other < 0:
                break
            d, nx, ny, _, _, _ = _surf(px, py, other, tau, G)
            tha = _wrap(math.atan2(-ny, -nx) - th)
            da = d
            avoid = other
            t_star = side * math.asin(min(max(R / max(da, 1e-9), 0.0), 1.0))
        err = _wrap(tha - t_star) if avoid >= 0 else thg
        desired[0] = min(V * dt, dg) * max(math.cos(err), 0.0)
        if avoid >= 0:
            desired[1] = tha + min(max(_wrap(t_star - tha), -W * dt), W * dt)
        else:
            desired[1] = thg - min(max(thg, -W * dt), W * dt)
        desired[2] = min(R, do + speed * dt)
        tau1 = tau + dt
        c0, s0 = math.cos(th), math.sin(th)
        # ---- EKF training of the weights (updates per step)
        for _ in range(updates):
            _forward(
                y, a, s3, centers, sigma, lo, hi, gamma, eta, consequent, rules, s3_new, out, gain
            )
            v0, w0 = scale_v * out[0], scale_w * out[1]
            x1 = px + dt * v0 * c0
            y1 = py + dt * v0 * s0
            t1 = _wrap(th + dt * w0)
            # observation rows and d o / d z1
            o[0] = (x1 - px) * c0 + (y1 - py) * s0
            j0 = (c0, s0, 0.0)
            if avoid >= 0:
                d, nx, ny, ax_, ay_, anch = _surf(x1, y1, avoid, tau1, G)
                o[1] = math.atan2(-ny, -nx) - t1
                if anch:
                    ddx, ddy = ax_ - x1, ay_ - y1
                    r2 = max(ddx * ddx + ddy * ddy, 1e-12)
                    j1 = (ddy / r2, -ddx / r2, -1.0)
                else:
                    j1 = (0.0, 0.0, -1.0)
            else:
                gx, gy = tx - x1, ty - y1
                o[1] = math.atan2(gy, gx) - t1
                r2 = max(gx * gx + gy * gy, 1e-12)
                j1 = (gy / r2, -gx / r2, -1.0)
            o[1] = desired[1] + _wrap(o[1] - desired[1])
            jn = _nearest(x1, y1, tau1, G)
            if jn >= 0:
                d, nx, ny, _, _, _ = _surf(x1, y1, jn, tau1, G)
                o[2] = d
                mask[2] = d < R
            else:
                nx, ny = 1.0, 0.0
                o[2] = np.inf
                mask[2] = False
            mask[0], mask[1] = True, True
            j2 = (nx, ny, 0.0)
            # Jv = (d o / d z1) B, B = d z1 / d v
            for i, jr in enumerate((j0, j1, j2)):
                Jv[i, 0] = dt * (jr[0] * c0 + jr[1] * s0)
                Jv[i, 1] = dt * jr[2]
            for r_ in range(N_RULES):
                Gm[0, r_ * N_OUT] = scale_v * gain[0] * s3_new[r_]
                Gm[0, r_ * N_OUT + 1] = 0.0
                Gm[1, r_ * N_OUT] = 0.0
                Gm[1, r_ * N_OUT + 1] = scale_w * gain[1] * s3_new[r_]
            e = np.empty(3)
            for i in range(3):
                e[i] = (o[i] - desired[i]) if mask[i] else 0.0
            _ekf(a, P, Gm, Jv, e, mask, q)
        # ---- take the step with the trained network
        _forward(y, a, s3, centers, sigma, lo, hi, gamma, eta, consequent, rules, s3_new, out, gain)
        v = min(max(scale_v * out[0], 0.0), v_max)
        w = min(max(scale_w * out[1], -w_max), w_max)
        z = np.array([px + dt * v * c0, py + dt * v * s0, _wrap(th + dt * w)])
        s3[:] = s3_new
        tau = tau1
        commands[k, 0], commands[k, 1] = v, w
        k += 1
        y = _measure(z, tx, ty, tau, max_range, G)
        states[k], ys[k], weights[k] = z, y, a
        if _clearance(z[0], z[1], tau, bounds, G) < radius:
            collided = True
            break
    if not collided and y[0] <= term_r:
        reached = True
    return states[: k + 1], commands[:k], ys[: k + 1], weights[: k + 1], k, reached, collided


@njit(cache=True, parallel=True)
def rollout_all(
    pose,
    target,
    a0,
    coins,
    n_explore_from,
    G,
    bounds,
    params,
    centers,
    sigma,
    lo,
    hi,
    eta,
    rules,
    consequent,
    max_steps,
):
    """Every start's rollout, the starts spread over the cores (``prange``); no start is cut
    short, so this is exactly the batched NumPy reference. Arrays are padded to max_steps:
    (S, K+1, 3) states, (S, K, 2) commands, (S, K+1, 4) ys, (S, K+1, 32) weights, then
    steps (S,), reached (S,), collided (S,)."""
    S = a0.shape[0]
    states = np.zeros((S, max_steps + 1, 3))
    commands = np.zeros((S, max_steps, 2))
    ys = np.zeros((S, max_steps + 1, 4))
    weights = np.zeros((S, max_steps + 1, N_W))
    steps = np.zeros(S, dtype=np.int64)
    reached = np.zeros(S, dtype=np.bool_)
    collided = np.zeros(S, dtype=np.bool_)
    for s in prange(S):
        st, cm, yy, ww, k, rr, cc = rollout_one(
            pose,
            target,
            a0[s],
            np.ascontiguousarray(coins[:, s]),
            s >= n_explore_from,
            G,
            bounds,
            params,
            centers,
            sigma,
            lo,
            hi,
            eta,
            rules,
            consequent,
            max_steps,
        )
        states[s, : k + 1] = st
        commands[s, :k] = cm
        ys[s, : k + 1] = yy
        weights[s, : k + 1] = ww
        for j in range(k + 1, max_steps + 1):  # hold the last row, as the reference does
            states[s, j] = st[k]
            ys[s, j] = yy[k]
            weights[s, j] = ww[k]
        steps[s], reached[s], collided[s] = k, rr, cc
    return states, commands, ys, weights, steps, reached, collided


def set_threads() -> int:
    """Threads for `rollout_all`: every core this process may use, less the ones the last
    minute's load says are busy (a prange thread that waits for a busy core makes the whole
    rollout wait; the result does not depend on the thread count)."""
    import os

    import numba

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    busy = int(os.getloadavg()[0]) if hasattr(os, "getloadavg") else 0
    n = int(max(1, min(cores or 1, numba.config.NUMBA_NUM_THREADS, (cores or 1) - busy + 1)))
    numba.set_num_threads(n)
    return n


_WARM = [False]


def warm_up() -> None:
    """Compile the kernel once per process (numba caches it on disk after the first time), so
    that no plan pays for compilation inside its time budget (eq. 17)."""
    if _WARM[0]:
        return
    from mjnav.config import RFNNConfig, RobotConfig
    from mjnav.planning.rfnn.planner import RFNNPlanner
    from mjnav.types import Scene
    from mjnav.world import Shape

    cfg = RFNNConfig(starts=2, max_steps=3, backend="numpy")
    planner = RFNNPlanner(cfg, RobotConfig(), 0.2, 10.0, np.random.default_rng(0))
    planner.cfg = RFNNConfig(starts=2, max_steps=3, backend="numba")
    scene = Scene(
        0.0,
        np.array([3.0, 0.0]),
        (Shape("circle", 1.5, 0.5, radius=0.3), Shape("box", 1.5, -1.0, hx=0.2, hy=0.2)),
        (-2.0, 5.0, -2.0, 2.0),
        np.zeros((2, 2)),
    )
    planner.rollout(np.zeros(3), scene)
    _WARM[0] = True
