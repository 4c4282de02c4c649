"""The RFNN rollout compiled with numba: the same arithmetic as
`mjnav.planning.rfnn.planner.RFNNPlanner.rollout` (the NumPy reference), one start at a time,
in scalar loops, the starts spread over the cores.

The NumPy reference is batched over the starts and spends its time in the overhead of many
small array operations (about 1 ms per rollout step); this kernel does the same work in tens
of microseconds. `tests/test_rfnn.py` checks that both give the same rollouts. What crosses
the boundary is three named tuples: the scene (`SceneArrays`), the planner's scalars
(`RolloutParams`) and the network (`NetworkArrays`).
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from mjnav.planning.rfnn.kernels.geometry import (
    clearance,
    first_blocking_bounded,
    measure_into,
    near_surface,
    surface,
    wrap,
)
from mjnav.planning.rfnn.kernels.network import ekf_update_split, ekf_work, firing_ws, output_ws
from mjnav.planning.rfnn.network import N_RULES, N_W

# The threads of `rollout_all` (numba's OpenMP layer) sleep between plans instead of spinning:
# by default OpenMP's idle workers spin on their cores, which took a fifth of the process's
# CPU in a two-core run of the loop at the same wall time (README, Performance). OpenMP reads
# it once, when it starts (at the first plan, after this import); a value the user set is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _without_refcounts() -> dict:
    """``{"_nrt": False}`` where this numba takes that (private) option, which compiles a
    function without its reference counting (0.60-0.68 do: `numba.core.cpu`); else
    nothing, and `rollout_steps` compiles as any kernel: the same results, slower."""
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:
        return {}
    return {"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}


class RolloutParams(NamedTuple):
    """The planner's scalars for one plan (units as in `mjnav.config.RFNNConfig`)."""

    dt: float  # [s] plan step
    speed: float  # [m/s] reference speed V of the progress observation (start 0's)
    w_ref: float  # [rad/s] reference turn rate W of the heading observations
    R: float  # [m] robot radius + safe clearance (the safety circle)
    radius: float  # [m] robot radius (collision)
    threat_distance: float  # [m]
    terminal_radius: float  # [m] a plan ends this close to the target
    max_range: float  # [m] d_o saturates here
    gamma: float  # recurrent weight of eq. 8
    p0: float  # initial EKF covariance
    q: float  # EKF process noise (eq. 15)
    v_max: float  # [m/s] plan's command box
    w_max: float  # [rad/s]
    scale_v: float  # network output -> command (eq. 11's bound mapped onto the box)
    scale_w: float
    updates: int  # EKF updates per rollout step
    first_updates: int  # EKF updates before the first step
    threat_input: bool  # the network's d_o, theta_o: the threatening obstacle's (else nearest)
    recover_any: bool  # the clearance row recovers toward any obstacle (else one ahead only)


@njit(cache=True, inline="always")
def _copy(dst, src):
    """``dst[:] = src`` (1-D) as a loop: a slice assignment needs numba's reference counting,
    which `rollout_steps` goes without."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


class RolloutWork(NamedTuple):
    """One rollout's scratch arrays, allocated by `rollout_one` for `rollout_steps`."""

    a: np.ndarray  # (32,) the weights, trained as the rollout goes
    P: np.ndarray  # (32, 32) their EKF covariance
    z: np.ndarray  # (3,) the state
    y: np.ndarray  # (4,) eq. 53's y at z
    s3: np.ndarray  # (16,) the recurrent layer
    s3_new: np.ndarray  # (16,) the step's
    zero16: np.ndarray  # (16,) zeros (the first firing's recurrent input)
    out: np.ndarray  # (2,) the network's output
    gain: np.ndarray  # (2,) and d out / d s4
    fws: np.ndarray  # (28,) `firing_ws`'s temporaries
    desired: np.ndarray  # (3,) o_d
    g0: np.ndarray  # (16,) G's nonzero halves (`ekf_update_split`)
    g1: np.ndarray  # (16,)
    e: np.ndarray  # (3,) o - o_d
    Jv: np.ndarray  # (3, 2) d o / d v
    o: np.ndarray  # (3,) the observation
    mask: np.ndarray  # (3,) bool: the rows that enter the update
    yin: np.ndarray  # (4,) the network's input
    fb_d: np.ndarray  # (len(G.dyn),) `first_blocking_bounded`'s bounds
    fb_k: np.ndarray  # (len(G.dyn),) int64


@njit(cache=True)
def rollout_work(m):
    """A `RolloutWork` for a scene of ``m`` obstacles queried one by one (``len(G.dyn)``)."""
    return RolloutWork(
        np.empty(N_W),
        np.empty((N_W, N_W)),
        np.empty(3),
        np.empty(4),
        np.zeros(N_RULES),
        np.zeros(N_RULES),
        np.zeros(N_RULES),
        np.zeros(2),
        np.zeros(2),
        np.empty(28),
        np.zeros(3),
        np.zeros(N_RULES),
        np.zeros(N_RULES),
        np.zeros(3),
        np.zeros((3, 2)),
        np.zeros(3),
        np.zeros(3, dtype=np.bool_),
        np.zeros(4),
        np.zeros(m),
        np.zeros(m, dtype=np.int64),
    )


@njit(cache=True)
def rollout_one(
    pose,
    target,
    a0,
    coins,
    explore,
    speed,
    G,
    bounds,
    params,
    net,
    states,
    commands,
    ys,
    weights,
):
    """One start's rollout (``G``: `SceneArrays`, ``params``: `RolloutParams`, ``net``:
    `NetworkArrays`) at its reference ``speed`` [m/s], into ``states`` (K+1, 3), ``commands``
    (K, 2), ``ys`` (K+1, 4) and ``weights`` (K+1, 32), whose rows up to the last step it
    fills (K = max_steps). Returns (n_steps, reached, collided).

    It allocates the rollout's scratch (`rollout_work`, `ekf_work`) and leaves the steps to
    `rollout_steps`."""
    return rollout_steps(
        pose,
        target,
        a0,
        coins,
        explore,
        speed,
        G,
        bounds,
        params,
        net,
        states,
        commands,
        ys,
        weights,
        rollout_work(G.dyn.shape[0]),
        ekf_work(),
    )


@njit(cache=True, **_without_refcounts())
def rollout_steps(
    pose,
    target,
    a0,
    coins,
    explore,
    speed,
    G,
    bounds,
    params,
    net,
    states,
    commands,
    ys,
    weights,
    ws,
    work,
):
    """The steps of `rollout_one`, in its scratch ``ws`` (`RolloutWork`) and ``work``
    (`EKFWork`).

    Compiled without numba's reference counting (``_nrt=False``): it allocates nothing, and
    every array it touches is its caller's, so no count is needed. With it, each query that
    takes the scene (`near_surface`, `clearance`, `first_blocking_bounded`, all inlined)
    counted a reference to each of the scene's arrays on entry and released it on exit,
    atomically, wherever a loop or a call lay between the two: several times the query's own
    arithmetic (about 65 ns of `near_surface`'s 85 on paper-static). The arithmetic is the
    same, so are the results.

    The network's firing (eqs. 6-8, `firing_ws`) depends on the step's input and recurrent
    state only, not on the weights: it is computed once per step, and each of the step's
    forward passes (every EKF update's and the step taken) is `output_ws` from it."""
    (dt, W, R, radius, threat_d, term_r, max_range) = (
        params.dt,
        params.w_ref,
        params.R,
        params.radius,
        params.threat_distance,
        params.terminal_radius,
        params.max_range,
    )
    (gamma, p0, q, v_max, w_max) = (params.gamma, params.p0, params.q, params.v_max, params.w_max)
    scale_v, scale_w, updates = params.scale_v, params.scale_w, params.updates
    eta = net.eta
    tx, ty = target[0], target[1]
    max_steps = commands.shape[0]
    a, P, z, y, s3, s3_new, zero16, out, gain, fws = ws[:10]
    desired, g0, g1, e, Jv, o, mask, yin, fb_d, fb_k = ws[10:]
    _copy(a, a0)
    for i in range(N_W):
        for j in range(N_W):
            P[i, j] = p0 if i == j else 0.0
    _copy(z, pose)
    measure_into(z, tx, ty, 0.0, max_range, G, y)
    firing_ws(y, zero16, net, 0.0, s3, fws)
    _copy(states[0], z)
    _copy(ys[0], y)
    _copy(weights[0], a)
    side, side_of = 0.0, -1
    tau = 0.0
    k = 0
    reached, collided = False, False
    reach = threat_d + radius + R
    while k < max_steps:
        if y[0] <= term_r:
            reached = True
            break
        # ---- context: threat test, side, desired observations
        px, py, th = z[0], z[1], z[2]
        dg, thg, do, tho = y[0], y[1], y[2], y[3]
        V = min(speed, 0.5 * W * dg)
        avoid = first_blocking_bounded(
            px, py, tx, ty, min(dg, reach + R), R, tau, -1, G, fb_d, fb_k
        )
        tha, da = 0.0, np.inf
        if avoid >= 0:
            d, nx, ny, _, _, _ = surface(px, py, avoid, tau, G)
            if d - radius < threat_d:
                tha = wrap(math.atan2(-ny, -nx) - th)
                da = d
            else:
                avoid = -1
        if avoid >= 0 and side_of != avoid:
            if explore:
                side = -1.0 if coins[k] < 0.5 else 1.0
            else:
                side = -1.0 if wrap(thg - tha) > 0 else 1.0
        side_of = avoid
        if avoid < 0:
            side = 0.0
        t_star = side * math.asin(min(max(R / max(da, 1e-9), 0.0), 1.0))
        for _ in range(3):
            if avoid < 0:
                break
            hd = th + tha - t_star
            ax_, ay_ = px + reach * math.cos(hd), py + reach * math.sin(hd)
            other = first_blocking_bounded(px, py, ax_, ay_, reach, R, tau, avoid, G, fb_d, fb_k)
            if other < 0:
                break
            d, nx, ny, _, _, _ = surface(px, py, other, tau, G)
            tha = wrap(math.atan2(-ny, -nx) - th)
            da = d
            avoid = other
            t_star = side * math.asin(min(max(R / max(da, 1e-9), 0.0), 1.0))
        err = wrap(tha - t_star) if avoid >= 0 else thg
        # the network's input: eq. 53's y, its d_o, theta_o the threatening obstacle's
        _copy(yin, y)
        if params.threat_input and avoid >= 0:
            yin[2] = min(max(da, 0.0), max_range)
            yin[3] = tha
        desired[0] = min(V * dt, dg) * max(math.cos(err), 0.0)
        if avoid >= 0:
            desired[1] = tha + min(max(wrap(t_star - tha), -W * dt), W * dt)
        else:
            desired[1] = thg - min(max(thg, -W * dt), W * dt)
        ahead = 1.0 if params.recover_any else max(math.cos(tho), 0.0)
        desired[2] = min(R, do + speed * dt * ahead)
        tau1 = tau + dt
        c0, s0 = math.cos(th), math.sin(th)
        total = firing_ws(yin, s3, net, gamma, s3_new, fws)  # the step's firing, eqs. 6-8
        # ---- EKF training of the weights (updates per step)
        for _ in range(params.first_updates if k == 0 else updates):
            output_ws(a, s3_new, total, eta, out, gain)
            v0, w0 = scale_v * out[0], scale_w * out[1]
            x1 = px + dt * v0 * c0
            y1 = py + dt * v0 * s0
            t1 = wrap(th + dt * w0)
            # observation rows and d o / d z1
            o[0] = (x1 - px) * c0 + (y1 - py) * s0
            j0 = (c0, s0, 0.0)
            if avoid >= 0:
                d, nx, ny, ax_, ay_, anch = surface(x1, y1, avoid, tau1, G)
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
            o[1] = desired[1] + wrap(o[1] - desired[1])
            jn, d, nx, ny = near_surface(x1, y1, tau1, G)
            if jn >= 0:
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
            for r_ in range(N_RULES):  # G = d v / d a: row 0 at a[2 r], row 1 at a[2 r + 1]
                g0[r_] = scale_v * gain[0] * s3_new[r_]
                g1[r_] = scale_w * gain[1] * s3_new[r_]
            for i in range(3):
                e[i] = (o[i] - desired[i]) if mask[i] else 0.0
            ekf_update_split(a, P, g0, g1, Jv, e, mask, q, work)
        # ---- take the step with the trained network
        output_ws(a, s3_new, total, eta, out, gain)
        v = min(max(scale_v * out[0], 0.0), v_max)
        w = min(max(scale_w * out[1], -w_max), w_max)
        z[0], z[1], z[2] = px + dt * v * c0, py + dt * v * s0, wrap(th + dt * w)
        _copy(s3, s3_new)
        tau = tau1
        commands[k, 0], commands[k, 1] = v, w
        k += 1
        measure_into(z, tx, ty, tau, max_range, G, y)
        _copy(states[k], z)
        _copy(ys[k], y)
        _copy(weights[k], a)
        if clearance(z[0], z[1], tau, bounds, G) < radius:
            collided = True
            break
    if not collided and y[0] <= term_r:
        reached = True
    return k, reached, collided


@njit(cache=True, parallel=True)
def rollout_all(
    pose,
    target,
    a0,
    coins,
    n_explore_from,
    speeds,
    G,
    bounds,
    params,
    net,
    max_steps,
):
    """Every start's rollout (start ``s`` at reference speed ``speeds[s]``), the starts
    spread over the cores (``prange``); no start is cut short, so this is exactly the batched
    NumPy reference. With n the most steps any start took: (n+1, S, 3) states, (n, S, 2)
    commands, (n+1, S, 4) ys, (n+1, S, 32) weights in the reference's layout (a start that
    ended earlier holds its last row, its commands 0), then steps (S,), reached (S,),
    collided (S,). Each start fills its own buffers (no two threads share a cache line);
    they are copied into that layout once all are done, only as far as n."""
    S = a0.shape[0]
    st = np.empty((S, max_steps + 1, 3))
    cm = np.empty((S, max_steps, 2))
    yy = np.empty((S, max_steps + 1, 4))
    ww = np.empty((S, max_steps + 1, N_W))
    steps = np.zeros(S, dtype=np.int64)
    reached = np.zeros(S, dtype=np.bool_)
    collided = np.zeros(S, dtype=np.bool_)
    for s in prange(S):
        k, rr, cc = rollout_one(
            pose,
            target,
            a0[s],
            np.ascontiguousarray(coins[:, s]),
            s >= n_explore_from,
            speeds[s],
            G,
            bounds,
            params,
            net,
            st[s],
            cm[s],
            yy[s],
            ww[s],
        )
        steps[s], reached[s], collided[s] = k, rr, cc
    n = steps.max() if S > 0 else 0
    states = np.empty((n + 1, S, 3))
    commands = np.zeros((n, S, 2))
    ys = np.empty((n + 1, S, 4))
    weights = np.empty((n + 1, S, N_W))
    for s in range(S):
        k = steps[s]
        for j in range(n + 1):
            i = min(j, k)  # past its last step a start holds its last row, as the reference
            states[j, s] = st[s, i]
            ys[j, s] = yy[s, i]
            weights[j, s] = ww[s, i]
        for j in range(k):
            commands[j, s] = cm[s, j]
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
