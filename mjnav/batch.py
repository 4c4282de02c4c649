"""Run a scenario over several seeds: one run record per seed, one ``summary.json``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import mjnav
from mjnav.build import build_navigator
from mjnav.config import Config
from mjnav.loop import Episode, run_episode
from mjnav.metrics import aggregate, run_metrics
from mjnav.plotting import plot_localization, plot_planner, plot_tracking, plot_trajectory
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
    video: bool = False,
    on_step: Callable[[float], None] | None = None,
    on_run: Callable[[dict[str, Any]], None] | None = None,
    on_episode: Callable[[int, Episode], None] | None = None,
) -> dict[str, Any]:
    """Run ``cfg`` once per seed under ``out``; ``summary.json`` is rewritten after each run,
    so an interrupted batch keeps the runs it finished. ``video`` writes ``video.mp4`` (or
    ``.avi``) per run through MuJoCo (`mjnav.sim.video`; check `gl_problem` first).
    ``on_episode(seed, episode)`` hands each finished in-memory episode to the caller (the
    experiments' tables and figures)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {**summary_header(cfg), "runs": [], "aggregate": {}}
    nmpc_runs = []  # episodes for the NMPC's tracking figure (Figs. 8 and 11)
    for seed in seeds:
        run_dir = out / f"seed-{seed}"
        record = RunRecord(run_dir, cfg, seed)
        try:
            nav = build_navigator(cfg, seed)
            if video and hasattr(nav.plant, "record_frames"):
                nav.plant.record_frames(cfg.plant.mujoco.video_fps)
            try:
                ep = run_episode(cfg, nav, record, on_step=on_step)
            finally:
                nav.plant.close()
            metrics = run_metrics(cfg, ep, seed)
            if ep.link:
                metrics["link"] = ep.link
            if plot and cfg.tracker.kind == "nmpc":
                nmpc_runs.append(ep)
            if plot:
                plot_trajectory(
                    cfg,
                    ep,
                    run_dir / "trajectory.png",
                    f"{cfg.scenario.name}  {cfg.planner.kind}+{cfg.tracker.kind}  "
                    f"{cfg.disturbance.model}  seed {seed}: {ep.outcome}",
                )
            if plot and cfg.sensing.kind != "truth":
                plot_localization(cfg, ep, run_dir / "localization.png")
            if plot and cfg.planner.kind == "rfnn":
                plot_planner(cfg, ep, run_dir / "planner.png")
            if video:
                from mjnav.sim.video import write_episode_video  # imports MuJoCo

                write_episode_video(cfg, ep, nav.plant, run_dir / "video.mp4", nav.sensing)
            record.finish(metrics)
        finally:
            record.close()
        summary["runs"].append(metrics)
        summary["aggregate"] = aggregate(summary["runs"])
        write_json(out / "summary.json", summary)
        if on_run:
            on_run(metrics)
        if on_episode:
            on_episode(seed, ep)
    if nmpc_runs:
        plot_tracking(
            cfg,
            nmpc_runs,
            out / "tracking.png",
            f"{cfg.scenario.name}  {cfg.planner.kind}+nmpc  {cfg.disturbance.model}  "
            f"learning {'on' if cfg.tracker.learning.enabled else 'off'}",
            seeds=list(seeds),
        )
    return summary
