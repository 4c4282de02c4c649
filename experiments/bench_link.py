"""Command period and jitter at both ends of the serial link, and what corruption costs (M7).

    python experiments/bench_link.py [--duration 60] [--corrupt 0.0] [--fec 24]

Starts the vehicle emulator (``mjnav vehicle-sim``) on a pty, drives the vehicle for
``--duration`` s through `mjnav.plants.serial.SerialPlant` at the loop's control period with a
slowly turning command, and prints what both ends measured (the same numbers a run writes to
``result.json["link"]``): the mean command period and the 99th percentile of
|period - 20 ms| at the host (send times) and at the vehicle (arrival times, over the last
minute), the round trip, frames, rejects and what the FEC repaired, then each timing figure
beside its goal (period 20 +- 0.2 ms, p99 jitter under 2 ms at both ends, no watchdog trip).
``--corrupt P`` replaces each byte with probability P in both directions (at the emulator).
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from mjnav.build import build_plant
from mjnav.config import load_config
from mjnav.disturbance import Disturbance
from mjnav.errors import UserError


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="[s] how long to drive")
    ap.add_argument("--corrupt", type=float, default=0.0, help="[-] byte corruption rate")
    ap.add_argument("--fec", type=int, default=24, help="[bytes] Reed-Solomon parity (0: none)")
    a = ap.parse_args()
    cfg = load_config(
        "paper-static",
        [
            'plant.kind="serial"',
            f"plant.serial.fec={a.fec}",
            f"plant.serial.emulator_corrupt={a.corrupt}",
        ],
    )
    plant = build_plant(cfg, Disturbance(cfg.disturbance, np.random.default_rng(0)))
    try:
        try:
            plant.reset(np.zeros(3))
        except UserError as exc:
            raise SystemExit(f"bench_link: {exc}") from None
        t0 = time.monotonic()
        while time.monotonic() - t0 < a.duration:
            plant.step(np.array([0.2, 0.3 * math.sin(0.5 * (time.monotonic() - t0))]))
        s = plant.link_summary()
    finally:
        plant.close()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{a.duration:g} s over a pty, corrupt {a.corrupt:g}, fec {a.fec}, load {load:.2f}")
    lines = [
        f"  host    period {s['host_period_mean_ms']:.3f} ms, p99 jitter "
        f"{s['host_period_p99_jitter_ms']:.3f} ms, {s['commands_sent']} commands",
        f"  vehicle period {s['vehicle_period_mean_ms']:.3f} ms, p99 jitter "
        f"{s['vehicle_period_p99_jitter_ms']:.3f} ms, {s['vehicle_frames']} frames, "
        f"{s['vehicle_rejects']} rejects, {s['vehicle_watchdog_trips']} watchdog trips",
        f"  round trip mean {s['rtt_mean_ms']:.2f} ms, p99 {s['rtt_p99_ms']:.2f} ms",
        f"  host received {s['frames']} frames; rejects crc {s['crc_rejects']}, framing "
        f"{s['framing_rejects']}; FEC corrected {s['fec_corrected']}, recovered "
        f"{s['fec_recovered']}; faults {s['faults']}",
    ]
    print("\n".join(lines))
    # the tight figures the test suite leaves to this bench (its real-time tests check them
    # on an idle machine; the default suite only that the period is met on average)
    goals = [
        ("host period", s["host_period_mean_ms"], 19.8, 20.2, "ms"),
        ("host p99 jitter", s["host_period_p99_jitter_ms"], 0.0, 2.0, "ms"),
        ("vehicle period", s["vehicle_period_mean_ms"], 19.8, 20.2, "ms"),
        ("vehicle p99 jitter", s["vehicle_period_p99_jitter_ms"], 0.0, 2.0, "ms"),
        ("watchdog trips", s["vehicle_watchdog_trips"], 0, 0, ""),
    ]
    print("goals:")
    for name, value, lo, hi, unit in goals:
        ok = lo <= value <= hi
        span = f"{lo:g}-{hi:g} {unit}" if lo != hi else f"{hi:g}"
        shown = f"{value:.3f} {unit}" if unit else f"{value:g}"
        print(f"  {name}: {shown} (goal {span}): {'met' if ok else 'MISSED'}")


if __name__ == "__main__":
    main()
