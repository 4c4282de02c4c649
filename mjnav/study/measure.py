"""Measuring code shared by ``mjnav bench`` (`mjnav.study.bench`) and the scripts in
``experiments/``: each function times one component on the same work as its baseline, in one
process, and returns the raw times (issue M8).

  * `nmpc_solve_times`: the NMPC's solve beside the same OCP in plain Opti + ipopt
    (`OptiNMPC`) and the same nlpsol with ipopt;
  * `plan_stats`: a planner's plan time and its plan's clearance and length;
  * `sensing_times`: LIDAR scan (``mj_multiRay``) vs a Python loop of ``mj_ray``, and one
    particle-filter update;
  * `loop_rtf`: the whole loop's real-time factor and the plant's share.

Every random draw comes from a seeded Generator (`component_rngs`). Each time is measured twice:
wall time (``time.perf_counter``) and the process's CPU time (``time.process_time``, every
thread of it), the first moved by other work on the machine, the second much less.
"""

from __future__ import annotations

import os
import time
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from mjnav.build import build_navigator
from mjnav.config import NMPCConfig, RobotConfig, load_config
from mjnav.control.nmpc.problem import GROWTH_MAX, SLACK_LINEAR
from mjnav.errors import PlanningFailure
from mjnav.loop import run_episode
from mjnav.planning.astar import AStarPlanner
from mjnav.planning.rfnn import RFNNPlanner
from mjnav.planning.rfnn.geometry import SceneGeometry
from mjnav.sensing.truth import scene_at
from mjnav.world import World


class Stopwatch:
    """``with Stopwatch() as sw: ...`` then ``sw.wall_ms``, ``sw.cpu_ms`` of the block."""

    def __enter__(self) -> Stopwatch:
        self._w, self._c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.wall_ms = 1e3 * (time.perf_counter() - self._w)
        self.cpu_ms = 1e3 * (time.process_time() - self._c)


class OptiNMPC:
    """The OCP of `NMPCProblem` (eqs. 22-25, the static world's half-planes, the obstacles'
    hard and soft keep-outs and the margins' slacks), stated with ``casadi.Opti``."""

    def __init__(self, cfg: NMPCConfig, robot: RobotConfig, dt: float, p_mat: np.ndarray):
        import casadi as ca  # only when asked for

        n, m = cfg.horizon, max(cfg.obstacles, 1)
        opti = ca.Opti()
        x = opti.variable(3, n + 1)
        u = opti.variable(2, n)
        slack = opti.variable(1, n)  # the safety margin given up at stages 1..N-1
        slack_o = opti.variable(1, n)  # the obstacles' soft keep-out given up there
        self.x0, self.u_prev = opti.parameter(3), opti.parameter(2)
        self.z, self.v = opti.parameter(3, n + 1), opti.parameter(2, n)
        self.dist, self.obs = opti.parameter(5), opti.parameter(5, m)  # cx, cy, r, vx, vy
        self.planes = opti.parameter(3, n)  # the static world's half-plane of stages 1..N
        hard = robot.radius + cfg.obstacle_margin
        soft = robot.radius + max(robot.safety_margin, cfg.obstacle_margin)
        d = self.dist
        opti.subject_to(x[:, 0] == self.x0)
        cost = 0
        b, wmax = robot.half_track, robot.wheel_speed_max
        v_lo = -robot.v_max if cfg.allow_reverse else 0.0
        for k in range(n):
            th = x[2, k]
            vel = u[0, k] + d[0]
            nxt = ca.vertcat(
                x[0, k] + dt * (vel * ca.cos(th) + d[2]),
                x[1, k] + dt * (vel * ca.sin(th) + d[3]),
                x[2, k] + dt * (u[1, k] + d[1] + d[4]),
            )
            opti.subject_to(x[:, k + 1] == nxt)
            opti.subject_to(opti.bounded(v_lo, u[0, k], robot.v_max))
            opti.subject_to(opti.bounded(-robot.omega_max, u[1, k], robot.omega_max))
            opti.subject_to(opti.bounded(-wmax, u[0, k] + b * u[1, k], wmax))
            opti.subject_to(opti.bounded(-wmax, u[0, k] - b * u[1, k], wmax))
            prev = self.u_prev if k == 0 else u[:, k - 1]
            opti.subject_to(
                opti.bounded(-cfg.accel_max * dt, u[0, k] - prev[0], cfg.accel_max * dt)
            )
            opti.subject_to(
                opti.bounded(-cfg.alpha_max * dt, u[1, k] - prev[1], cfg.alpha_max * dt)
            )
            cost += cfg.q_position * ca.sumsqr(x[0:2, k] - self.z[0:2, k])
            cost += cfg.q_heading * 2 * (1 - ca.cos(x[2, k] - self.z[2, k]))
            du = u[:, k] + d[0:2] - self.v[:, k]
            cost += cfg.r_linear * du[0] ** 2 + cfg.r_angular * du[1] ** 2
            cost += cfg.margin_weight * (slack[k] ** 2 + SLACK_LINEAR * slack[k])
            opti.subject_to(opti.bounded(0.0, slack[k], 0.0 if k == 0 else soft - hard))
            cost += cfg.margin_weight * (slack_o[k] ** 2 + SLACK_LINEAR * slack_o[k])
            opti.subject_to(
                opti.bounded(0.0, slack_o[k], 0.0 if k == 0 else soft - hard + GROWTH_MAX)
            )
        for k in range(1, n + 1):
            pl = self.planes[:, k - 1]
            h = pl[0] * x[0, k] + pl[1] * x[1, k] - pl[2]
            opti.subject_to(h + (slack[k] if k < n else 0.0) >= (soft if k < n else hard))
            for j in range(cfg.obstacles):
                ob = self.obs  # a moving obstacle extrapolated along its velocity (stage k)
                cx, cy = ob[0, j] + k * dt * ob[3, j], ob[1, j] + k * dt * ob[4, j]
                gap = (x[0, k] - cx) ** 2 + (x[1, k] - cy) ** 2
                opti.subject_to(gap >= self.obs[2, j] ** 2)
                if k < n:  # the soft keep-out, grown with the prediction's age
                    speed = ca.sqrt(ob[3, j] ** 2 + ob[4, j] ** 2 + 1e-12)
                    grow = ca.fmin(cfg.obstacle_speed_uncertainty * speed * k * dt, GROWTH_MAX)
                    reach = ca.fmax(ob[2, j] + soft - hard + grow - slack_o[k], 0.0)
                    opti.subject_to(gap >= reach**2)
        th_f = self.z[2, n]
        dx, dy = x[0, n] - self.z[0, n], x[1, n] - self.z[1, n]
        e_f = ca.vertcat(
            ca.cos(th_f) * dx + ca.sin(th_f) * dy,
            -ca.sin(th_f) * dx + ca.cos(th_f) * dy,
            ca.sin(x[2, n] - th_f),
        )
        cost += cfg.terminal_scale * ca.bilin(ca.DM(p_mat), e_f, e_f)
        opti.minimize(cost)
        opti.solver(
            "ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": cfg.tolerance}
        )
        self.opti, self.x, self.u, self.n = opti, x, u, n
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    def solve(self, par: dict[str, np.ndarray]) -> tuple[float, bool, np.ndarray]:
        """(wall ms, success, first input)."""
        o = self.opti
        o.set_value(self.x0, par["x0"])
        o.set_value(self.u_prev, par["u_prev"])
        o.set_value(self.z, par["z"].T)
        o.set_value(self.v, par["v"].T)
        o.set_value(self.dist, par["dist"])
        o.set_value(self.obs, par["obs"].T)
        o.set_value(self.planes, par["planes"].T)
        if self._prev is not None:  # warm start: the previous solution shifted by one step
            xs, us = self._prev
            o.set_initial(self.x, np.hstack([xs[:, 1:], xs[:, -1:]]))
            o.set_initial(self.u, np.hstack([us[:, 1:], us[:, -1:]]))
        else:
            o.set_initial(self.x, par["z"].T)
            o.set_initial(self.u, par["v"].T)
        tic = time.perf_counter()
        try:
            sol = o.solve()
            ms = 1e3 * (time.perf_counter() - tic)
        except RuntimeError:  # opti.solve() raises on failure
            ms = 1e3 * (time.perf_counter() - tic)
            self._prev = None
            return ms, False, np.full(2, np.nan)
        xs, us = np.atleast_2d(sol.value(self.x)), np.atleast_2d(sol.value(self.u))
        self._prev = (xs, us)
        return ms, True, us[:, 0]


def stats(ms: list[float]) -> tuple[float, float, float]:
    a = np.asarray(ms)
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


def plan_stats(planner, cfg, repeat: int) -> dict:
    """A planner's median plan time from the start of ``cfg`` (the scene as truth sensing
    gives it: with the static world's distance field), its plan's clearance and length."""
    from mjnav.maps import static_field

    world = World(cfg.world)
    scene = scene_at(world, 0.0, static_field(world, cfg.world.field_resolution))
    pose = np.asarray(cfg.world.start, dtype=float)
    times, cpus, plan, error = [], [], None, ""
    for _ in range(repeat):
        with Stopwatch() as sw:
            try:
                plan = planner.plan(pose, 0.0, scene)
            except PlanningFailure as exc:
                error = type(exc).__name__
                plan = None
        times.append(sw.wall_ms / 1e3)
        cpus.append(sw.cpu_ms / 1e3)
    if plan is None:
        return {"ok": False, "time": float(np.median(times)), "cpu": float(np.median(cpus)),
                "error": error}  # fmt: skip
    # clearance against the planner's own model of the scene (the snapshot, moving obstacles
    # extrapolated: a plan's success), and against the obstacles' true motion at each state's
    # own time (they move on while the plan runs: the moving horizon replans for that)
    rf = cfg.planner.rfnn
    model = SceneGeometry(scene, rf.predict_moving, rf.sweep_lead, rf.sweep)
    tau = plan.times - plan.times[0]
    clear = min(
        float(model.clearance(s[None, :2], t)[0]) for s, t in zip(plan.states, tau, strict=True)
    )
    clear -= cfg.robot.radius
    clear_true = (
        min(world.clearance(s[:2], t)[0] for s, t in zip(plan.states, plan.times, strict=True))
        - cfg.robot.radius
    )
    end = float(np.hypot(*(plan.states[-1, :2] - scene.target)))
    ok = clear > 0 and end <= max(cfg.planner.rfnn.terminal_radius, 1e-6) + 1e-9
    return {
        "ok": bool(ok),
        "time": float(np.median(times)),
        "cpu": float(np.median(cpus)),
        "clear": float(clear),
        "clear_true": float(clear_true),
        "length": plan.length_m,
        "steps": plan.steps,
    }


def planners(cfg, seed: int):
    return (
        RFNNPlanner(
            cfg.planner.rfnn,
            cfg.robot,
            cfg.planner.dt,
            cfg.sensing.max_range,
            np.random.default_rng(seed),
        ),
        AStarPlanner(cfg.planner.astar, cfg.robot, cfg.planner.dt, cfg.sensing.max_range),
    )


class TimedPlant:
    """A plant wrapper that adds up the wall time and the process's CPU time spent in
    ``step``."""

    def __getattr__(self, name: str) -> Any:  # model, data, ... for sensing and video
        return getattr(self.plant, name)

    def __init__(self, plant) -> None:
        self.plant, self.dt, self.seconds, self.steps = plant, plant.dt, 0.0, 0
        self.cpu_seconds = 0.0

    def reset(self, pose):
        return self.plant.reset(pose)

    def step(self, u, brake=False):
        tic, cpu = time.perf_counter(), time.process_time()
        state = self.plant.step(u, brake)
        self.seconds += time.perf_counter() - tic
        self.cpu_seconds += time.process_time() - cpu
        self.steps += 1
        return state

    def close(self) -> None:
        self.plant.close()


def loop_rtf(
    scenario: str,
    plant: str,
    seeds: list[int],
    disturbance: str,
    planner: str,
    tracker: str,
    sensing: str = "truth",
    overrides: tuple[str, ...] = (),
) -> dict[str, Any]:
    """The whole loop, no run record, per seed: simulated / wall time and the plant's share."""
    cfg = load_config(
        scenario,
        [
            f'plant.kind="{plant}"',
            f'disturbance.model="{disturbance}"',
            f'planner.kind="{planner}"',
            f'tracker.kind="{tracker}"',
            f'sensing.kind="{sensing}"',
            *overrides,
        ],
    )
    sim = wall = in_plant = 0.0
    outcomes, rtfs, step_ms, cpu_rtfs, step_cpu_ms = [], [], [], [], []
    for seed in seeds:
        nav = build_navigator(cfg, seed)  # building the world is not timed
        timed = TimedPlant(nav.plant)
        nav.plant = timed
        with Stopwatch() as sw:
            ep = run_episode(cfg, nav)
        w = sw.wall_ms / 1e3
        wall += w
        rtfs.append(ep.final_t / w)
        cpu_rtfs.append(ep.final_t / max(sw.cpu_ms / 1e3, 1e-9))
        step_ms.append(1e3 * timed.seconds / max(timed.steps, 1))
        step_cpu_ms.append(1e3 * timed.cpu_seconds / max(timed.steps, 1))
        sim += ep.final_t
        in_plant += timed.seconds
        outcomes.append(ep.outcome)
    return {
        "sim_s": sim,
        "wall_s": wall,
        "rtf": sim / wall,
        "plant_share": in_plant / wall,
        "plant_rtf": sim / in_plant,
        "reached": outcomes.count("reached") / len(outcomes),
        "rtf_runs": rtfs,
        "cpu_rtf_runs": cpu_rtfs,  # simulated time / the process's CPU time
        "step_ms_runs": step_ms,
        "step_cpu_ms_runs": step_cpu_ms,  # the process's CPU time in a plant step
    }


ALONE = ("sqp", "nmpc", "dompc")  # the solvers `nmpc_solve_times` also times by themselves


def nmpc_solve_times(
    scenario: str = "paper-static",
    disturbance: str = "d1",
    seed: int = 0,
    overrides: tuple[str, ...] = (),
    peers: bool = False,
    alone: bool = True,
) -> dict[str, Any]:
    """Track the scenario's A* plan (kinematic plant) with the NMPC solved by fatrop (the
    reference); at every control step the very problem the tracker just solved is solved again
    by the SQP (the default solver), by plain Opti + ipopt (`OptiNMPC`), by the tracker's own
    ``nlpsol`` with ipopt, and with ``peers`` by do-mpc when it imports
    (`mjnav.study.peers.DoMpcNMPC`). Only the tracker's solution drives the robot.

    Interleaved so, each solve follows the other solvers' solves of the same step, which have
    taken its caches. With ``alone`` the run's problems are then replayed in order to a fresh
    SQP, a fresh fatrop and (with ``peers``) a fresh do-mpc, one solver after the other, each
    warm from its own last solve as in a run: the same work, each solver by itself
    (``alone_<name>`` times; ``alone_du_sqp`` the replayed SQP's first input against the
    interleaved one's, which saw the same problems in the same order).

    Returns the per-solve wall and CPU times [ms] (both of the whole call: for mjnav's
    solvers `NMPCProblem.solve` with its checks and the `Solution` it builds, for the peers
    their ``solve``), failures and the largest first-input differences."""
    from dataclasses import replace

    from mjnav.control.nmpc import NMPCProblem

    cfg = load_config(
        scenario,
        [
            'tracker.kind="nmpc"',
            'planner.kind="astar"',
            'plant.kind="kinematic"',
            f'disturbance.model="{disturbance}"',
            'tracker.nmpc.solver="fatrop"',
            *overrides,
        ],
    )
    nav = build_navigator(cfg, seed)
    problem = nav.tracker.problem  # type: ignore[attr-defined]
    dt = nav.tracker.dt  # type: ignore[attr-defined]
    opti = OptiNMPC(cfg.tracker.nmpc, cfg.robot, dt, problem.P)
    ipopt = NMPCProblem(replace(cfg.tracker.nmpc, solver="ipopt"), cfg.robot, dt)
    reach = NMPCProblem(replace(cfg.tracker.nmpc, obstacle_rows="within_reach"), cfg.robot, dt)
    sqp = NMPCProblem(replace(cfg.tracker.nmpc, solver="sqp"), cfg.robot, dt)
    names = ("nmpc", "opti", "ipopt", "dompc", "reach", "sqp")
    rec: dict[str, list] = {f"{pre}{k}": [] for k in names for pre in ("", "cpu_", "du_")}
    rec.update({f"alone_{pre}{k}": [] for k in ALONE for pre in ("", "cpu_")})
    rec["alone_du_sqp"] = []
    kept: list[tuple[np.ndarray, np.ndarray, dict, np.ndarray | None]] = []
    fails = dict.fromkeys(names, 0)
    dompc = None
    if peers:
        from mjnav.study.peers import DoMpcNMPC

        if DoMpcNMPC.available():
            dompc = DoMpcNMPC(cfg.tracker.nmpc, cfg.robot, dt, problem.P)
    solve = problem.solve

    def note(name: str, ms: float, cpu_ms: float, ok: bool, u0: np.ndarray, sol) -> None:
        rec[name].append(ms)
        rec[f"cpu_{name}"].append(cpu_ms)
        fails[name] += not ok
        if ok and sol.ok and name != "nmpc":  # the first input against the tracker's
            rec[f"du_{name}"].append(float(np.max(np.abs(u0 - sol.inputs[0]))))

    def solve_and_compare(p, guess):
        with Stopwatch() as sw:
            sol = solve(p, guess)  # the tracker's solve: it drives the robot
        note("nmpc", sw.wall_ms, sw.cpu_ms, sol.ok, sol.inputs[0], sol)
        par = problem.unpack(p)
        with Stopwatch() as sw:
            other = ipopt.solve(p, guess)
        note("ipopt", sw.wall_ms, sw.cpu_ms, other.ok, other.inputs[0], sol)
        # the same step with obstacle_rows = within_reach: its own parameters from the same data
        used = par["obs"][par["obs"][:, 2] > 0.0]
        p_reach = reach.params(par["x0"], par["u_prev"], par["z"], par["v"], par["dist"], used,
                               par["planes"])  # fmt: skip
        with Stopwatch() as sw:
            other = reach.solve(p_reach, guess)
        note("reach", sw.wall_ms, sw.cpu_ms, other.ok, other.inputs[0], sol)
        with Stopwatch() as sw:  # the SQP, warm from its own last solve (as in a run)
            other = sqp.solve(p, guess)
        note("sqp", sw.wall_ms, sw.cpu_ms, other.ok, other.inputs[0], sol)
        pc = p.copy()  # (par views p, which the tracker made for this step only)
        kept.append(
            (pc, guess.copy(), problem.unpack(pc), other.inputs[0].copy() if other.ok else None)
        )
        for name, peer in (("opti", opti), ("dompc", dompc)):  # (wall ms, ok, first input)
            if peer is not None:
                with Stopwatch() as sw:
                    _, ok, u0 = peer.solve(par)  # (its own wall time: the stopwatch's is used)
                note(name, sw.wall_ms, sw.cpu_ms, ok, u0, sol)
        return sol

    problem.solve = solve_and_compare  # type: ignore[method-assign]
    ep = run_episode(cfg, nav)
    problem.solve = solve  # type: ignore[method-assign]
    if alone:
        fresh: dict[str, Any] = {
            "sqp": NMPCProblem(replace(cfg.tracker.nmpc, solver="sqp"), cfg.robot, dt),
            "nmpc": NMPCProblem(cfg.tracker.nmpc, cfg.robot, dt),  # fatrop, as the tracker's
        }
        if dompc is not None:
            from mjnav.study.peers import DoMpcNMPC

            fresh["dompc"] = DoMpcNMPC(cfg.tracker.nmpc, cfg.robot, dt, problem.P)
        for name, solver in fresh.items():  # one solver after the other
            for p, guess, par, u_sqp in kept:
                if name == "dompc":
                    with Stopwatch() as sw:
                        solver.solve(par)
                else:
                    with Stopwatch() as sw:
                        out = solver.solve(p, guess)
                    if name == "sqp" and out.ok and u_sqp is not None:
                        rec["alone_du_sqp"].append(float(np.max(np.abs(out.inputs[0] - u_sqp))))
                rec[f"alone_{name}"].append(sw.wall_ms)
                rec[f"alone_cpu_{name}"].append(sw.cpu_ms)
    return {
        "cfg": cfg,
        "episode": ep,
        "horizon": problem.n,
        "dt": dt,
        "solver": problem.solver_name,
        "ms": rec,
        "failures": fails,
        "handed_over": sum(v.handed_over for v in sqp._variants),
        "dompc": dompc is not None,
    }


def sensing_times(
    scenario: str = "paper-indoor", particles: int = 1000, beams: int = 60, repeats: int = 200
) -> dict[str, Any]:
    """LIDAR scan (``mj_multiRay``) and one particle-filter step (prediction, likelihood-field
    weighting of ``beams`` beams, resampling forced every repeat) from the scenario's start,
    and the same scan as a Python loop of ``mj_ray`` (the baseline) [ms per repeat]."""
    from mjnav.build import build_lidar_sensing, build_plant, component_rngs
    from mjnav.disturbance import Disturbance

    cfg = load_config(
        scenario,
        [
            "sensing.kind=lidar",
            "plant.kind=mujoco",
            f"sensing.localization.particles_max={particles}",
            f"sensing.localization.particles_min={min(particles, 200)}",
            f"sensing.localization.beams={beams}",
        ],
    )
    rngs = component_rngs(0)
    plant = build_plant(cfg, Disturbance(cfg.disturbance, rngs["disturbance"]))
    sensing = build_lidar_sensing(cfg, World(cfg.world), plant, rngs["sensing"])
    plant.reset(np.asarray(cfg.world.start, float))
    scan_ms, filter_ms, loop_ms, raw_ms = [], [], [], []
    cpu: dict[str, list[float]] = {"scan": [], "filter": [], "loop": [], "raw": []}
    for k in range(repeats):
        sensing.lidar.reset()
        with Stopwatch() as sw:
            scan = sensing.lidar.scan(0.0)
        scan_ms.append(sw.wall_ms)
        cpu["scan"].append(sw.cpu_ms)
        if k < max(10, repeats // 10):
            wall, c = _mj_ray_loop_ms(sensing.lidar)
            loop_ms.append(wall)
            cpu["loop"].append(c)
            wall, c = _multiray_ms(sensing.lidar)
            raw_ms.append(wall)
            cpu["raw"].append(c)
        pf = sensing.pf
        pf.init_gaussian(np.asarray(cfg.world.start, float), (0.3, 0.3, 0.2))
        pf.weights = np.full(len(pf.weights), 1.0 / len(pf.weights))
        with Stopwatch() as sw:
            pf.predict(0.05, 0.01)
            pf.update(scan)
        filter_ms.append(sw.wall_ms)
        cpu["filter"].append(sw.cpu_ms)
        if k == 0 and not pf.health.resampled:
            raise RuntimeError("the benchmark expects a resampling every repeat")
    plant.close()
    return {
        "cfg": cfg,
        "rays": cfg.sensing.lidar.beams,
        "scan_ms": scan_ms,
        "ray_loop_ms": loop_ms,
        "multiray_ms": raw_ms,
        "filter_ms": filter_ms,
        "cpu_ms": cpu,
    }


def _mj_ray_loop_ms(lidar: Any) -> tuple[float, float]:
    """(wall, CPU) [ms] of the same rays as ``lidar.cast()``, one ``mj_ray`` call each from
    Python, positional arguments (keywords cost about 40% more: the strongest such loop)."""
    from mjnav.sim import mujoco

    vec = lidar.directions()
    pnt = lidar.data.site_xpos[lidar.site].copy()
    gid = np.zeros(1, dtype=np.int32)
    m, d, mask, ray = lidar.model, lidar.data, lidar.mask, mujoco.mj_ray
    with Stopwatch() as sw:
        for v in vec:
            ray(m, d, pnt, v, mask, 1, -1, gid)
    return sw.wall_ms, sw.cpu_ms


def _multiray_ms(lidar: Any) -> tuple[float, float]:
    """(wall, CPU) [ms] of one raw ``mj_multiRay`` over the same rays: the MuJoCo call the
    scan makes, without mjnav's noise, dropout and bookkeeping around it."""
    from mjnav.sim import mujoco

    vec = np.ascontiguousarray(lidar.directions(), dtype=np.float64).ravel()
    n = len(vec) // 3
    pnt = lidar.data.site_xpos[lidar.site].copy()
    gid = np.zeros(n, dtype=np.int32)
    dist = np.zeros(n)
    with Stopwatch() as sw:
        mujoco.mj_multiRay(lidar.model, lidar.data, pnt, vec, lidar.mask, 1, -1, gid, dist,
                           None, n, lidar.cfg.max_range)  # fmt: skip
    return sw.wall_ms, sw.cpu_ms


def field_query_times(
    counts: tuple[int, ...] = (3, 400), points: int = 20000, seed: int = 0
) -> dict[str, dict[int, float]]:
    """[us] the geometry queries of one RFNN rollout step with the distance field (the
    nearest obstacle before and after each of 3 EKF updates, one blocking test, the clearance)
    at random points of worlds of ``counts`` circles: the lookups alone, whatever the logic
    of a step does with them, should cost the same for any number of obstacles. Returns
    ``{"wall": {count: us}, "cpu": {count: us}}``, each the best of 5."""
    from mjnav.config import config_from_dict
    from mjnav.maps import static_field
    from mjnav.planning.rfnn.kernels.geometry import scene_arrays, step_queries

    out: dict[str, dict[int, float]] = {"wall": {}, "cpu": {}}
    for n in counts:
        rng = np.random.default_rng(seed)
        cfg = config_from_dict(
            {
                "world": {
                    "bounds": [0.0, 10.0, 0.0, 10.0],
                    "start": [0.5, 0.5, 0.0],
                    "target": {"position": [9.5, 9.5]},
                    "obstacles": [
                        {"shape": "circle", "radius": 0.075, "center": c.tolist()}
                        for c in rng.uniform(1.5, 8.5, size=(n, 2))
                    ],
                }
            }
        )
        world = World(cfg.world)
        scene = scene_at(world, 0.0, static_field(world, cfg.world.field_resolution))
        G = scene_arrays(SceneGeometry(scene, 3.0, 1.0, False))
        pts = rng.uniform(0.5, 9.5, size=(points, 2))
        step_queries(pts[:10], G)  # compile or load
        best, best_cpu = np.inf, np.inf
        for _ in range(5):
            with Stopwatch() as sw:
                step_queries(pts, G)
            best, best_cpu = min(best, sw.wall_ms), min(best_cpu, sw.cpu_ms)
        out["wall"][n] = 1e3 * best / points
        out["cpu"][n] = 1e3 * best_cpu / points
    return out


def rollout_step_times(
    counts: tuple[int, ...] = (3, 400), repeats: int = 5, seed: int = 0
) -> dict[str, dict[int, float]]:
    """[ms] RFNN rollout time per start and step on worlds of ``counts`` random circles (radius
    0.075 m, the static world from the distance field): with the field it should not grow with
    the number of obstacles. Returns ``{"wall": {count: ms}, "cpu": {count: ms}}``."""
    import dataclasses

    from mjnav.config import config_from_dict
    from mjnav.maps import static_field

    out: dict[str, dict[int, float]] = {"wall": {}, "cpu": {}}
    for n in counts:
        rng = np.random.default_rng(seed)
        cfg = config_from_dict(
            {
                "world": {
                    "bounds": [0.0, 10.0, 0.0, 10.0],
                    "start": [0.5, 0.5, 0.785],
                    "target": {"position": [9.5, 9.5]},
                    "obstacles": [
                        {"shape": "circle", "radius": 0.075, "center": c.tolist()}
                        for c in rng.uniform(1.5, 8.5, size=(n, 2))
                    ],
                },
                "planner": {"rfnn": {"time_budget": 60.0}},
            }
        )
        world = World(cfg.world)
        scene = scene_at(world, 0.0, static_field(world, cfg.world.field_resolution))
        rf = RFNNPlanner(
            dataclasses.replace(cfg.planner.rfnn, time_budget=60.0),
            cfg.robot,
            cfg.planner.dt,
            cfg.sensing.max_range,
            np.random.default_rng(seed),
        )
        pose = np.asarray(cfg.world.start, float)
        rf.rollout(pose, scene)  # warm-up
        per_step, per_cpu = [], []
        for _ in range(repeats):
            with Stopwatch() as sw:
                ro = rf.rollout(pose, scene)
            per_step.append(sw.wall_ms / max(int(ro.steps.sum()), 1))
            per_cpu.append(sw.cpu_ms / max(int(ro.steps.sum()), 1))
        out["wall"][n] = float(np.median(per_step))
        out["cpu"][n] = float(np.median(per_cpu))
    return out


def astar_times(cfg, repeats: int = 10) -> dict[str, Any]:
    """[ms] the A* planner (compiled search and shortcut on the distance field) and the
    reference pipeline (exact clearance grid, heapq search, Python shortcut) on one scene."""
    from mjnav.maps import static_field
    from mjnav.planning.astar import astar_grid, shortcut

    world = World(cfg.world)
    scene = scene_at(world, 0.0, static_field(world, cfg.world.field_resolution))
    planner = AStarPlanner(cfg.planner.astar, cfg.robot, cfg.planner.dt, cfg.sensing.max_range)
    pose = np.asarray(cfg.world.start, float)
    fast, slow, cpu_fast, cpu_slow = [], [], [], []
    for _ in range(repeats):
        with Stopwatch() as sw:
            plan = planner.plan(pose, 0.0, scene)
        fast.append(sw.wall_ms)
        cpu_fast.append(sw.cpu_ms)
    bare = scene_at(world, 0.0)  # no field: the clearance grid from the shapes, as before M10
    res = cfg.planner.astar.resolution
    for _ in range(max(1, repeats // 5)):
        tic, ctic = time.perf_counter(), time.process_time()
        xs, ys, _, cost = planner.grid(bare, pose[:2])

        def cell(p, xs=xs, ys=ys):
            c = int(np.clip(np.floor((p[0] - bare.bounds[0]) / res), 0, len(xs) - 1))
            r = int(np.clip(np.floor((p[1] - bare.bounds[2]) / res), 0, len(ys) - 1))
            return r, c

        cells = astar_grid(cost, cell(pose), cell(bare.target))
        pts = np.array([[xs[c], ys[r]] for r, c in cells])
        shortcut(pts, lambda p, cost=cost: cost[cell(p)], res)
        slow.append(1e3 * (time.perf_counter() - tic))
        cpu_slow.append(1e3 * (time.process_time() - ctic))
    return {
        "ms": float(np.median(fast)),
        "reference_ms": float(np.median(slow)),
        "cpu_ms": float(np.median(cpu_fast)),
        "reference_cpu_ms": float(np.median(cpu_slow)),
        "plan": plan,
    }
