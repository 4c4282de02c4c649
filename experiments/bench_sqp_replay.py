"""The NMPC's solve time on the problems of one run, replayed: two versions of the solver on
the same work.

    python experiments/bench_sqp_replay.py capture PROBLEMS.npz [--scenario paper-static]
        [--plant kinematic] [--disturbance d1] [--seed 0] [--set K=V ...]
    python experiments/bench_sqp_replay.py time PROBLEMS.npz [--replays 5] [--json]
    python experiments/bench_sqp_replay.py compare PROBLEMS.npz OLD_CHECKOUT NEW_CHECKOUT
        [--pairs 3] [--replays 5]

``capture`` runs the scenario with the configured tracker and keeps every problem its NMPC
solved (parameters and initial guess, in order). ``time`` replays them, in order, to a fresh
`NMPCProblem` of the same configuration (a warm-started solver depends on the solves before,
as in the run), ``--replays`` times, and keeps each solve's best CPU time
(`time.process_time`) and wall time over the replays. ``compare`` runs ``time`` in a
subprocess for each checkout in turn (``PYTHONPATH`` set to it), ``--pairs`` times
interleaved, so both versions meet the same machine, and prints each one's figures, the ratio
old / new of the mean and the median, and how far the first inputs of the two versions'
solves lie apart. The machine may be shared: the load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np


def capture(args: argparse.Namespace) -> None:
    from mjnav.build import build_navigator
    from mjnav.config import load_config
    from mjnav.loop import run_episode

    overrides = [
        f'plant.kind="{args.plant}"',
        f'disturbance.model="{args.disturbance}"',
        *args.overrides,
    ]
    cfg = load_config(args.scenario, overrides)
    nav = build_navigator(cfg, args.seed)
    problem = nav.tracker.problem
    solve, params, guesses = problem.solve, [], []

    def keep(p: np.ndarray, guess: np.ndarray):  # the tracker's own solve, its inputs kept
        params.append(np.array(p, dtype=float, copy=True))
        guesses.append(np.array(guess, dtype=float, copy=True))
        return solve(p, guess)

    problem.solve = keep
    ep = run_episode(cfg, nav)
    np.savez(
        args.problems,
        p=np.array(params),
        guess=np.array(guesses),
        scenario=args.scenario,
        overrides=np.array(overrides),
        seed=args.seed,
    )
    print(f"{len(params)} problems of {args.scenario} ({', '.join(overrides)}), seed "
          f"{args.seed}, outcome {ep.outcome}, into {args.problems}")  # fmt: skip


def replay(path: str, replays: int) -> dict:
    from mjnav.build import build_navigator
    from mjnav.config import load_config
    from mjnav.control.nmpc import NMPCProblem

    data = np.load(path)
    cfg = load_config(str(data["scenario"]), [str(o) for o in data["overrides"]])
    dt = build_navigator(cfg, int(data["seed"])).tracker.problem.dt
    params, guesses = data["p"], data["guess"]
    cpu = np.full(len(params), np.inf)
    wall = np.full(len(params), np.inf)
    first = np.zeros((len(params), 2))
    statuses: set[str] = set()
    for _ in range(replays):
        problem = NMPCProblem(cfg.tracker.nmpc, cfg.robot, dt)  # fresh: no warm start yet
        for i, (p, guess) in enumerate(zip(params, guesses, strict=True)):
            c0, w0 = time.process_time(), time.perf_counter()
            sol = problem.solve(p, guess)
            w1, c1 = time.perf_counter(), time.process_time()
            cpu[i], wall[i] = min(cpu[i], c1 - c0), min(wall[i], w1 - w0)
            first[i] = sol.inputs[0]
            statuses.add(sol.status)
    return {
        "solver": problem.solver_name,
        "problems": len(params),
        "cpu_ms": (1e3 * cpu).tolist(),
        "wall_ms": (1e3 * wall).tolist(),
        "first_input": first.tolist(),
        "statuses": sorted(statuses),
        "load": list(os.getloadavg()),
    }


def _line(label: str, r: dict) -> str:
    cpu = np.asarray(r["cpu_ms"])
    return (f"{label}: {r['solver']}, {r['problems']} problems, CPU mean {cpu.mean():.3f} ms, "
            f"median {np.median(cpu):.3f} ms, p99 {np.percentile(cpu, 99):.3f} ms; "
            f"statuses {', '.join(r['statuses'])}; load {r['load'][0]:.2f}")  # fmt: skip


def time_cmd(args: argparse.Namespace) -> None:
    r = replay(args.problems, args.replays)
    print(json.dumps(r) if args.json else _line("this checkout", r))


def compare(args: argparse.Namespace) -> None:
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    for _ in range(args.pairs):
        for name, src in (("old", args.old), ("new", args.new)):
            env = {**os.environ, "PYTHONPATH": os.path.abspath(src)}
            cmd = [sys.executable, os.path.abspath(__file__), "time", args.problems,
                   "--replays", str(args.replays), "--json"]  # fmt: skip
            out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
            runs[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(_line(f"{name} ({src})", runs[name][-1]))
    mean = {k: float(np.median([np.mean(r["cpu_ms"]) for r in v])) for k, v in runs.items()}
    med = {k: float(np.median([np.median(r["cpu_ms"]) for r in v])) for k, v in runs.items()}
    apart = max(
        float(np.max(np.abs(np.subtract(a["first_input"], b["first_input"]))))
        for a in runs["old"]
        for b in runs["new"]
    )
    print(f"over {args.pairs} interleaved pairs: CPU mean old {mean['old']:.3f} ms, new "
          f"{mean['new']:.3f} ms: {mean['old'] / mean['new']:.2f}x; median old "
          f"{med['old']:.3f} ms, new {med['new']:.3f} ms: {med['old'] / med['new']:.2f}x; "
          f"first inputs at most {apart:.1e} apart")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("capture", help="run a scenario and keep its NMPC problems")
    c.add_argument("problems")
    c.add_argument("--scenario", default="paper-static")
    c.add_argument("--plant", default="kinematic")
    c.add_argument("--disturbance", default="d1")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--set", dest="overrides", action="append", default=[], metavar="K=V")
    t = sub.add_parser("time", help="replay the problems to this checkout's NMPC")
    t.add_argument("problems")
    t.add_argument("--replays", type=int, default=5)
    t.add_argument("--json", action="store_true")
    m = sub.add_parser("compare", help="time two checkouts on the problems, interleaved")
    m.add_argument("problems")
    m.add_argument("old")
    m.add_argument("new")
    m.add_argument("--pairs", type=int, default=3)
    m.add_argument("--replays", type=int, default=5)
    args = ap.parse_args()
    {"capture": capture, "time": time_cmd, "compare": compare}[args.cmd](args)


if __name__ == "__main__":
    main()
