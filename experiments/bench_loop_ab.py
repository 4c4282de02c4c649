"""The whole loop's real-time factor for two checkouts, interleaved on one core: M14's commands.

    python experiments/bench_loop_ab.py OLD_CHECKOUT NEW_CHECKOUT [--pairs 5] [--core 0]
        [--runs 50hz,10hz,ctl,step,first] [--json]

Each pair runs every command once with ``PYTHONPATH`` set to the old checkout and once with
it set to the new one (old first in odd pairs, new first in even ones, so that a machine
getting slower or faster over the series does not favour one), pinned to one core
(``os.sched_setaffinity``, as ``taskset -c CORE``), so both versions meet the same machine;
``--pairs`` such pairs. The commands are M14's (issue #17), each ``mjnav run ... --no-video``
into a temporary directory:

- ``50hz``: ``paper-static --plant mujoco --sensing lidar --set loop.control_period=0.02``,
  the real-time factor (simulated over wall time of the loop, ``summary.json``);
- ``10hz``: the same at the default 0.1 s period;
- ``ctl``: ``paper-static --plant kinematic``, the tracker's ``control_time_ms_p50``;
- ``step``: the 50 Hz run's loop in one process, four episodes, each with its run record: the
  best episode's wall time per control step [ms]. The best of four leaves out the bursts of a
  shared machine that a single run takes in: the figure that resolves a change of a few
  percent.
- ``first``: the first of those episodes alone [ms per step]: what a fresh process pays once
  (a kernel compiled or loaded inside the run, a cache built at the first plan), which the
  best of four leaves out.

A first run of each command per checkout is not counted (numba's caches). It prints each run,
then per command the median and range of each version and the ratio of the medians (new over
old for a real-time factor, old over new for a time: above 1 is faster), with the load average
before and after. A shared machine moves these figures by 10-20% within minutes: compare
medians of several pairs, never single runs; a change of a few percent needs many pairs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

_LIDAR = ["paper-static", "--plant", "mujoco", "--sensing", "lidar"]
COMMANDS = {
    "50hz": ([*_LIDAR, "--set", "loop.control_period=0.02"], "rtf"),
    "10hz": (_LIDAR, "rtf"),
    "ctl": (["paper-static", "--plant", "kinematic"], "control_time_ms_p50"),
    "step": ([], "step_ms"),
    "first": ([], "first_ms"),
}
EPISODES = 4  # ``step``: episodes in one process


def _steps() -> None:
    """(In the child of ``step`` and ``first``.) The best of `EPISODES` 50 Hz episodes' wall ms
    per step, and the first episode's."""
    from mjnav.build import build_navigator
    from mjnav.config import load_config
    from mjnav.loop import run_episode
    from mjnav.record import RunRecord

    cfg = load_config(_LIDAR[0], ['plant.kind="mujoco"', 'sensing.kind="lidar"',
                                  "loop.control_period=0.02"])  # fmt: skip
    per_step = []
    with tempfile.TemporaryDirectory() as out:
        for _ in range(EPISODES):
            ep = run_episode(cfg, build_navigator(cfg, 0), RunRecord(Path(out), cfg, 0))
            per_step.append(1e3 * ep.wall_time_s / len(ep.times))
    print(json.dumps({"step_ms": min(per_step), "first_ms": per_step[0]}))


def run_once(
    checkout: str, args: list[str], figure: str, core: int, steps: dict | None = None
) -> float:
    """One ``mjnav run`` of ``checkout`` on ``core``: the real-time factor or the tracker's
    median step time [ms] of its summary (``step``, ``first``: the loop's best and first
    episode's time per step [ms], from one child process: ``steps`` keeps its figures for
    the other of the two)."""
    env = {**os.environ, "PYTHONPATH": os.path.abspath(checkout)}
    env.setdefault("MUJOCO_GL", "egl")
    pin = {"preexec_fn": lambda: os.sched_setaffinity(0, {core})}
    if figure in ("step_ms", "first_ms"):
        if not steps:
            cmd = [sys.executable, os.path.abspath(__file__), "--_steps"]
            out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True, **pin)
            figures = json.loads(out.stdout.strip().splitlines()[-1])
            if steps is None:
                return figures[figure]
            steps.update(figures)
        return steps[figure]
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "mjnav", "run", *args, "--no-video", "--no-plot",
               "--out", str(Path(out) / "run")]  # fmt: skip
        subprocess.run(cmd, env=env, check=True, capture_output=True, text=True, **pin)
        agg = json.loads((Path(out) / "run" / "summary.json").read_text())["aggregate"]
    if figure == "rtf":
        return agg["sim_time_s_mean"] / agg["wall_time_s_mean"]
    return agg["control_time_ms_p50_mean"]


def main() -> None:
    if sys.argv[1:] == ["--_steps"]:
        return _steps()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", help="the checkout to compare against (a directory holding mjnav/)")
    ap.add_argument("new")
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--core", type=int, default=0)
    ap.add_argument("--runs", default="50hz,10hz,ctl,step,first",
                    help=f"of {', '.join(COMMANDS)}")  # fmt: skip
    ap.add_argument("--json", action="store_true", help="also print the figures as JSON")
    args = ap.parse_args()
    names = [n.strip() for n in args.runs.split(",") if n.strip()]
    bad = [n for n in names if n not in COMMANDS]
    if bad:
        ap.error(f"--runs: unknown {', '.join(bad)}; allowed: {', '.join(COMMANDS)}")
    for src in (args.old, args.new):
        if not (Path(src) / "mjnav" / "__init__.py").is_file():
            ap.error(f"{src}: not a checkout of mjnav (no mjnav/__init__.py)")
    for src in (args.old, args.new):  # numba's caches compiled or loaded once, not timed
        steps: dict[str, float] = {}
        for n in names:
            run_once(src, *COMMANDS[n], args.core, steps)
    load0 = os.getloadavg()
    got: dict[str, dict[str, list[float]]] = {n: {"old": [], "new": []} for n in names}
    for k in range(args.pairs):
        order = (("old", args.old), ("new", args.new))
        for side, src in order if k % 2 == 0 else order[::-1]:  # ABBA: a drift hits both
            steps = {}  # (``step`` and ``first`` of one child)
            for n in names:
                cmd, figure = COMMANDS[n]
                value = run_once(src, cmd, figure, args.core, steps)
                got[n][side].append(value)
                print(f"pair {k + 1} {side:3s} {n:4s} {value:.3f}", flush=True)
    load1 = os.getloadavg()
    print(f"load average before {load0[0]:.2f}, after {load1[0]:.2f}; core {args.core}")
    summary = {}
    for n in names:
        old, new = (np.median(got[n][s]) for s in ("old", "new"))
        rtf = COMMANDS[n][1] == "rtf"
        ratio = new / old if rtf else old / new
        unit = "x real time" if rtf else "ms"
        print(f"{n}: old {old:.3f} ({min(got[n]['old']):.3f}-{max(got[n]['old']):.3f}), new "
              f"{new:.3f} ({min(got[n]['new']):.3f}-{max(got[n]['new']):.3f}) {unit}, median "
              f"over {args.pairs} pairs; new {ratio:.2f}x as fast")  # fmt: skip
        summary[n] = {**got[n], "median_old": float(old), "median_new": float(new),
                      "speedup": float(ratio)}  # fmt: skip
    if args.json:
        print(json.dumps({"pairs": args.pairs, "core": args.core, "load": [load0, load1],
                          "runs": summary}))  # fmt: skip


if __name__ == "__main__":
    main()
