"""Runs on BARN worlds (Perille et al. 2020; the scenario files are not part of mjnav): outcome,
collision, time, path, clearance, safety-margin violations, who planned, and BARN's score.

    python experiments/bench_barn.py --barn ../shared/barn [--worlds 1 25 50 ...]
        [--plant mujoco] [--seed 0] [--set K=V ...] [--out DIR]

``--barn`` is the directory with ``index.json`` and ``worlds/barn-NNN.toml``. BARN's score of
a world (its README): ``success * OT / clip(AT, 2 OT, 8 OT)``, AT the time taken, OT the optimal
path length over 2 m/s. A success that a fallback planner earned is counted, and its planner
named in the ``plans_by`` column: the score is the navigator's, not the RFNN's alone.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from mjnav.config import load_config
from mjnav.study.batch import run_seeds

DEFAULT_WORLDS = (1, 25, 50, 75, 100, 125, 151, 175, 200, 250)  # easy to hard, none % 6 == 0


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--barn", type=Path, default=Path("../shared/barn"), help="BARN directory")
    ap.add_argument("--worlds", type=int, nargs="+", default=list(DEFAULT_WORLDS))
    ap.add_argument("--plant", default="mujoco", help="kinematic | mujoco (default mujoco)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="K=V")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    index = json.loads((a.barn / "index.json").read_text())
    out = a.out or Path("runs") / f"barn-{time.strftime('%Y%m%d-%H%M%S')}"
    rows = []
    for w in a.worlds:
        entry = index[str(w)]
        path = a.barn / "worlds" / Path(entry["file"]).name
        cfg = load_config(str(path), [f'plant.kind="{a.plant}"', *a.overrides])
        run = run_seeds(cfg, [a.seed], out / f"barn-{w:03d}", plot=False)["runs"][0]
        ot = _optimal_length(entry) / 2.0
        at = run["sim_time_s"]
        score = float(run["success"]) * ot / float(np.clip(at, 2 * ot, 8 * ot))
        rows.append((w, entry, run, score))
        print(
            f"barn-{w:03d} {run['outcome']:9s} collided={run['collided']!s:5s} "
            f"t={at:6.1f} s path={run['path_length_m']:6.2f} m "
            f"clear={run['min_clearance_m']:6.3f} m viol={run['clearance_violations']:3d} "
            f"plans_by={run['plans_by']} score={score:.3f}",
            flush=True,
        )
    n = len(rows)
    print(
        f"{n} worlds on the {a.plant} plant: success {sum(r[2]['success'] for r in rows)}/{n}, "
        f"collisions {sum(r[2]['collided'] for r in rows)}, mean score "
        f"{np.mean([r[3] for r in rows]):.3f}, worlds where a fallback planned "
        f"{sum(r[2]['fallback_plans'] > 0 for r in rows)}"
    )


def _optimal_length(entry: dict) -> float:
    """[m] BARN's optimal path length of a world (its path file, as its report script reads
    it, plus the start and the goal)."""
    return float(entry["optimal_length_m"])


if __name__ == "__main__":
    main()
