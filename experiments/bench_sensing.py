"""Scan time and particle-filter update time of ``--sensing lidar`` (issue M5).

    python experiments/bench_sensing.py [--scenario paper-indoor] [--particles 1000]
                                        [--beams 60] [--repeats 200] [--cpu 0]

Casts the LIDAR (``mj_multiRay``, ``sensing.lidar.beams`` rays) from the start pose of the
scenario's MuJoCo world, then times one filter step (odometry prediction + likelihood-field
weighting of ``--beams`` beams + resampling, forced every repeat) for ``--particles`` particles
spread over +-0.3 m, +-0.2 rad. One core (``sched_setaffinity``); the machine may be shared:
the load average is printed with the figures. Prints median and 90th percentile [ms].
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from mjnav.study.measure import sensing_times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-indoor")
    p.add_argument("--particles", type=int, default=1000)
    p.add_argument("--beams", type=int, default=60)
    p.add_argument("--repeats", type=int, default=200)
    p.add_argument("--cpu", type=int, default=0, help="core to pin to (-1: no pinning)")
    a = p.parse_args()
    if a.cpu >= 0 and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {a.cpu})
    r = sensing_times(a.scenario, a.particles, a.beams, a.repeats)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    for name, ms in (
        (f"scan ({r['rays']} rays)", r["scan_ms"]),
        (f"scan as a mj_ray loop ({r['rays']} rays)", r["ray_loop_ms"]),
        (f"filter ({a.particles} x {a.beams})", r["filter_ms"]),
    ):
        print(f"{name:36s} median {np.median(ms):6.3f} ms   p90 {np.percentile(ms, 90):6.3f} ms")
    print(f"load average {load:.2f}")


if __name__ == "__main__":
    main()
