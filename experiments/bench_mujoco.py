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
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

from mjnav.build import build_navigator
from mjnav.config import load_config
from mjnav.loop import run_episode


class TimedPlant:
    """A plant wrapper that adds up the wall time spent in ``step``."""

    def __init__(self, plant) -> None:
        self.plant, self.dt, self.seconds = plant, plant.dt, 0.0

    def reset(self, pose):
        return self.plant.reset(pose)

    def step(self, u, brake=False):
        tic = time.perf_counter()
        state = self.plant.step(u, brake)
        self.seconds += time.perf_counter() - tic
        return state

    def close(self) -> None:
        self.plant.close()


def bench(
    scenario: str, plant: str, seeds: list[int], disturbance: str, planner: str, tracker: str
) -> dict[str, float]:
    cfg = load_config(
        scenario,
        [
            f'plant.kind="{plant}"',
            f'disturbance.model="{disturbance}"',
            f'planner.kind="{planner}"',
            f'tracker.kind="{tracker}"',
        ],
    )
    sim = wall = in_plant = 0.0
    outcomes = []
    for seed in seeds:
        nav = build_navigator(cfg, seed)  # building the world is not timed
        timed = TimedPlant(nav.plant)
        nav.plant = timed
        tic = time.perf_counter()
        ep = run_episode(cfg, nav)
        wall += time.perf_counter() - tic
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
    }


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
