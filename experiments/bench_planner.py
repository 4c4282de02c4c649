"""Planner benchmark (issue M2): RFNN next to A*, measured in the same run.

Plans once from the start of each built-in scenario and of a seeded set of random clutter
fields that A* proves solvable (10 m x 10 m, 5-12 circles of radius 0.2-0.6 m, start and
target >= 8 m apart), and prints, per planner: plan time (median, p90), success (reaches the
target within the planner's terminal radius, every state clear), minimum clearance and path
length, and the RFNN/A* path-length ratio. Speed is reported as the ratio of the medians.

    python experiments/bench_planner.py [--fields 50] [--seed 123] [--repeat 5]
"""

from __future__ import annotations

import argparse

import numpy as np

from mjnav.config import load_config
from mjnav.scenarios.clutter import solvable_fields
from mjnav.study.measure import plan_stats, planners


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fields", type=int, default=50)
    ap.add_argument("--seed", type=int, default=123)
    ap.add_argument("--repeat", type=int, default=5, help="plans per case (median time)")
    args = ap.parse_args()

    print(
        "built-in scenarios (plan from the start, median of --repeat plans; 'clear' against the "
        "planner's model, 'moving' against the obstacles' true motion)"
    )
    print(
        f"{'scenario':14s} {'rfnn ms':>8s} {'astar ms':>9s} {'ratio':>6s} {'rfnn ok':>7s} "
        f"{'clear m':>8s} {'moving m':>9s} {'rfnn m':>7s} {'astar m':>8s}"
    )
    for name in ("paper-static", "paper-dynamic", "paper-indoor"):
        cfg = load_config(name)
        rf, astar = planners(cfg, args.seed)
        r, a = plan_stats(rf, cfg, args.repeat), plan_stats(astar, cfg, args.repeat)
        print(
            f"{name:14s} {1e3 * r['time']:8.2f} {1e3 * a['time']:9.2f} "
            f"{a['time'] / r['time']:6.1f} {r['ok']!s:>7s} {r.get('clear', np.nan):8.3f} "
            f"{r.get('clear_true', np.nan):9.3f} "
            f"{r.get('length', np.nan):7.3f} {a.get('length', np.nan):8.3f}"
        )

    fields = solvable_fields(args.seed, args.fields)
    rows = []
    for i, cfg in enumerate(fields):
        rf, astar = planners(cfg, args.seed + i)
        rows.append((plan_stats(rf, cfg, 1), plan_stats(astar, cfg, 1)))
    ok = [r for r, _ in rows if r["ok"]]
    ratio = [r["length"] / a["length"] for r, a in rows if r["ok"]]
    rt = np.array([r["time"] for r, _ in rows])
    at = np.array([a["time"] for _, a in rows])
    print(f"\n{len(fields)} random clutter fields (seed {args.seed}) that A* solves")
    print(
        f"  RFNN first plan reaches the target clear: {len(ok)}/{len(fields)} "
        f"({len(ok) / len(fields):.1%})"
    )
    print(
        f"  every RFNN plan reported as a success is collision-free: "
        f"{all(r['clear'] > 0 for r in ok)} (min clearance {min(r['clear'] for r in ok):.3f} m)"
    )
    print(
        f"  path length RFNN / A*: median {np.median(ratio):.3f}, p90 "
        f"{np.percentile(ratio, 90):.3f}"
    )
    print(
        f"  plan time: RFNN median {1e3 * np.median(rt):.2f} ms (p90 "
        f"{1e3 * np.percentile(rt, 90):.2f}), A* median {1e3 * np.median(at):.2f} ms; "
        f"A*/RFNN {np.median(at) / np.median(rt):.1f}x"
    )


if __name__ == "__main__":
    main()
