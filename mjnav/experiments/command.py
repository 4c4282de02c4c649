"""``mjnav experiment NAME``: the registry of experiments and what their options mean.

Each experiment is a module of this package with a ``run_<name>(seeds, out, ...)`` function
(no argument parsing there); this module turns the command's options into those calls, prints
the table and says what was written.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mjnav.errors import UserError


@dataclass(frozen=True)
class Experiment:
    name: str
    description: str


EXPERIMENTS = {
    e.name: e
    for e in (
        Experiment(
            "table2",
            "Table 2 and Figs. 7-12: 20 runs under d1, 20 under d2 with learning, 20 under d2 "
            "without",
        ),
        Experiment("table3", "Table 3 and Fig. 13: OPTI & PID, A* & PID under d1 and d2, ours"),
        Experiment("table4", "Table 4 and Figs. 14-17: the dynamic world, one row per prediction"),
        Experiment("all", "table2, table3 and table4"),
        Experiment(
            "plants", "the same scenarios, seeds and navigator on the kinematic and MuJoCo plant"
        ),
        Experiment(
            "table5", "Table 5: the MuJoCo plant beside the same vehicle over the serial link"
        ),
        Experiment(
            "barn",
            "BARN's worlds: success, collisions, who planned and BARN's score per navigator",
        ),
    )
}
TABLES = ("table2", "table3", "table4")


def _seeds(args: argparse.Namespace, default: int) -> list[int]:
    n = args.seeds if args.seeds is not None else default
    if n < 1:
        raise UserError(f"--seeds {n}: need at least 1")
    return list(range(args.seed, args.seed + n))


def _one_scenario(args: argparse.Namespace) -> dict[str, Any]:
    scen = list(args.scenario or [])
    if len(scen) > 1:
        raise UserError(f"experiment {args.name}: one --scenario at most")
    return {"scenario": scen[0]} if scen else {}


def _video(args: argparse.Namespace, plant: str) -> bool:
    """Video only when asked for (``--video``), and only the MuJoCo plant renders it."""
    if not getattr(args, "video", None):
        return False
    if plant != "mujoco":
        raise UserError("--video: needs --plant mujoco (the kinematic plant renders nothing)")
    from mjnav.study.batch import video_wanted

    return video_wanted(True, plant)


def main(args: argparse.Namespace) -> int:
    """Dispatch ``mjnav experiment NAME`` to its experiment."""
    if args.name not in EXPERIMENTS:
        raise UserError(
            f"experiment {args.name}: no such experiment; available: {', '.join(EXPERIMENTS)}"
        )
    from mjnav.study.batch import check_seeds, writable_dir

    check_seeds(args.seed, args.seeds)
    if args.out is not None:  # an experiment resumes or rewrites in an existing directory
        writable_dir(args.out)
    if args.name == "plants":
        return _plants(args)
    if args.name == "table5":
        return _table5(args)
    if args.name == "barn":
        return _barn(args)
    return _tables(args)


def _tables(args: argparse.Namespace) -> int:
    """``table2|table3|table4|all [--seeds N] [--seed S] [--out DIR] [--plant P] [--set K=V]``;
    the plant defaults to kinematic here."""
    from mjnav.experiments import table2, table3, table4

    modules = {"table2": table2, "table3": table3, "table4": table4}
    if args.seeds is not None and args.seeds < 1:
        raise UserError(f"--seeds {args.seeds}: need at least 1")
    names = TABLES if args.name == "all" else (args.name,)
    plant = getattr(args, "plant", None) or "kinematic"
    stamp = time.strftime("%Y%m%d-%H%M%S")
    root = args.out or Path("runs") / f"{args.name}-{stamp}"
    video = _video(args, plant)
    overrides = list(args.overrides)
    if getattr(args, "sensing", None):
        overrides.insert(0, f'sensing.kind="{args.sensing}"')
    scenario = _one_scenario(args)
    for name in names:
        module = modules[name]
        seeds = _seeds(args, module.DEFAULT_SEEDS)
        text = " ".join(
            [f"--seeds {len(seeds)}", f"--seed {args.seed}", f"--plant {plant}"]
            + [f"--set {o}" for o in overrides]
        )
        out = root / name if args.name == "all" else root
        tic = time.perf_counter()
        kw: dict[str, Any] = dict(
            plant=plant,
            overrides=overrides,
            plot=not args.no_plot,
            video=video,
            args_text=text,
            **scenario,
        )
        if name == "table2":
            table2.run_table2(seeds, out, **kw)
        elif name == "table3":
            table3.run_table3(seeds, out, **kw)
        else:
            table4.run_table4(seeds, out, disturbance=args.disturbance, **kw)
        dt = time.perf_counter() - tic
        print((out / f"{name}.md").read_text())
        print(f"wrote {out / (name + '.md')}, {name}.json and the figures in {dt:.1f} s")
    return 0


def _table5(args: argparse.Namespace) -> int:
    """``table5 [--seeds N] [--seed S] [--scenario S] [--set K=V] [--out D]``"""
    from mjnav.experiments.table5 import DEFAULT_SEEDS, run_table5

    seeds = _seeds(args, DEFAULT_SEEDS)
    scenario = _one_scenario(args)
    out = args.out or Path("runs") / f"table5-{time.strftime('%Y%m%d-%H%M%S')}"
    overrides = list(args.overrides)
    text = " ".join(
        [f"--seeds {len(seeds)}", f"--seed {args.seed}"] + [f"--set {o}" for o in overrides]
    )
    tic = time.perf_counter()
    run_table5(seeds, out, overrides=overrides, args_text=text, **scenario)
    print((out / "table5.md").read_text())
    print(f"wrote {out / 'table5.md'} and table5.json in {time.perf_counter() - tic:.1f} s")
    return 0


def _plants(args: argparse.Namespace) -> int:
    """``plants [--scenario S ...] [--seeds N] [--disturbance D] [--set K=V] [--out D]``"""
    from mjnav.experiments.plants import DEFAULT_SCENARIOS, DEFAULT_SEEDS, format_table, run_plants

    seeds = _seeds(args, DEFAULT_SEEDS)
    scenarios = list(args.scenario or DEFAULT_SCENARIOS)
    overrides = list(args.overrides)
    if args.disturbance:
        overrides.append(f'disturbance.model="{args.disturbance}"')
    out = args.out or Path("runs") / f"plants-{time.strftime('%Y%m%d-%H%M%S')}"
    result = run_plants(scenarios, seeds, out, overrides=overrides, plot=not args.no_plot)
    print(format_table(result["rows"]))
    plots = "" if args.no_plot else f" and overlay-*.png ({len(scenarios)})"
    print(f"wrote {out / 'plants.md'}, {out / 'plants.json'}{plots} under {out}")
    return 0


def _barn(args: argparse.Namespace) -> int:
    """``barn [--worlds DIR|FILE ...] [--rows R,R] [--plant P] [--sensing S] [--set K=V]
    [--engine local|ray] [--workers N] [--seed S] [--out D]``; kinematic plant by default."""
    from tqdm import tqdm

    from mjnav.experiments.barn import DEFAULT_ROWS, DEFAULT_WORLDS, run_barn, world_files

    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: need at least 1")
    if args.engine not in ("local", "ray"):
        raise UserError(f"--engine {args.engine}: allowed: local, ray")
    worlds = world_files(args.worlds or [DEFAULT_WORLDS])
    rows = tuple(r for r in (args.rows or ",".join(DEFAULT_ROWS)).split(",") if r)
    overrides = list(args.overrides)
    if getattr(args, "sensing", None):
        overrides.insert(0, f'sensing.kind="{args.sensing}"')
    plant = getattr(args, "plant", None) or "kinematic"
    out = args.out or Path("runs") / f"barn-{time.strftime('%Y%m%d-%H%M%S')}"
    bar = tqdm(total=len(worlds) * len(rows), desc="barn", unit="run", disable=None, leave=False)
    tic = time.perf_counter()
    try:
        run_barn(
            worlds,
            out,
            rows=rows,
            plant=plant,
            overrides=overrides,
            seed=args.seed,
            engine=args.engine,
            workers=args.workers,
            plot=not args.no_plot,
            on_run=lambda _: bar.update(1),
        )
    finally:
        bar.close()
    print((out / "barn.md").read_text())
    files = "barn.json" if args.no_plot else "barn.json and barn.png"
    print(f"wrote {out / 'barn.md'}, {files} in {time.perf_counter() - tic:.1f} s")
    return 0
