"""A few BARN worlds by their index, through `mjnav experiment barn` (mjnav/experiments/barn.py:
outcome, collisions, time, path, clearance, margin violations, who planned, BARN's score with
AT as BARN's run.py measures it). The ten worlds of M10 by default, easy to hard.

    python experiments/bench_barn.py --barn ../shared/barn [--worlds 1 25 50 ...]
        [--plant mujoco] [--seed 0] [--set K=V ...] [--out DIR]

``--barn`` is the directory with ``index.json`` and ``worlds/barn-NNN.toml``. This script only
turns indices into files: the experiment, its table and its figure are `mjnav experiment barn`'s.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjnav.cli import main as mjnav

DEFAULT_WORLDS = (1, 25, 50, 75, 100, 125, 151, 175, 200, 250)  # easy to hard, none % 6 == 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--barn", type=Path, default=Path("../shared/barn"), help="BARN directory")
    ap.add_argument("--worlds", type=int, nargs="+", default=list(DEFAULT_WORLDS))
    ap.add_argument("--plant", default="mujoco", help="kinematic | mujoco (default mujoco)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="K=V")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    files = [str(args.barn / "worlds" / f"barn-{i:03d}.toml") for i in args.worlds]
    cmd = ["experiment", "barn", "--worlds", *files, "--plant", args.plant]
    cmd += ["--seed", str(args.seed)] + [f"--set={o}" for o in args.overrides]
    if args.out is not None:
        cmd += ["--out", str(args.out)]
    return mjnav(cmd)


if __name__ == "__main__":
    sys.exit(main())
