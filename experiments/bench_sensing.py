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
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from mjnav.build import build_lidar_sensing, component_rngs
from mjnav.config import load_config
from mjnav.disturbance import Disturbance
from mjnav.plants.mujoco import MujocoPlant
from mjnav.world import World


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
    cfg = load_config(
        a.scenario,
        [
            "sensing.kind=lidar",
            "plant.kind=mujoco",
            f"sensing.localization.particles_max={a.particles}",
            f"sensing.localization.particles_min={min(a.particles, 200)}",
            f"sensing.localization.beams={a.beams}",
        ],
    )
    plant = MujocoPlant(cfg, Disturbance(cfg.disturbance, np.random.default_rng(0)))
    sensing = build_lidar_sensing(cfg, World(cfg.world), plant, component_rngs(0)["sensing"])
    plant.reset(np.asarray(cfg.world.start, float))
    scan_ms, filter_ms = [], []
    for k in range(a.repeats):
        sensing.lidar.reset()
        tic = time.perf_counter()
        scan = sensing.lidar.scan(0.0)
        scan_ms.append(1e3 * (time.perf_counter() - tic))
        pf = sensing.pf
        pf.init_gaussian(np.asarray(cfg.world.start, float), (0.3, 0.3, 0.2))
        pf.weights = np.full(len(pf.weights), 1.0 / len(pf.weights))
        tic = time.perf_counter()
        pf.predict(0.05, 0.01)
        pf.update(scan)
        filter_ms.append(1e3 * (time.perf_counter() - tic))
        if k == 0 and not pf.health.resampled:
            raise SystemExit("the benchmark expects a resampling every repeat")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    n = cfg.sensing.lidar.beams
    for name, ms in (
        (f"scan ({n} rays)", scan_ms),
        (f"filter ({a.particles} x {a.beams})", filter_ms),
    ):
        print(f"{name:28s} median {np.median(ms):6.3f} ms   p90 {np.percentile(ms, 90):6.3f} ms")
    print(f"load average {load:.2f}")


if __name__ == "__main__":
    main()
