"""Measuring code shared by ``mjnav bench`` and the scripts in ``experiments/`` (issue M8).

``mjnav bench [--json]`` prints, in one run, each component's median time over repeats beside
its baseline measured in the same run and the paper's figure (Matlab on a 2.3 GHz i5; the
paper reports whole-run computation costs, not per-call times, so they sit beside the rows
they compare with, not in the ratio):

  * NMPC solve (nlpsol, fatrop where CasADi has it) vs the same OCP in plain Opti + ipopt;
  * RFNN plan time vs the OPTI planner (Opti + ipopt, warm-started from A*) and A*;
  * particle-filter update; LIDAR scan (``mj_multiRay``) vs a Python loop of ``mj_ray``;
  * MuJoCo plant step (one control period of physics) vs the kinematic plant's step;
  * the whole loop's real-time factor: kinematic + truth, MuJoCo + truth, MuJoCo + LIDAR
    (LIDAR needs the MuJoCo world), baseline real time.

Every random draw comes from a seeded Generator (`component_rngs`). The machine may be
shared: the load average and the CPU are printed with the figures.
"""

from __future__ import annotations

import os
import time
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from mjnav.build import build_navigator
from mjnav.config import NMPCConfig, RobotConfig, load_config
from mjnav.errors import PlanningFailure
from mjnav.loop import run_episode
from mjnav.planning.astar import AStarPlanner
from mjnav.planning.rfnn import RFNNPlanner
from mjnav.planning.rfnn.geometry import SceneGeometry
from mjnav.sensing.truth import scene_at
from mjnav.world import World


class OptiNMPC:
    """The OCP of `NMPCProblem` (eqs. 22-25), stated with ``casadi.Opti``."""

    def __init__(self, cfg: NMPCConfig, robot: RobotConfig, dt: float, p_mat: np.ndarray):
        import casadi as ca  # only when asked for

        n, m = cfg.horizon, max(cfg.obstacles, 1)
        opti = ca.Opti()
        x = opti.variable(3, n + 1)
        u = opti.variable(2, n)
        self.x0, self.u_prev = opti.parameter(3), opti.parameter(2)
        self.z, self.v = opti.parameter(3, n + 1), opti.parameter(2, n)
        self.dist, self.obs = opti.parameter(5), opti.parameter(5, m)  # cx, cy, r, vx, vy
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
        for k in range(1, n + 1):
            for j in range(cfg.obstacles):
                ob = self.obs  # a moving obstacle extrapolated along its velocity (stage k)
                cx, cy = ob[0, j] + k * dt * ob[3, j], ob[1, j] + k * dt * ob[4, j]
                gap = (x[0, k] - cx) ** 2 + (x[1, k] - cy) ** 2
                opti.subject_to(gap >= self.obs[2, j] ** 2)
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
    world = World(cfg.world)
    scene = scene_at(world, 0.0)
    pose = np.asarray(cfg.world.start, dtype=float)
    times, plan, error = [], None, ""
    for _ in range(repeat):
        tic = time.perf_counter()
        try:
            plan = planner.plan(pose, 0.0, scene)
        except PlanningFailure as exc:
            error = type(exc).__name__
            plan = None
        times.append(time.perf_counter() - tic)
    if plan is None:
        return {"ok": False, "time": float(np.median(times)), "error": error}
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
    """A plant wrapper that adds up the wall time spent in ``step``."""

    def __getattr__(self, name: str) -> Any:  # model, data, ... for sensing and video
        return getattr(self.plant, name)

    def __init__(self, plant) -> None:
        self.plant, self.dt, self.seconds, self.steps = plant, plant.dt, 0.0, 0

    def reset(self, pose):
        return self.plant.reset(pose)

    def step(self, u, brake=False):
        tic = time.perf_counter()
        state = self.plant.step(u, brake)
        self.seconds += time.perf_counter() - tic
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
    outcomes, rtfs, step_ms = [], [], []
    for seed in seeds:
        nav = build_navigator(cfg, seed)  # building the world is not timed
        timed = TimedPlant(nav.plant)
        nav.plant = timed
        tic = time.perf_counter()
        ep = run_episode(cfg, nav)
        w = time.perf_counter() - tic
        wall += w
        rtfs.append(ep.final_t / w)
        step_ms.append(1e3 * timed.seconds / max(timed.steps, 1))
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
        "step_ms_runs": step_ms,
    }


def nmpc_solve_times(
    scenario: str = "paper-static",
    disturbance: str = "d1",
    seed: int = 0,
    overrides: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Track the scenario's A* plan (kinematic plant) with the NMPC; at every control step the
    very problem the tracker just solved is solved again by plain Opti + ipopt (`OptiNMPC`) and
    by the tracker's own ``nlpsol`` with ipopt. Only the tracker's solution drives the robot.
    Returns the per-solve wall times [ms], failures and the largest first-input differences."""
    from dataclasses import replace

    from mjnav.control.nmpc import NMPCProblem

    cfg = load_config(
        scenario,
        [
            'tracker.kind="nmpc"',
            'planner.kind="astar"',
            'plant.kind="kinematic"',
            f'disturbance.model="{disturbance}"',
            *overrides,
        ],
    )
    nav = build_navigator(cfg, seed)
    problem = nav.tracker.problem  # type: ignore[attr-defined]
    dt = nav.tracker.dt  # type: ignore[attr-defined]
    opti = OptiNMPC(cfg.tracker.nmpc, cfg.robot, dt, problem.P)
    ipopt = NMPCProblem(replace(cfg.tracker.nmpc, solver="ipopt"), cfg.robot, dt)
    rec: dict[str, list] = {"nmpc": [], "opti": [], "ipopt": [], "du_opti": [], "du_ipopt": []}
    fails = {"nmpc": 0, "opti": 0, "ipopt": 0}
    solve = problem.solve

    def solve_and_compare(p, guess):
        sol = solve(p, guess)  # the tracker's solve: it drives the robot
        rec["nmpc"].append(sol.solve_ms)
        fails["nmpc"] += not sol.ok
        ms, ok, u0 = opti.solve(problem.unpack(p))
        rec["opti"].append(ms)
        fails["opti"] += not ok
        if ok and sol.ok:
            rec["du_opti"].append(float(np.max(np.abs(u0 - sol.inputs[0]))))
        other = ipopt.solve(p, guess)
        rec["ipopt"].append(other.solve_ms)
        fails["ipopt"] += not other.ok
        if other.ok and sol.ok:
            rec["du_ipopt"].append(float(np.max(np.abs(other.inputs[0] - sol.inputs[0]))))
        return sol

    problem.solve = solve_and_compare  # type: ignore[method-assign]
    ep = run_episode(cfg, nav)
    return {
        "cfg": cfg,
        "episode": ep,
        "horizon": problem.n,
        "dt": dt,
        "solver": problem.solver_name,
        "ms": rec,
        "failures": fails,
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
    scan_ms, filter_ms, loop_ms = [], [], []
    for k in range(repeats):
        sensing.lidar.reset()
        tic = time.perf_counter()
        scan = sensing.lidar.scan(0.0)
        scan_ms.append(1e3 * (time.perf_counter() - tic))
        if k < max(10, repeats // 10):
            loop_ms.append(_mj_ray_loop_ms(sensing.lidar))
        pf = sensing.pf
        pf.init_gaussian(np.asarray(cfg.world.start, float), (0.3, 0.3, 0.2))
        pf.weights = np.full(len(pf.weights), 1.0 / len(pf.weights))
        tic = time.perf_counter()
        pf.predict(0.05, 0.01)
        pf.update(scan)
        filter_ms.append(1e3 * (time.perf_counter() - tic))
        if k == 0 and not pf.health.resampled:
            raise RuntimeError("the benchmark expects a resampling every repeat")
    plant.close()
    return {
        "cfg": cfg,
        "rays": cfg.sensing.lidar.beams,
        "scan_ms": scan_ms,
        "ray_loop_ms": loop_ms,
        "filter_ms": filter_ms,
    }


def _mj_ray_loop_ms(lidar: Any) -> float:
    """The same rays as ``lidar.cast()``, one ``mj_ray`` call each from Python [ms]."""
    import mujoco

    vec = lidar.directions()
    pnt = lidar.data.site_xpos[lidar.site].copy()
    gid = np.zeros(1, dtype=np.int32)
    tic = time.perf_counter()
    for v in vec:
        mujoco.mj_ray(
            m=lidar.model,
            d=lidar.data,
            pnt=pnt,
            vec=v,
            geomgroup=lidar.mask,
            flg_static=1,
            bodyexclude=-1,
            geomid=gid,
        )
    return 1e3 * (time.perf_counter() - tic)


# --------------------------------------------------------------------------- mjnav bench

# The paper's figures (method notes, last section; Matlab on a 2.3 GHz i5): whole-run costs.
PAPER = {
    "nmpc": "Table 5: 0.551 s computation per step (whole step)",
    "plan": "ours 3.142 s, OPTI 37.891 s, A* 0.512 s per run (Table 3)",
    "loop": "Table 5: 0.551 s computation per step (sim), 0.539 s (hardware)",
}


def _row(name: str, unit: str, value: float, base_name: str, base: float, ratio: float, paper=""):
    return {
        "row": name,
        "unit": unit,
        "median": float(value),
        "baseline": base_name,
        "baseline_median": float(base),
        "ratio": float(ratio),
        "paper": paper,
    }


def run_bench(
    repeats: int = 10,
    seeds: int = 5,
    sensing_repeats: int = 200,
    progress: Any = None,
) -> dict[str, Any]:
    """Every row of ``mjnav bench``; ``ratio`` is how many times faster than the baseline
    (for real-time factors: RTF / 1)."""
    import platform

    marks: list[tuple[str, float]] = []

    def say(msg: str) -> None:
        marks.append((msg, time.perf_counter()))
        (progress or (lambda _m: None))(msg)

    rows = []
    t0 = time.perf_counter()

    say("NMPC solve vs plain Opti + ipopt")
    n = nmpc_solve_times()
    med = {k: float(np.median(n["ms"][k])) for k in ("nmpc", "opti", "ipopt")}
    rows.append(
        _row(
            f"NMPC solve (nlpsol+{n['solver']}, N={n['horizon']})",
            "ms",
            med["nmpc"],
            "plain Opti + ipopt",
            med["opti"],
            med["opti"] / med["nmpc"],
            PAPER["nmpc"],
        )
    )
    rows.append(
        _row(
            "  same nlpsol with ipopt",
            "ms",
            med["ipopt"],
            "plain Opti + ipopt",
            med["opti"],
            med["opti"] / med["ipopt"],
        )
    )

    say("planners: RFNN, OPTI, A*")
    from mjnav.planning.opti import OptiPlanner

    for name in ("paper-static", "paper-dynamic"):
        cfg = load_config(name)
        rf, astar = planners(cfg, 0)
        opti = OptiPlanner(
            cfg.planner.opti, cfg.robot, cfg.planner.dt, cfg.sensing.max_range, astar
        )
        plan_stats(rf, cfg, 1)  # warm-up: numba kernels compiled or loaded from the cache
        r = plan_stats(rf, cfg, repeats)
        o = plan_stats(opti, cfg, max(1, repeats // 2))
        a = plan_stats(astar, cfg, repeats)
        paper = PAPER["plan"] if name == "paper-static" else ""
        rows.append(
            _row(
                f"RFNN plan, {name}",
                "ms",
                1e3 * r["time"],
                "OPTI",
                1e3 * o["time"],
                o["time"] / r["time"],
                paper,
            )
        )
        rows.append(
            _row(
                f"  RFNN plan, {name}",
                "ms",
                1e3 * r["time"],
                "A*",
                1e3 * a["time"],
                a["time"] / r["time"],
            )
        )

    say("LIDAR scan and particle filter")
    s = sensing_times(repeats=sensing_repeats)
    scan, loop, pf = (float(np.median(s[k])) for k in ("scan_ms", "ray_loop_ms", "filter_ms"))
    rows.append(
        _row(
            f"LIDAR scan ({s['rays']} rays, mj_multiRay)",
            "ms",
            scan,
            "Python loop of mj_ray",
            loop,
            loop / scan,
        )
    )
    period_ms = 1e3 * s["cfg"].loop.control_period
    rows.append(
        _row(
            "particle filter update (1000 x 60 beams)",
            "ms",
            pf,
            "control period",
            period_ms,
            period_ms / pf,
        )
    )

    say("whole loop: kinematic + truth, MuJoCo + truth, MuJoCo + LIDAR")
    seed_list = list(range(seeds))
    loops = {}
    for plant, sensing in (("kinematic", "truth"), ("mujoco", "truth"), ("mujoco", "lidar")):
        if plant == "mujoco" and sensing == "truth":  # warm-up: imports, model compile
            loop_rtf(
                "paper-static",
                plant,
                [0],
                "d1",
                "rfnn",
                "nmpc",
                sensing,
                ("scenario.time_limit=2",),
            )
        loops[plant, sensing] = loop_rtf(
            "paper-static", plant, seed_list, "d1", "rfnn", "nmpc", sensing
        )
    step_mj = float(np.median(loops["mujoco", "truth"]["step_ms_runs"]))
    step_kin = float(np.median(loops["kinematic", "truth"]["step_ms_runs"]))
    for label, step in (("MuJoCo", step_mj), ("  kinematic", step_kin)):
        rows.append(
            _row(
                f"{label} plant step (one {period_ms / 1e3:g} s control period)",
                "ms",
                step,
                "real time (control period)",
                period_ms,
                period_ms / step,
            )
        )
    for (plant, sensing), r in loops.items():
        rtf = float(np.median(r["rtf_runs"]))
        rows.append(
            _row(
                f"loop RTF, {plant} + {sensing} (RFNN + NMPC)",
                "x",
                rtf,
                "real time",
                1.0,
                rtf,
                PAPER["loop"] if plant == "kinematic" else "",
            )
        )
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "machine": {
            "cpu": _cpu_name(),
            "cores": os.cpu_count(),
            "load_average": list(load),
            "python": platform.python_version(),
            "platform": platform.platform(),
        },
        "repeats": {
            "plans": repeats,
            "loop_seeds": seeds,
            "sensing": sensing_repeats,
            "nmpc_solves": len(n["ms"]["nmpc"]),
        },
        "seconds": time.perf_counter() - t0,
        "section_seconds": {
            m: b - a
            for (m, a), (_, b) in zip(marks, [*marks[1:], ("", time.perf_counter())], strict=True)
        },
        "rows": rows,
    }


def _cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):  # noqa: SIM115
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or "unknown"


def format_bench(result: dict[str, Any]) -> str:
    m = result["machine"]
    la = m["load_average"]
    lines = [
        f"mjnav bench on {m['cpu']}, {m['cores']} cores, Python {m['python']}, "
        f"load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}",
        f"medians over repeats ({result['repeats']}); ratio = baseline / mjnav "
        "(x times faster; RTF rows: x real time)",
        "",
        "| row | mjnav | baseline | baseline value | ratio | paper |",
        "|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['row'].strip()} | {r['median']:.3f} {r['unit']} | {r['baseline']} | "
            f"{r['baseline_median']:.3f} {r['unit']} | {r['ratio']:.1f}x | {r['paper']} |"
        )
    lines.append("")
    lines.append(f"took {result['seconds']:.0f} s")
    return "\n".join(lines) + "\n"


def main(args: Any) -> int:
    """``mjnav bench [--json]``."""
    import json
    import sys

    from mjnav.record import to_jsonable

    result = run_bench(
        repeats=args.repeats,
        seeds=args.seeds,
        progress=lambda msg: print(f"bench: {msg} ...", file=sys.stderr, flush=True),
    )
    if args.json:
        print(json.dumps(to_jsonable(result), indent=2))
    else:
        print(format_bench(result), end="")
    return 0
