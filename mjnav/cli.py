"""The ``mjnav`` command line. A user's mistake prints one line on stderr and exits 2."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from mjnav import __version__
from mjnav.config import PARTS, builtin_scenarios
from mjnav.errors import UserError, interrupt_mark, interrupted_a_compile, watch_interrupts
from mjnav.experiments.command import EXPERIMENTS

DEFAULT_SCENARIO = "paper-static"


def _add_set(parser: argparse.ArgumentParser, help_text: str) -> None:
    """The repeatable ``--set key.path=value`` override, the same for every command."""
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="K=V", help=help_text
    )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mjnav",
        description="Robust mobile-robot navigation research in MuJoCo: the RFNN + tube NMPC "
        "navigator of Zhu et al. (2018), its baselines, and the paper's experiments.",
    )
    p.add_argument("--version", action="version", version=f"mjnav {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scenario over one or more seeds")
    r.add_argument(
        "scenario",
        nargs="?",
        default=DEFAULT_SCENARIO,
        help=f"built-in scenario name or a .toml file (default {DEFAULT_SCENARIO})",
    )
    for part in PARTS.values():  # --plant, --planner, --tracker, --sensing, --disturbance
        r.add_argument(f"--{part.name}", metavar="KIND", help=part.describe())
    r.add_argument(
        "--port",
        help="--plant serial: device path or pyserial URL (default: start vehicle-sim on a pty)",
    )
    r.add_argument("--seeds", type=int, default=1, help="number of seeds (default 1)")
    r.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    r.add_argument("--out", type=Path, help="output directory (default runs/<scenario>-<time>)")
    _add_set(r, "override a config field, e.g. --set loop.control_period=0.05")
    r.add_argument(
        "--video",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="write video.mp4 of each run, rendered in MuJoCo (default: on with --plant mujoco)",
    )
    r.add_argument("--no-plot", action="store_true", help="skip the trajectory PNG")
    r.add_argument(
        "--mcap", action="store_true", help="write run.mcap per seed for Foxglove as it goes"
    )
    r.add_argument(
        "--live",
        type=int,
        nargs="?",
        const=8765,
        metavar="PORT",
        help="stream the runs to Foxglove over its WebSocket server (default port 8765)",
    )
    r.add_argument(
        "--live-speed",
        type=float,
        default=1.0,
        metavar="X",
        help="--live: X times real time (default 1; 0: as fast as the run goes)",
    )
    r.add_argument(
        "--overwrite",
        action="store_true",
        help="--out holds an earlier run: remove its records, plots and videos first",
    )

    x = sub.add_parser("export", help="convert a run record (M15): --mcap for Foxglove")
    x.add_argument("run_dir", type=Path, help="a run's directory (seed-*/) or one seed's")
    x.add_argument("--mcap", action="store_true", help="write run.mcap beside each record")
    sc = sub.add_parser("scenarios", help="list the built-in scenarios; import BARN's worlds")
    sc_sub = sc.add_subparsers(dest="action")
    ib = sc_sub.add_parser(
        "import-barn", help="convert BARN's Gazebo worlds and path files to scenario files"
    )
    ib.add_argument("checkout", type=Path, help="a checkout of the BARN challenge (its worlds)")
    ib.add_argument("--out", type=Path, default=Path("barn"), help="output directory (barn/)")
    sub.add_parser(
        "vehicle-sim",
        add_help=False,
        help="the vehicle emulator on a pty or port (mjnav vehicle-sim --help)",
    )

    s = sub.add_parser("sweep", help="run a grid of scenarios x methods x seeds (M8)")
    s.add_argument("config", type=Path, help="sweep .toml file (see mjnav/study/sweep.py)")
    s.add_argument("--engine", help="local | ray (default: the file's, else local)")
    s.add_argument("--workers", type=int, help="worker processes (default: every core)")
    s.add_argument("--address", help="ray: the cluster to join (default: RAY_ADDRESS or a new one)")
    s.add_argument("--out", type=Path, help="output directory (default runs/sweep-<name>)")
    _add_set(s, "override a config field for every run")

    b = sub.add_parser("bench", help="time every component against its baseline (M8)")
    b.add_argument("--json", action="store_true", help="print JSON instead of the table")
    b.add_argument(
        "--table",
        type=Path,
        metavar="JSON",
        help="print the table of a saved `mjnav bench --json` output (nothing is run)",
    )
    b.add_argument("--repeats", type=int, default=10, help="plans per planner (default 10)")
    b.add_argument("--seeds", type=int, default=5, help="loop runs per plant (default 5)")

    e = sub.add_parser("experiment", help="reproduce one of the paper's tables")
    e.add_argument("name", help="; ".join(f"{k}: {x.description}" for k, x in EXPERIMENTS.items()))
    e.add_argument(
        "--scenario", action="append", help="scenario name or .toml (repeatable; default: all)"
    )
    e.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="number of seeds (default: plants 5, table2 20, table3 20, table4 5)",
    )
    e.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    e.add_argument("--disturbance", default="d1", help="none | d1 | d2 | custom (default d1)")
    e.add_argument("--out", type=Path, help="output directory (default runs/<name>-<time>)")
    _add_set(e, "override a config field for every run")
    e.add_argument("--no-plot", action="store_true", help="skip the plots")
    e.add_argument(
        "--plant", help="table2-4: kinematic | mujoco (default kinematic; plants runs both)"
    )
    e.add_argument("--sensing", help="table2-4: truth | lidar (default: the scenario's)")
    e.add_argument(
        "--video",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="table2-4: write video.mp4 per run (needs --plant mujoco; default off)",
    )
    e.add_argument(
        "--worlds",
        nargs="+",
        help="barn: directories and barn-NNN.toml files (default ../shared/barn/worlds)",
    )
    e.add_argument(
        "--rows",
        help="barn: rfnn-route,rfnn-single,rfnn-local,astar-pid (comma-separated; rfnn-route)",
    )
    e.add_argument("--engine", default="local", help="barn: local | ray (default local)")
    e.add_argument("--workers", type=int, help="barn: worker processes (default: every core)")
    return p


def _overrides(args: argparse.Namespace) -> list[str]:
    out = list(args.overrides)
    flags = [(part.name, part.key) for part in PARTS.values()]
    for flag, key in (*flags, ("port", "plant.serial.port")):
        value = getattr(args, flag)
        if value is not None:
            out.append(f'{key}="{value}"')
    return out


def cmd_run(args: argparse.Namespace) -> int:
    from mjnav.study.batch import run_command  # heavy imports only when running

    return run_command(
        args.scenario,
        _overrides(args),
        seeds=args.seeds,
        first_seed=args.seed,
        out=args.out,
        plot=not args.no_plot,
        video=args.video,
        overwrite=args.overwrite,
        port=args.port,
        mcap=args.mcap,
        live=args.live,
        live_speed=args.live_speed,
    )


def cmd_export(args: argparse.Namespace) -> int:
    if not args.mcap:
        raise UserError("mjnav export: say what to write: --mcap")
    if not (args.run_dir / "steps.jsonl").exists() and not any(args.run_dir.glob("seed-*")):
        raise UserError(f"{args.run_dir}: no run record here (steps.jsonl or seed-*/)")
    from mjnav.study.foxglove import export_mcap

    for path in export_mcap(args.run_dir):
        print(f"wrote {path}")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    if getattr(args, "action", None) == "import-barn":
        from mjnav.scenarios.barn import import_barn

        written = import_barn(args.checkout, args.out)
        print(f"wrote {len(written)} BARN worlds and index.json to {args.out}")
        return 0
    names = builtin_scenarios()
    width = max(map(len, names))
    for name, desc in names.items():
        print(f"{name.ljust(width)}  {desc}")
    return 0


def cmd_experiment(args: argparse.Namespace) -> int:
    from mjnav.experiments.command import main as experiment

    return experiment(args)


def cmd_bench(args: argparse.Namespace) -> int:
    from mjnav.study.bench import main as bench

    if args.repeats < 1 or args.seeds < 1:
        raise UserError("--repeats and --seeds: need at least 1")
    return bench(args)


def cmd_sweep(args: argparse.Namespace) -> int:
    from mjnav.study.sweep import main as sweep

    return sweep(args)


def main(argv: list[str] | None = None) -> int:
    """The command line; ``argv`` None: this process's own (`sys.argv`), the process is the
    command's, and a Ctrl-C that cut a numba compile ends it at once (`_interrupted`)."""
    own_process = argv is None
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["vehicle-sim"]:  # its own parser (mjnav/plants/vehicle_sim.py)
        try:
            from mjnav.plants.vehicle_sim import main as vehicle_sim
        except UserError as exc:  # e.g. MUJOCO_GL, checked when MuJoCo is imported
            print(f"mjnav: error: {exc}", file=sys.stderr)
            return 2
        return vehicle_sim(argv[1:])
    args = _parser().parse_args(argv)
    watch_interrupts()
    seen = interrupt_mark()
    try:
        return {
            "run": cmd_run,
            "scenarios": cmd_scenarios,
            "experiment": cmd_experiment,
            "sweep": cmd_sweep,
            "bench": cmd_bench,
            "export": cmd_export,
        }[args.command](args)
    except UserError as exc:
        print(f"mjnav: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _interrupted(own_process)
    except Exception as exc:
        if interrupt_mark() == seen:
            raise
        return _interrupted(own_process, exc)  # the error of a library the Ctrl-C cut short


def _interrupted(own_process: bool, cut: Exception | None = None) -> int:
    """Ctrl-C: one line, exit code 130. ``cut``: the error that a library raised instead of the
    KeyboardInterrupt (numba: "no compiled object yet for ..."). In a process of its own, after
    a Ctrl-C that cut a numba compile, the exit code at once: the interpreter's teardown could
    crash in numba's half-built LLVM objects (SIGSEGV)."""
    print("mjnav: interrupted; finished runs are on disk", file=sys.stderr)
    if cut is not None:
        print(f"mjnav: (the Ctrl-C cut short: {type(cut).__name__}: {cut})", file=sys.stderr)
    if own_process and interrupted_a_compile():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)  # the run's children and files were closed as the interrupt unwound
    return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
