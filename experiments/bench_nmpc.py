"""Solve time of the tube NMPC, beside the same problem written with a plain ``casadi.Opti``.

    python experiments/bench_nmpc.py [--scenario paper-static] [--disturbance d1] [--seed 0]

Tracks the A* plan of the scenario (kinematic plant) with the NMPC tracker (``nlpsol`` built
once, fatrop where CasADi has it). At every control step the very problem the tracker just
solved (same parameters: state, previous input, reference, estimate, obstacles) is solved
again by

  * ``opti``: the same OCP stated with ``casadi.Opti`` and solved by ``opti.solve()`` with
    ipopt (default options but quiet and the same tolerance; warm started from its previous
    solution with ``set_initial``), the plain way to write it;
  * ``nlpsol+ipopt``: the tracker's own problem with ipopt instead of fatrop.

Only the tracker's solution drives the robot. Times are wall-clock around the solve call.
The machine may be shared: the load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

from mjnav.study.measure import nmpc_solve_times, stats


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-static")
    ap.add_argument("--disturbance", default="d1")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="K=V")
    args = ap.parse_args()
    r = nmpc_solve_times(args.scenario, args.disturbance, args.seed, tuple(args.overrides))
    cfg, ep, rec, fails, dt = r["cfg"], r["episode"], r["ms"], r["failures"], r["dt"]
    load = os.getloadavg()
    print(
        f"{cfg.scenario.name}: kinematic, {args.disturbance}, seed {args.seed}, A* plan, "
        f"N = {r['horizon']}, dt = {dt:g} s, {len(rec['nmpc'])} steps, outcome {ep.outcome}"
    )
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    print(f"{'solver':28s} {'median':>8s} {'p99':>8s} {'max':>8s}  [ms]  failures")
    rows = (
        ("nmpc", f"NMPC nlpsol+{r['solver']}"),
        ("ipopt", "same nlpsol, ipopt"),
        ("opti", "plain Opti + ipopt"),
    )
    for key, label in rows:
        med, p99, mx = stats(rec[key])
        print(f"{label:28s} {med:8.3f} {p99:8.3f} {mx:8.3f}        {fails[key]}")
    med_n, p99_n, _ = stats(rec["nmpc"])
    med_o, p99_o, _ = stats(rec["opti"])
    print(f"ratio Opti / NMPC: median {med_o / med_n:.1f}x, p99 {p99_o / p99_n:.1f}x")
    for key, label in (("du_opti", "Opti"), ("du_ipopt", "nlpsol+ipopt")):
        if rec[key]:
            print(
                f"max |u0 - u0_nmpc| vs {label}: {max(rec[key]):.2e} (same problem, same optimum)"
            )
    print("targets: median <= 2 ms, p99 <= 10 ms, >= 2x faster than plain Opti + ipopt")


if __name__ == "__main__":
    main()
