"""Measuring code shared by ``mjnav bench`` and the scripts in ``experiments/`` (issue M8).

``mjnav bench [--json]`` prints, in one run, each component's median time over repeats beside
its baseline measured in the same run and the paper's figure (Matlab on a 2.3 GHz i5; the
paper reports whole-run computation costs, not per-call times, so they sit beside the rows
they compare with, not in the ratio):

  * NMPC solve: the SQP (the default) and nlpsol + fatrop (the reference) on the problems of
    one run, vs the same OCP in plain Opti + ipopt and do-mpc;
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

import numpy as np

from mjnav.config import load_config
from mjnav.study.measure import (
    astar_times,
    field_query_times,
    loop_rtf,
    nmpc_solve_times,
    plan_stats,
    planners,
    rollout_step_times,
    sensing_times,
)

# --------------------------------------------------------------------------- mjnav bench

# The paper's figures (method notes, last section; Matlab on a 2.3 GHz i5): whole-run costs.
PAPER = {
    "nmpc": "Table 5: 0.551 s computation per step (whole step)",
    "plan": "ours 3.142 s, OPTI 37.891 s, A* 0.512 s per run (Table 3)",
    "loop": "Table 5: 0.551 s computation per step (sim), 0.539 s (hardware)",
}


# Goals of the figures that unit tests must not assert (a timing measures the machine too):
# (row key, bound, the bound's reason); the table says whether this run met each.
GOALS = {
    "nmpc": ("<=", 2.0, "a tenth of the 50 Hz control period"),
    "nmpc_peer": (">=", 10.0, "M14: 10x faster than do-mpc"),
    "nmpc_m14": ("<=", 0.45, "M14: acados pace, CPU time"),  # on the CPU median
    "nmpc_m14_p99": ("<=", 2.0, "M14, CPU time"),
    "plan": ("<=", 500.0, "planner.rfnn.time_budget, eq. 17"),
    "plan_m14": ("<=", 5.0, "M14: the three paper scenarios"),
    "plan_routed_m14": ("<=", 10.0, "M14: a BARN world"),
    "filter": ("<=", 2.0, "a tenth of the 50 Hz control period"),
    "rtf": (">=", 1.0, "real time"),
    "rtf_50hz": (">=", 20.0, "M14: the 50 Hz loop at 20x real time"),
    # issue M10: the distance field
    "field_steps": (">=", 1 / 1.5, "400 circles no more than 1.5x the time of 3"),  # ratio
    "plan_barn": ("<=", 20.0, "M10"),
    "astar_static": ("<=", 10.0, "M10"),
    "astar_barn": ("<=", 25.0, "M10"),
    "nmpc_boxes": ("<=", 1.5, "M10"),
    "nmpc_boxes_p99": ("<=", 10.0, "M10"),
}
RATIO_GOALS = ("field_steps", "nmpc_peer")
CPU_GOALS = ("nmpc_m14", "nmpc_m14_p99")  # the goal bounds the CPU time, not the wall time


def bench_row(
    name: str,
    unit: str,
    value: float,
    base_name: str,
    base: float,
    ratio: float,
    paper: str = "",
    goal: str | None = None,
    cpu: float | None = None,
    base_cpu: float | None = None,
) -> dict[str, Any]:
    """One row: wall-time medians (``value``, ``base``) and, where measured, the CPU-time
    medians beside them (``cpu``, ``base_cpu``: the process's CPU, which other work on a
    shared machine moves much less)."""
    row = {
        "row": name,
        "unit": unit,
        "median": float(value),
        "cpu_median": None if cpu is None else float(cpu),
        "baseline": base_name,
        "baseline_median": float(base),
        "baseline_cpu_median": None if base_cpu is None else float(base_cpu),
        "ratio": float(ratio),
        "paper": paper,
        "goal": None,
        "goal_met": None,
    }
    if goal is not None:
        op, bound, why = GOALS[goal]
        on_ratio = goal in RATIO_GOALS  # the goal bounds the ratio, not the time
        x = ratio if on_ratio else value
        if goal in CPU_GOALS and cpu is not None:
            x = cpu
        what = f"ratio {op} {bound:.3g}" if on_ratio else f"{op} {bound:.3g} {unit}"
        row["goal"] = f"{what} ({why})"
        row["goal_met"] = bool(x <= bound if op == "<=" else x >= bound)
    return row


def stat_row(
    name: str, stat: str, ms: dict[str, list], key: str, base_name: str, base: str, goal: str
) -> dict[str, Any]:
    """`bench_row` of a statistic ("median" or "p99") of per-solve times [ms]: ``ms[key]``
    (and ``ms["cpu_" + key]``, the CPU times; ``alone_x`` has ``alone_cpu_x``) against the
    baseline's ``ms[base]``."""

    def f(x: list) -> float:
        return float(np.median(x)) if stat == "median" else float(np.percentile(x, 99))

    def cpu(k: str) -> list:
        return ms[k.replace("alone_", "alone_cpu_")] if k.startswith("alone_") else ms[f"cpu_{k}"]

    value, base_value = f(ms[key]), f(ms[base])
    return bench_row(name, "ms", value, base_name, base_value, base_value / value, goal=goal,
                     cpu=f(cpu(key)), base_cpu=f(cpu(base)))  # fmt: skip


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

    say("NMPC solve vs plain Opti + ipopt, do-mpc")
    n = nmpc_solve_times(peers=True)
    med = {k: float(np.median(n["ms"][k])) for k in ("nmpc", "opti", "ipopt")}
    cpu = {k: float(np.median(n["ms"][f"cpu_{k}"])) for k in ("nmpc", "opti", "ipopt")}
    rows.append(
        bench_row(
            f"NMPC solve (nlpsol+{n['solver']}, N={n['horizon']})",
            "ms",
            med["nmpc"],
            "plain Opti + ipopt",
            med["opti"],
            med["opti"] / med["nmpc"],
            PAPER["nmpc"],
            goal="nmpc",
            cpu=cpu["nmpc"],
            base_cpu=cpu["opti"],
        )
    )
    rows.append(
        bench_row(
            "  NMPC solve, obstacle_rows = within_reach (no obstacle near: no obstacle rows)",
            "ms",
            float(np.median(n["ms"]["reach"])),
            "the NMPC solve above (every obstacle slot stated)",
            med["nmpc"],
            med["nmpc"] / float(np.median(n["ms"]["reach"])),
            cpu=float(np.median(n["ms"]["cpu_reach"])),
            base_cpu=cpu["nmpc"],
        )
    )
    du = n["ms"]["du_reach"]
    reach_note = (
        f"obstacle_rows = within_reach: the same first input to {max(du):.1e} (median "
        f"{np.median(du):.1e}) over {len(du)} solves, {n['failures']['reach']} failed"
    )
    rows.append(
        bench_row(
            "  same nlpsol with ipopt",
            "ms",
            med["ipopt"],
            "plain Opti + ipopt",
            med["opti"],
            med["opti"] / med["ipopt"],
            cpu=cpu["ipopt"],
            base_cpu=cpu["opti"],
        )
    )

    from mjnav.study.peers import acados_status

    notes = []
    ms = n["ms"]
    sqp_ms = ms["sqp"]
    rows.append(
        stat_row(
            "  NMPC solve, solver = sqp (the default: exact-Hessian SQP, numba's Riccati QPs), "
            "interleaved (each step's problem solved by the six solvers in turn)",
            "median", ms, "sqp", "the NMPC solve above (fatrop)", "nmpc", "nmpc_m14",
        )
    )  # fmt: skip
    rows.append(stat_row("  its p99 (solver = sqp)", "p99", ms, "sqp", "fatrop's p99", "nmpc",
                         "nmpc_m14_p99"))  # fmt: skip
    if ms[
        "alone_sqp"
    ]:  # the same problems replayed to each solver by itself (no other solver between)
        rows.append(
            stat_row(
                "  NMPC solve, solver = sqp, alone (the run's problems replayed in order, one "
                "solver after the other)",
                "median", ms, "alone_sqp", "fatrop, alone on the same replay", "alone_nmpc",
                "nmpc_m14",
            )
        )  # fmt: skip
        rows.append(stat_row("  its p99 (solver = sqp, alone)", "p99", ms, "alone_sqp",
                             "fatrop's p99, alone", "alone_nmpc", "nmpc_m14_p99"))  # fmt: skip
        if ms["alone_dompc"]:
            rows.append(stat_row("  NMPC solve, solver = sqp, alone", "median", ms, "alone_sqp",
                                 "do-mpc 5 make_step, alone on the same replay", "alone_dompc",
                                 "nmpc_peer"))  # fmt: skip
        du = ms["alone_du_sqp"]
        notes.append(
            "alone: each solver replays the run's problems by itself, warm from its own last "
            "solve; the interleaved rows solve each step's problem with six solvers in turn, "
            "each after the others have taken its caches. The replayed SQP's first input "
            f"against the interleaved SQP's: {max(du, default=0.0):.1e} at most over "
            f"{len(du)} solves"
        )
    du = ms["du_sqp"]
    notes.append(
        f"solver = sqp: the same first input as fatrop to {max(du):.1e} (median "
        f"{np.median(du):.1e}) over {len(du)} solves; {n['handed_over']} of {len(sqp_ms)} "
        f"handed over to fatrop; {n['failures']['sqp']} failed"
    )
    if n["dompc"]:
        peer = "do-mpc 5 make_step (the same OCP, ipopt)"
        rows.append(stat_row("  NMPC solve (the same)", "median", ms, "nmpc", peer, "dompc",
                             "nmpc_peer"))  # fmt: skip
        rows.append(stat_row("  NMPC solve, solver = sqp", "median", ms, "sqp", peer, "dompc",
                             "nmpc_peer"))  # fmt: skip
        du = n["ms"]["du_dompc"]
        notes.append(
            f"do-mpc: the same first input to {max(du):.1e} (median {np.median(du):.1e}) over "
            f"{len(du)} solves, {n['failures']['dompc']} failed"
        )
    else:
        notes.append("do-mpc: not installed (pip install 'mjnav[peers]'): no row")
    notes.append(f"acados: {acados_status()}: no row")
    notes.append(reach_note)

    say("planners: RFNN, OPTI, A*")
    from mjnav.planning.opti import OptiPlanner

    for name in ("paper-static", "paper-dynamic", "paper-indoor"):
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
        first = f"RFNN plan, {name}"
        if o["ok"]:
            rows.append(
                bench_row(
                    first,
                    "ms",
                    1e3 * r["time"],
                    "OPTI",
                    1e3 * o["time"],
                    o["time"] / r["time"],
                    paper,
                    goal="plan",
                    cpu=1e3 * r["cpu"],
                    base_cpu=1e3 * o["cpu"],
                )
            )
            rows.append(
                bench_row(
                    f"  {first}",
                    "ms",
                    1e3 * r["time"],
                    "OPTI's NLP alone (its A* warm start's time taken off)",
                    1e3 * (o["time"] - a["time"]),
                    (o["time"] - a["time"]) / r["time"],
                    cpu=1e3 * r["cpu"],
                    base_cpu=1e3 * (o["cpu"] - a["cpu"]),
                )
            )
        else:  # (paper-indoor: OPTI's NLP is infeasible from the start among the boxes)
            notes.append(f"OPTI on {name}: no plan ({o['error']}): no OPTI row")
        rows.append(
            bench_row(
                f"  {first}" if o["ok"] else first,
                "ms",
                1e3 * r["time"],
                "A*",
                1e3 * a["time"],
                a["time"] / r["time"],
                cpu=1e3 * r["cpu"],
                base_cpu=1e3 * a["cpu"],
                goal="plan_m14",
            )
        )

    say("the distance field: rollout steps, RFNN and A* in clutter, NMPC among boxes")
    import dataclasses

    from mjnav.scenarios.clutter import barn_like_field

    lookups = field_query_times()
    rows.append(
        bench_row(
            "field lookups of a rollout step, 400 circles",
            "us",
            lookups["wall"][400],
            "the same, 3 circles",
            lookups["wall"][3],
            lookups["wall"][3] / lookups["wall"][400],
            goal="field_steps",
            cpu=lookups["cpu"][400],
            base_cpu=lookups["cpu"][3],
        )
    )
    steps = rollout_step_times(repeats=max(3, repeats // 2))
    rows.append(
        bench_row(
            "  RFNN rollout step (all of it), 400 circles",
            "ms",
            steps["wall"][400],
            "the same, 3 circles",
            steps["wall"][3],
            steps["wall"][3] / steps["wall"][400],
            cpu=steps["cpu"][400],
            base_cpu=steps["cpu"][3],
        )
    )
    barn = barn_like_field(np.random.default_rng(0))
    rf, astar = planners(barn, 0)
    rf.cfg = dataclasses.replace(rf.cfg, time_budget=60.0)
    from mjnav.planning.route import RoutedPlanner  # M11: the RFNN toward the route's sub-goal

    a = astar_times(barn, repeats)
    routed = RoutedPlanner(rf, astar, rf.cfg, barn.robot, barn.sensing.max_range)
    for label, planner in (
        (f"RFNN plan, BARN-like ({len(barn.world.obstacles)} cylinders)", rf),
        ("RFNN plan on the route (M11: A* route + sub-goal + RFNN), BARN-like", routed),
    ):
        plan_stats(planner, barn, 1)  # compile and warm up
        st = plan_stats(planner, barn, repeats)
        ms = 1e3 * st["time"]
        rows.append(
            bench_row(
                label,
                "ms",
                ms,
                "A*",
                a["ms"],
                a["ms"] / ms,
                goal="plan_barn" if planner is rf else "plan_routed_m14",
                cpu=1e3 * st["cpu"],
                base_cpu=a["cpu_ms"],
            )
        )
    for name, cfg in (("paper-static", load_config("paper-static")), ("BARN-like", barn)):
        t = a if cfg is barn else astar_times(cfg, repeats)
        rows.append(
            bench_row(
                f"A* plan, {name}",
                "ms",
                t["ms"],
                "heapq A* + Python shortcut",
                t["reference_ms"],
                t["reference_ms"] / t["ms"],
                goal="astar_static" if cfg is not barn else "astar_barn",
                cpu=t["cpu_ms"],
                base_cpu=t["reference_cpu_ms"],
            )
        )
    box = nmpc_solve_times("paper-indoor")
    b = {k: box["ms"][k] for k in ("sqp", "nmpc", "opti", "cpu_sqp", "cpu_nmpc", "cpu_opti")}
    for label, key, q, goal in (
        (
            "NMPC solve, paper-indoor (boxes, walls: field half-planes), sqp",
            "sqp",
            50,
            "nmpc_boxes",
        ),
        ("  its p99", "sqp", 99, "nmpc_boxes_p99"),
        ("  the same with fatrop", "nmpc", 50, "nmpc_boxes"),
    ):
        base = "plain Opti + ipopt" + (" p99" if q == 99 else "")
        rows.append(
            bench_row(
                label,
                "ms",
                float(np.percentile(b[key], q)),
                base,
                float(np.percentile(b["opti"], q)),
                float(np.percentile(b["opti"], q) / np.percentile(b[key], q)),
                goal=goal,
                cpu=float(np.percentile(b[f"cpu_{key}"], q)),
                base_cpu=float(np.percentile(b["cpu_opti"], q)),
            )
        )

    say("LIDAR scan and particle filter")
    s = sensing_times(repeats=sensing_repeats)
    scan, loop, pf, raw = (
        float(np.median(s[k])) for k in ("scan_ms", "ray_loop_ms", "filter_ms", "multiray_ms")
    )
    c = {k: float(np.median(v)) for k, v in s["cpu_ms"].items()}
    rows.append(
        bench_row(
            f"LIDAR scan ({s['rays']} rays, mj_multiRay)",
            "ms",
            scan,
            "Python loop of mj_ray (positional arguments)",
            loop,
            loop / scan,
            cpu=c["scan"],
            base_cpu=c["loop"],
        )
    )
    rows.append(
        bench_row(
            "  LIDAR scan, all of it (noise, dropout, the scan record)",
            "ms",
            scan,
            "one raw mj_multiRay call",
            raw,
            raw / scan,
            cpu=c["scan"],
            base_cpu=c["raw"],
        )
    )
    period_ms = 1e3 * s["cfg"].loop.control_period
    rows.append(
        bench_row(
            "particle filter update (1000 x 60 beams)",
            "ms",
            pf,
            "control period",
            period_ms,
            period_ms / pf,
            goal="filter",
            cpu=c["filter"],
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
    for label, plant in (("MuJoCo", "mujoco"), ("  kinematic", "kinematic")):
        step = float(np.median(loops[plant, "truth"]["step_ms_runs"]))
        rows.append(
            bench_row(
                f"{label} plant step (one {period_ms / 1e3:g} s control period)",
                "ms",
                step,
                "real time (control period)",
                period_ms,
                period_ms / step,
                cpu=float(np.median(loops[plant, "truth"]["step_cpu_ms_runs"])),
            )
        )
    for (plant, sensing), r in loops.items():
        rtf = float(np.median(r["rtf_runs"]))
        rows.append(
            bench_row(
                f"loop RTF, {plant} + {sensing} (RFNN + NMPC)",
                "x",
                rtf,
                "real time",
                1.0,
                rtf,
                PAPER["loop"] if plant == "kinematic" else "",
                goal="rtf",
                cpu=float(np.median(r["cpu_rtf_runs"])),
            )
        )
    # M14: the loop with fatrop (the default before M14), and at 50 Hz with either solver
    fatrop_on = ('tracker.nmpc.solver="fatrop"',)
    slow = loop_rtf("paper-static", "mujoco", seed_list, "d1", "rfnn", "nmpc", "lidar", fatrop_on)
    base = float(np.median(loops["mujoco", "lidar"]["rtf_runs"]))
    rtf = float(np.median(slow["rtf_runs"]))
    rows.append(
        bench_row(
            "  loop RTF, mujoco + lidar, solver = fatrop",
            "x",
            rtf,
            "the same loop with the SQP (the default, the row above)",
            base,
            rtf / base,
            goal="rtf",
            cpu=float(np.median(slow["cpu_rtf_runs"])),
        )
    )
    say("whole loop at 50 Hz: MuJoCo + LIDAR, sqp and fatrop")
    at_50 = ("loop.control_period=0.02",)
    fast50 = loop_rtf("paper-static", "mujoco", seed_list[:2], "d1", "rfnn", "nmpc", "lidar", at_50)
    slow50 = loop_rtf(
        "paper-static", "mujoco", seed_list[:2], "d1", "rfnn", "nmpc", "lidar", at_50 + fatrop_on
    )
    for label, r in (("loop RTF at 50 Hz, mujoco + lidar (sqp, the default)", fast50),
                     ("  loop RTF at 50 Hz, mujoco + lidar, solver = fatrop", slow50)):  # fmt: skip
        rtf = float(np.median(r["rtf_runs"]))
        cpu_rtf = float(np.median(r["cpu_rtf_runs"]))
        rows.append(bench_row(label, "x", rtf, "real time", 1.0, rtf, goal="rtf_50hz", cpu=cpu_rtf))
    notes.append(
        f"50 Hz loops: {len(seed_list[:2])} seeds each, reached {fast50['reached']:.0%} (sqp), "
        f"{slow50['reached']:.0%} (fatrop); M14 asks 20x on one core (`taskset -c 0`): this bench "
        "runs on every core (the RFNN plans its starts on two threads)"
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
        "notes": notes,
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
        "(x times faster; RTF rows: x real time); goals: what the tests leave to this bench",
        "",
        "| row | mjnav wall | mjnav CPU | baseline | baseline wall | baseline CPU | ratio (wall) "
        "| paper | goal |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        goal = "-"
        if r.get("goal"):
            goal = f"{r['goal']}: {'met' if r['goal_met'] else 'MISSED'}"

        def cpu(v, unit=r["unit"]):
            return "-" if v is None else f"{v:.3f} {unit}"

        name = r["row"].strip()
        if r["row"].startswith(" "):  # belongs to the row above (another baseline, a variant)
            name = f"↳ {name}"
        lines.append(
            f"| {name} | {r['median']:.3f} {r['unit']} | {cpu(r.get('cpu_median'))} "
            f"| {r['baseline']} | {r['baseline_median']:.3f} {r['unit']} | "
            f"{cpu(r.get('baseline_cpu_median'))} | {r['ratio']:.1f}x | {r['paper']} | {goal} |"
        )
    lines.append("")
    lines.extend(f"- {note}" for note in result.get("notes", []))
    lines.append(f"took {result['seconds']:.0f} s")
    return "\n".join(lines) + "\n"


def print_table(path: Any) -> int:
    """Print `format_bench` of the JSON that ``mjnav bench --json`` wrote to ``path`` (the
    README's table is made so); a file that is not one says so (exit 2)."""
    import json
    import sys
    from pathlib import Path

    try:
        result = json.loads(Path(path).read_text(encoding="utf-8"))
        text = format_bench(result)
    except OSError as exc:
        print(f"mjnav bench: {path}: {exc.strerror}", file=sys.stderr)
        return 2
    except (ValueError, KeyError, TypeError, IndexError) as exc:
        what = f"no field {exc}" if isinstance(exc, KeyError) else str(exc).splitlines()[0]
        print(f"mjnav bench: {path}: not the output of `mjnav bench --json` ({what})",
              file=sys.stderr)  # fmt: skip
        return 2
    print(text, end="")
    return 0


def main(args: Any) -> int:
    """``mjnav bench [--json]``; ``--table FILE``: the table of a saved ``--json`` output."""
    import json
    import sys

    from mjnav.record import to_jsonable

    if getattr(args, "table", None) is not None:
        return print_table(args.table)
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
