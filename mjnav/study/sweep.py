"""Sweeps: a grid of scenarios x planners x trackers x plants x disturbances x seeds (issue M8).

A sweep file is TOML with one ``[sweep]`` table::

    [sweep]
    name = "methods"                         # default: the file's stem
    scenarios = ["paper-static", "paper-dynamic"]
    planners = ["astar", "rfnn"]             # each list defaults to the scenario's own choice
    trackers = ["pid"]
    plants = ["kinematic"]
    disturbances = ["d1"]
    seeds = 10                               # runs per cell
    root_seed = 0                            # every run's seed derives from this one
    set = ["scenario.time_limit=30"]         # --set style overrides for every run
    engine = "local"                         # local | ray
    workers = 2                              # local: processes (default: every core)

Seed ``i`` of every cell is ``SeedSequence(root_seed).spawn(seeds)[i]`` reduced to an integer
(the same draws in every cell: common random numbers across methods), and every run builds its
own components in its worker, so per-run metrics do not depend on the engine, the worker count
or the order in which runs finish; only the timing keys (``TIMING_KEYS``) do.

Each run writes its record under ``<out>/<cell>/seed-<i>/`` (see `mjnav.record`); a run whose
``COMPLETE`` marker exists is skipped on a rerun, so an interrupted sweep finishes only the runs
that were missing. ``<out>/results.json`` holds every run and the aggregate, ``<out>/table.md``
the per-cell mean and 95% confidence interval.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.errors import ConfigError, UserError

WORKER_ENV = {"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
TIMING_KEYS = (
    "wall_time_s",
    "plan_time_s_total",
    "control_time_ms_p50",
    "control_time_ms_p99",
    "solve_time_ms_p50",
    "solve_time_ms_p99",
)
AXES = (  # sweep key, config key it overrides
    ("planners", "planner.kind"),
    ("trackers", "tracker.kind"),
    ("plants", "plant.kind"),
    ("disturbances", "disturbance.model"),
)
TABLE_METRICS = (
    ("success", "success"),
    ("path_length_m", "path[m]"),
    ("terminal_error_m", "term[m]"),
    ("tracking_error_m", "track[m]"),
    ("min_clearance_m", "clear[m]"),
    ("sim_time_s", "time[s]"),
    ("wall_time_s", "wall[s]"),
)
ENGINES = ("local", "ray")


@dataclass(frozen=True)
class Run:
    """One run of the grid: a cell (scenario and choices) and a seed index."""

    cell: str  # "<scenario>/<planner>-<tracker>-<plant>-<disturbance>"
    scenario: str
    overrides: tuple[str, ...]
    index: int  # seed index within the cell
    seed: int  # the integer seed handed to build_navigator

    @property
    def key(self) -> str:
        return f"{self.cell}/seed-{self.index}"


@dataclass
class Sweep:
    name: str
    scenarios: tuple[str, ...]
    axes: dict[str, tuple[str | None, ...]]
    seeds: int = 1
    root_seed: int = 0
    overrides: tuple[str, ...] = ()
    engine: str = "local"
    workers: int | None = None
    address: str | None = None
    source: str = "<sweep>"
    base: Path = field(default_factory=Path)

    def runs(self) -> list[Run]:
        seeds = seed_list(self.root_seed, self.seeds)
        out = []
        for scenario in self.scenarios:
            for combo in _product([self.axes[a] for a, _ in AXES]):
                extra = [
                    f'{key}="{v}"' for (_, key), v in zip(AXES, combo, strict=True) if v is not None
                ]
                label = "-".join(v or "default" for v in combo)
                cell = f"{Path(scenario).stem}/{label}"
                for i, s in enumerate(seeds):
                    out.append(Run(cell, scenario, (*self.overrides, *extra), i, s))
        return out


def _product(lists: list[tuple[Any, ...]]) -> Iterator[tuple[Any, ...]]:
    if not lists:
        yield ()
        return
    for head in lists[0]:
        for tail in _product(lists[1:]):
            yield (head, *tail)


def seed_list(root_seed: int, n: int) -> list[int]:
    """The integer seed of each seed index: child ``i`` of ``SeedSequence(root_seed)``."""
    return [
        int(c.generate_state(1, dtype=np.uint32)[0])
        for c in np.random.SeedSequence(root_seed).spawn(n)
    ]


# --------------------------------------------------------------------------- loading

_KEYS = {
    "name": str,
    "scenarios": list,
    "planners": list,
    "trackers": list,
    "plants": list,
    "disturbances": list,
    "seeds": int,
    "root_seed": int,
    "set": list,
    "engine": str,
    "workers": int,
    "address": str,
    "out": str,
}


def load_sweep(path: str | Path, overrides: Iterable[str] = ()) -> Sweep:
    """Read and validate a sweep file; every grid cell's config is loaded and checked here,
    before anything runs (a mistake is one `ConfigError` / `UserError` line)."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such sweep file")
    src = str(path)
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{src}: malformed TOML: {exc}") from None
    for k in raw:
        if k != "sweep":
            raise ConfigError(src, k, raw[k], "unknown table; a sweep file has one [sweep] table")
    sw = raw.get("sweep")
    if not isinstance(sw, dict):
        raise ConfigError(src, "sweep", sw, "expected a [sweep] table")
    for k, v in sw.items():
        if k not in _KEYS:
            raise ConfigError(
                src, f"sweep.{k}", v, "unknown key; allowed keys: " + ", ".join(_KEYS)
            )
        tp = _KEYS[k]
        if isinstance(v, bool) or not isinstance(v, tp):
            what = {str: "a string", list: "an array", int: "an integer"}[tp]
            raise ConfigError(src, f"sweep.{k}", v, f"expected {what}")
        if tp is list and not all(isinstance(x, str) for x in v):
            raise ConfigError(src, f"sweep.{k}", v, "expected an array of strings")
        if tp is list and not v:
            raise ConfigError(src, f"sweep.{k}", v, "expected a non-empty array")
    if "scenarios" not in sw:
        raise ConfigError(src, "sweep.scenarios", None, "required: an array of scenario names")
    if sw.get("seeds", 1) < 1:
        raise ConfigError(src, "sweep.seeds", sw["seeds"], "allowed: >= 1")
    if sw.get("root_seed", 0) < 0:
        raise ConfigError(src, "sweep.root_seed", sw["root_seed"], "allowed: >= 0")
    if sw.get("workers", 1) < 1:
        raise ConfigError(src, "sweep.workers", sw["workers"], "allowed: >= 1")
    if sw.get("engine", "local") not in ENGINES:
        raise ConfigError(src, "sweep.engine", sw["engine"], "allowed: " + ", ".join(ENGINES))
    base = path.parent
    scenarios = tuple(
        str(base / s) if (s.endswith(".toml") or "/" in s) and not Path(s).is_absolute() else s
        for s in sw["scenarios"]
    )
    sweep = Sweep(
        name=sw.get("name", path.stem),
        scenarios=scenarios,
        axes={a: tuple(sw.get(a, [None])) for a, _ in AXES},
        seeds=sw.get("seeds", 1),
        root_seed=sw.get("root_seed", 0),
        overrides=(*sw.get("set", []), *overrides),
        engine=sw.get("engine", "local"),
        workers=sw.get("workers"),
        address=sw.get("address"),
        source=src,
        base=Path(sw["out"])
        if "out" in sw
        else Path("runs") / f"sweep-{sw.get('name', path.stem)}",
    )
    check_sweep(sweep)
    return sweep


def check_sweep(sweep: Sweep) -> None:
    from mjnav.build import check_available
    from mjnav.config import load_config

    seen: set[str] = set()
    for run in sweep.runs():
        if run.cell in seen:
            continue
        seen.add(run.cell)
        cfg = load_config(run.scenario, list(run.overrides))
        check_available(cfg)


# --------------------------------------------------------------------------- running


def _worker_init() -> None:
    """Each worker: one thread per library (the pool is the parallelism)."""
    os.environ.update(WORKER_ENV)
    os.environ.setdefault("MUJOCO_GL", "egl")


def _local_worker_init(parent: int) -> None:
    """A local pool worker: `_worker_init`, and exit when the sweep process is gone (a killed
    sweep must not leave idle workers behind)."""
    import threading
    import time

    from mjnav.link.timing import exit_with_parent

    _worker_init()
    exit_with_parent(parent, quiet=False)  # the kernel's tie; the poll below as a second line

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def run_one(run: Run, run_dir: str) -> dict[str, Any]:
    """Run one grid point in this process and write its record; returns its metrics. Every
    component (MuJoCo model, CasADi solver, numba kernels) is built here, in the worker."""
    _worker_init()
    from mjnav.build import build_navigator
    from mjnav.config import load_config
    from mjnav.loop import run_episode
    from mjnav.metrics import run_metrics
    from mjnav.record import RunRecord

    cfg = load_config(run.scenario, list(run.overrides))
    record = RunRecord(Path(run_dir), cfg, run.seed)
    try:
        nav = build_navigator(cfg, run.seed)
        try:
            ep = run_episode(cfg, nav, record)
        finally:
            nav.plant.close()
        metrics = {"cell": run.cell, "index": run.index, **run_metrics(cfg, ep, run.seed)}
        record.finish(metrics)
    finally:
        record.close()
    return metrics


def _run_star(args: tuple[Run, str]) -> dict[str, Any]:
    return run_one(*args)


def _local_map(todo: list[tuple[Run, str]], workers: int) -> Iterator[dict[str, Any]]:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)  # inherited by the spawned workers before their imports
    try:
        with ProcessPoolExecutor(
            max_workers=workers,
            mp_context=mp.get_context("spawn"),
            initializer=_local_worker_init,
            initargs=(os.getpid(),),
        ) as pool:
            futures = [pool.submit(run_one, *job) for job in todo]
            try:
                for fut in as_completed(futures):
                    yield fut.result()
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _ray_map(
    todo: list[tuple[Run, str]], workers: int | None, address: str | None
) -> Iterator[dict[str, Any]]:
    try:
        import ray
        from ray.util.multiprocessing import Pool
    except ImportError:
        raise UserError(
            "--engine ray: Ray is not installed (pip install 'mjnav[ray]' or pip install ray)"
        ) from None
    address = address or os.environ.get("RAY_ADDRESS")  # None: start a local cluster
    started = not ray.is_initialized()
    if started:
        ray.init(
            address=address,
            runtime_env={"env_vars": dict(WORKER_ENV)},
            include_dashboard=False,
            log_to_driver=False,
        )
    pool = Pool(processes=workers)
    try:
        yield from pool.imap_unordered(_run_star, todo)
    finally:
        pool.terminate()
        if started:
            ray.shutdown()


def run_sweep(
    sweep: Sweep,
    out: Path | None = None,
    *,
    workers: int | None = None,
    engine: str | None = None,
    on_run: Callable[[dict[str, Any]], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run every missing run of ``sweep`` under ``out`` and aggregate all of them.

    ``on_start(total, skipped)`` is called once, ``on_run(metrics)`` after each new run."""
    from mjnav.record import MARKER, write_json

    out = Path(out or sweep.base)
    out.mkdir(parents=True, exist_ok=True)
    engine = engine or sweep.engine
    if engine not in ENGINES:
        raise UserError(f"--engine {engine}: allowed: {', '.join(ENGINES)}")
    workers = workers or sweep.workers or os.cpu_count() or 1
    runs = sweep.runs()
    done: dict[str, dict[str, Any]] = {}
    todo = []
    for run in runs:
        d = out / run.key
        if (d / MARKER).exists() and (d / "result.json").exists():
            done[run.key] = json.loads((d / "result.json").read_text())
        else:
            todo.append((run, str(d)))
    skipped = len(done)
    if on_start:
        on_start(len(runs), skipped)
    if todo:
        results = (
            _ray_map(todo, workers, sweep.address)
            if engine == "ray"
            else _local_map(todo, min(workers, len(todo)))
        )
        for metrics in results:
            done[f"{metrics['cell']}/seed-{metrics['index']}"] = metrics
            if on_run:
                on_run(metrics)
    ordered = [done[r.key] for r in runs]
    summary = {
        "name": sweep.name,
        "source": sweep.source,
        "root_seed": sweep.root_seed,
        "seeds": sweep.seeds,
        "overrides": list(sweep.overrides),
        "runs_total": len(runs),
        "runs_new": len(runs) - skipped,
        "runs_skipped": skipped,
        "cells": aggregate_cells(ordered),
        "runs": ordered,
    }
    write_json(out / "results.json", summary)
    (out / "table.md").write_text(markdown_table(summary))
    return summary


# --------------------------------------------------------------------------- aggregation


def mean_ci(values: list[float], level: float = 0.95) -> tuple[float, float]:
    """Mean and the half-width of its Student-t confidence interval (nan with one value)."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if len(x) == 0:
        return float("nan"), float("nan")
    if len(x) == 1:
        return float(x[0]), float("nan")
    from scipy import stats

    t = float(stats.t.ppf(0.5 + level / 2, len(x) - 1))
    return float(x.mean()), t * float(x.std(ddof=1)) / math.sqrt(len(x))


def aggregate_cells(runs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per cell: ``n`` and, for every numeric metric, ``{"mean": m, "ci95": half-width}``
    (``success`` as a 0/1 rate)."""
    cells: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        cells.setdefault(r["cell"], []).append(r)
    out = {}
    for cell, rs in cells.items():
        agg: dict[str, Any] = {"n": len(rs)}
        keys = [k for k in rs[0] if k not in ("cell", "index", "seed")]
        for k in keys:
            vals = [r.get(k) for r in rs]
            if all(isinstance(v, bool) for v in vals):
                vals = [float(v) for v in vals]
            elif not all(isinstance(v, int | float) or v is None for v in vals):
                continue
            m, h = mean_ci(vals)
            agg[k] = {"mean": m, "ci95": h}
        out[cell] = agg
    return out


def markdown_table(summary: dict[str, Any]) -> str:
    def cell_text(stat: dict[str, float] | None) -> str:
        if not stat or stat["mean"] != stat["mean"]:
            return "-"
        m, h = stat["mean"], stat["ci95"]
        return f"{m:.3f}" if h != h else f"{m:.3f} ± {h:.3f}"

    head = ["cell", "n", *[h for _, h in TABLE_METRICS]]
    lines = [
        f"Sweep {summary['name']}: mean ± 95% CI (Student t) over seeds, "
        f"root seed {summary['root_seed']}",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join("---" for _ in head) + "|",
    ]
    for cell, agg in summary["cells"].items():
        row = [cell, str(agg["n"]), *[cell_text(agg.get(k)) for k, _ in TABLE_METRICS]]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def deterministic(metrics: dict[str, Any]) -> dict[str, Any]:
    """A run's metrics without the timing keys: what must match across engines and workers."""
    return {k: v for k, v in metrics.items() if k not in TIMING_KEYS}


# --------------------------------------------------------------------------- command line


def main(args: Any) -> int:
    """``mjnav sweep CONFIG.toml``: run the missing runs, print the table, write the files."""
    import time

    from tqdm import tqdm

    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: need at least 1")
    if args.engine is not None and args.engine not in ENGINES:
        raise UserError(f"--engine {args.engine}: allowed: {', '.join(ENGINES)}")
    sweep = load_sweep(args.config, args.overrides)
    if args.address:
        sweep.address = args.address
    out = Path(args.out) if args.out else sweep.base
    bar = tqdm(desc=f"sweep {sweep.name}", unit="run", disable=None, leave=False)

    def on_start(total: int, skipped: int) -> None:
        bar.reset(total=total)
        bar.update(skipped)

    t0 = time.perf_counter()
    try:
        summary = run_sweep(
            sweep,
            out,
            workers=args.workers,
            engine=args.engine,
            on_start=on_start,
            on_run=lambda _: bar.update(1),
        )
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    print(markdown_table(summary), end="")
    print(
        f"{summary['runs_new']} run(s) done, {summary['runs_skipped']} already complete, "
        f"{wall:.1f} s; wrote {out / 'results.json'} and {out / 'table.md'}"
    )
    return 0
