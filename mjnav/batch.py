"""Run a scenario over several seeds: one run record per seed, one ``summary.json``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import mjnav
from mjnav.build import build_navigator
from mjnav.config import Config
from mjnav.loop import run_episode
from mjnav.metrics import aggregate, run_metrics
from mjnav.plotting import plot_trajectory
from mjnav.record import RunRecord, write_json


def summary_header(cfg: Config) -> dict[str, Any]:
    return {
        "mjnav_version": mjnav.__version__,
        "scenario": cfg.scenario.name,
        "plant": cfg.plant.kind,
        "planner": cfg.planner.kind,
        "tracker": cfg.tracker.kind,
        "sensing": cfg.sensing.kind,
        "disturbance": cfg.disturbance.model,
    }


def run_seeds(
    cfg: Config,
    seeds: list[int],
    out: Path,
    *,
    plot: bool = True,
    on_step: Callable[[float], None] | None = None,
    on_run: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run ``cfg`` once per seed under ``out``; ``summary.json`` is rewritten after each run,
    so an interrupted batch keeps the runs it finished."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {**summary_header(cfg), "runs": [], "aggregate": {}}
    for seed in seeds:
        run_dir = out / f"seed-{seed}"
        record = RunRecord(run_dir, cfg, seed)
        try:
            nav = build_navigator(cfg, seed)
            try:
                ep = run_episode(cfg, nav, record, on_step=on_step)
            finally:
                nav.plant.close()
            metrics = run_metrics(cfg, ep, seed)
            if plot:
                plot_trajectory(
                    cfg,
                    ep,
                    run_dir / "trajectory.png",
                    f"{cfg.scenario.name}  {cfg.planner.kind}+{cfg.tracker.kind}  "
                    f"{cfg.disturbance.model}  seed {seed}: {ep.outcome}",
                )
            record.finish(metrics)
        finally:
            record.close()
        summary["runs"].append(metrics)
        summary["aggregate"] = aggregate(summary["runs"])
        write_json(out / "summary.json", summary)
        if on_run:
            on_run(metrics)
    return summary
