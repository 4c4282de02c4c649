"""Real-time factor of the navigation loop on the MuJoCo plant, beside the kinematic plant's.

    python experiments/bench_mujoco.py [--scenario paper-static] [--seeds 3] [--cpu 0]

Runs the whole loop (truth sensing, the default navigator: RFNN + tube NMPC; ``--planner``
and ``--tracker`` pick others) on one core (the process
is pinned with ``sched_setaffinity``; ``OMP_NUM_THREADS=1``), no run records, no video, and
prints simulated time / wall time for each plant, in the same process and the same run, and
how much of the wall time the plant's ``step`` took. The machine may be shared: the load
average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from mjnav.study.measure import loop_rtf


def bench(scenario, plant, seeds, disturbance, planner, tracker):
    return loop_rtf(scenario, plant, seeds, disturbance, planner, tracker)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-static")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--disturbance", default="d1")
    p.add_argument("--cpu", type=int, default=0, help="core to pin to (-1: no pinning)")
    p.add_argument("--planner", default="rfnn")
    p.add_argument("--tracker", default="nmpc")
    args = p.parse_args()
    if args.cpu >= 0 and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.cpu})
    seeds = list(range(args.seeds))
    nav = (args.planner, args.tracker)
    bench(args.scenario, "mujoco", seeds[:1], args.disturbance, *nav)  # warm-up: imports, caches
    load = os.getloadavg()
    print(
        f"{args.scenario}, {args.planner} + {args.tracker}, truth sensing, {args.disturbance}, "
        f"seeds 0..{seeds[-1]}, "
        f"one core (affinity {sorted(os.sched_getaffinity(0))}), "
        f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )
    print(
        f"{'plant':10s} {'sim[s]':>8s} {'wall[s]':>8s} {'RTF':>7s} {'plant RTF':>10s} "
        f"{'plant share':>12s} {'reached':>8s}"
    )
    results = {}
    for plant in ("mujoco", "kinematic"):
        r = results[plant] = bench(args.scenario, plant, seeds, args.disturbance, *nav)
        print(
            f"{plant:10s} {r['sim_s']:8.1f} {r['wall_s']:8.2f} {r['rtf']:7.1f} "
            f"{r['plant_rtf']:10.1f} {100 * r['plant_share']:11.0f}% {r['reached']:8.2f}"
        )
    ratio = results["kinematic"]["rtf"] / results["mujoco"]["rtf"]
    print(
        f"the MuJoCo loop runs {results['mujoco']['rtf']:.1f}x real time; "
        f"the kinematic loop is {ratio:.1f}x faster still"
    )


if __name__ == "__main__":
    main()
