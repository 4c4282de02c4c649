"""Run a scenario over several seeds: one run record per seed, one ``summary.json`` (and
``mjnav run``: progress, the metrics table)."""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mjnav
from mjnav.build import build_navigator, check_available
from mjnav.config import Config, load_config, scenario_source
from mjnav.errors import UserError, short
from mjnav.loop import Episode, run_episode
from mjnav.metrics import aggregate, run_metrics
from mjnav.record import RunRecord, write_json
from mjnav.study.plotting import plot_localization, plot_planner, plot_tracking, plot_trajectory


def summary_header(cfg: Config) -> dict[str, Any]:
    """What a summary ran: the components, and for the RFNN its layers and readings (the paper's
    single layer reads the paper as printed, `mjnav.config.schema.READINGS`)."""
    head = {
        "mjnav_version": mjnav.__version__,
        "scenario": cfg.scenario.name,
        "plant": cfg.plant.kind,
        "planner": cfg.planner.kind,
        "tracker": cfg.tracker.kind,
        "sensing": cfg.sensing.kind,
        "disturbance": cfg.disturbance.model,
    }
    if cfg.planner.kind == "rfnn":
        head["rfnn_route"] = cfg.planner.rfnn.route
        head["rfnn_readings"] = cfg.planner.rfnn.readings
    return head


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
    mcap: bool = False,
    live: Any = None,
) -> dict[str, Any]:
    """Run ``cfg`` once per seed under ``out``; ``summary.json`` is rewritten after each run,
    so an interrupted batch keeps the runs it finished. ``video`` writes ``video.mp4`` (or
    ``.avi``) per run through MuJoCo (`mjnav.study.video`; check `gl_problem` first).
    ``on_episode(seed, episode)`` hands each finished in-memory episode to the caller (the
    experiments' tables and figures). ``mcap`` writes ``run.mcap`` per run as it goes;
    ``live`` (a `mjnav.study.foxglove.FoxgloveLog` on a server's context) is fed every run."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {**summary_header(cfg), "runs": [], "aggregate": {}}
    nmpc_runs = []  # episodes for the NMPC's tracking figure (Figs. 8 and 11)
    for seed in seeds:
        run_dir = out / f"seed-{seed}"
        record = RunRecord(run_dir, cfg, seed)
        if mcap:
            from mjnav.study.foxglove import McapSink

            record.attach(McapSink(cfg, run_dir / "run.mcap"))
        if live is not None:
            live.new_run()
            record.attach(live)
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
                from mjnav.study.video import write_episode_video  # imports MuJoCo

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


# --------------------------------------------------------------------------- mjnav run

TABLE_COLUMNS = (
    ("seed", "seed", "{}"),
    ("success", "ok", "{}"),
    ("outcome", "outcome", "{}"),
    ("steps", "steps", "{}"),
    ("path_length_m", "path[m]", "{:.3f}"),
    ("terminal_error_m", "term[m]", "{:.3f}"),
    ("tracking_error_m", "track[m]", "{:.3f}"),
    ("min_clearance_m", "clear[m]", "{:.3f}"),
    ("plans", "plans", "{}"),
    ("fallback_plans", "fallback", "{}"),
    ("clearance_violations", "viol", "{}"),
    ("plan_time_s_total", "plan[s]", "{:.3f}"),
    ("control_time_ms_p50", "ctl50[ms]", "{:.3f}"),
)


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "-"
    return spec.format(value)


def print_table(summary: dict[str, Any], stream: Any = None) -> None:
    """The runs of a summary, one line each, and their means."""
    stream = stream or sys.stdout
    rows = [[h for _, h, _ in TABLE_COLUMNS]]
    for run in summary["runs"]:
        rows.append([_fmt(run.get(k), spec) for k, _, spec in TABLE_COLUMNS])
    agg = summary["aggregate"]
    mean_row = ["mean", f"{agg.get('success_rate', 0):.2f}", ""]
    for k, _, spec in TABLE_COLUMNS[3:]:
        mean_row.append(_fmt(agg.get(f"{k}_mean"), "{:.3f}" if spec == "{}" else spec))
    rows.append(mean_row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for k, row in enumerate(rows):
        if k == len(rows) - 1:
            print("  ".join("-" * w for w in widths), file=stream)
        print("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)), file=stream)


def video_wanted(flag: bool | None, plant: str) -> bool:
    """``--video`` / ``--no-video``; neither: video with the MuJoCo plant. Without usable GL,
    an asked-for video is an error and a default one a one-line warning (the run goes on)."""
    if not (plant == "mujoco" if flag is None else flag):
        return False
    from mjnav.study.video import gl_problem  # imports MuJoCo, sets MUJOCO_GL first

    problem = gl_problem()
    if problem is None:
        return True
    if flag:
        raise UserError(f"--video: {problem}")
    print(f"mjnav: warning: no video: {problem}", file=sys.stderr)
    return False


SEED_MAX = 2**32 - 1  # numpy's SeedSequence takes any non-negative integer; a run dir's name too
SEEDS_MAX = 100_000


def check_seeds(first: int, count: int | None) -> None:
    """``--seed`` and ``--seeds``: a seed from 0 to `SEED_MAX`, at most `SEEDS_MAX` of them."""
    if not 0 <= first <= SEED_MAX:
        raise UserError(f"--seed {short(first)}: allowed: an integer from 0 to {SEED_MAX}")
    if count is None:
        return
    if not 1 <= count <= SEEDS_MAX:
        raise UserError(f"--seeds {short(count)}: allowed: an integer from 1 to {SEEDS_MAX}")
    if first + count - 1 > SEED_MAX:
        raise UserError(
            f"--seed {first} --seeds {count}: the last seed {first + count - 1} is above {SEED_MAX}"
        )


RUN_OUTPUTS = ("summary.json", "seed-*", "*.png", "*.mp4", "*.avi")  # what `run_seeds` writes


def writable_dir(out: Path) -> Path:
    """``--out``: a directory that exists or can be made, and can be written; else one line."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".mjnav-write-test"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise UserError(f"--out {out}: cannot write there: {exc.strerror}") from None
    return out


def prepare_out(out: Path, overwrite: bool) -> Path:
    """``--out`` of ``mjnav run``: a new or empty directory, or an earlier run's with
    ``--overwrite`` (its records, plots and videos removed first, so nothing stale stays beside
    the new ones). Anything else is refused with one line."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()):
        earlier = sorted({p for pattern in RUN_OUTPUTS for p in out.glob(pattern)})
        if not earlier:
            raise UserError(
                f"--out {out}: is not empty and holds no mjnav run; give a new or empty directory"
            )
        if not overwrite:
            runs = sum(p.is_dir() for p in earlier)
            raise UserError(
                f"--out {out}: holds an earlier run ({runs} seed record(s)); give --overwrite to "
                "replace it, or another --out"
            )
        for p in earlier:
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    return writable_dir(out)


def run_command(
    scenario: str,
    overrides: list[str],
    *,
    seeds: int,
    first_seed: int,
    out: Path | None,
    plot: bool,
    video: bool | None,
    overwrite: bool = False,
    port: str | None = None,
    mcap: bool = False,
    live: int | None = None,
    live_speed: float = 1.0,
) -> int:
    """``mjnav run``: the runs with a progress bar on a terminal, then the metrics table.
    ``port``: the ``--port`` option (already among the overrides); only for the serial plant.
    ``mcap``: ``run.mcap`` per seed; ``live``: the port of a Foxglove server streaming the runs
    at ``live_speed`` x real time (0: as fast as they go)."""
    check_seeds(first_seed, seeds)
    cfg = load_config(scenario, overrides)
    if port is not None and cfg.plant.kind != "serial":
        raise UserError(f"--port {port}: applies to --plant serial only (the plant is "
                        f"{cfg.plant.kind})")  # fmt: skip
    if video and cfg.plant.kind != "mujoco":
        raise UserError(
            f"--video: needs --plant mujoco (the {cfg.plant.kind} plant has no scene to render)"
        )
    check_available(cfg, scenario_source(scenario))
    if live is not None and (not 0 <= live <= 65535 or not live_speed >= 0):
        raise UserError(
            f"--live {live} --live-speed {live_speed}: allowed a port 0..65535 and a speed >= 0"
        )
    if mcap or live is not None:
        from mjnav.study.foxglove import sdk

        sdk()  # the optional extra, before anything is written
    with_video = video_wanted(video, cfg.plant.kind)
    out = out or Path("runs") / f"{cfg.scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    out = prepare_out(out, overwrite)
    seed_list = list(range(first_seed, first_seed + seeds))

    from tqdm import tqdm

    bar = tqdm(total=len(seed_list), desc="seeds", unit="run", disable=None, leave=False)
    steps = tqdm(
        total=cfg.scenario.time_limit,
        desc="sim time",
        unit="s",
        disable=None,
        leave=False,
        bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} s",
    )

    def on_step(t: float) -> None:
        steps.n = t
        steps.refresh() if int(t * 10) % 20 == 0 else None

    def on_run(_: dict[str, Any]) -> None:
        bar.update(1)
        steps.reset()

    server = live_log = None
    if live is not None:
        from mjnav.study.foxglove import start_live

        server, live_log = start_live(cfg, live, live_speed)
        print(
            f"live: open Foxglove, 'Open connection', ws://127.0.0.1:{server.port} "
            f"(layout: docs/foxglove-layout.json)",
            flush=True,
        )
    try:
        summary = run_seeds(
            cfg,
            seed_list,
            out,
            plot=plot,
            video=with_video,
            on_step=on_step,
            on_run=on_run,
            mcap=mcap,
            live=live_log,
        )
    finally:
        steps.close()
        bar.close()
        if server is not None:
            server.stop()
    print(
        f"{cfg.scenario.name}: plant={cfg.plant.kind} planner={cfg.planner.kind} "
        f"tracker={cfg.tracker.kind} sensing={cfg.sensing.kind} "
        f"disturbance={cfg.disturbance.model}"
    )
    print_table(summary)
    agg = summary["aggregate"]
    if cfg.planner.kind != "astar":  # say who did the work: a fallback's success is not ours
        print(
            f"success {agg['success_rate']:.2f}; with every plan by {cfg.planner.kind}: "
            f"{agg['success_rate_own_planner']:.2f} ({agg['runs_with_fallback']} of "
            f"{agg['runs']} run(s) needed the fallback)"
        )
    videos = " with video" if with_video else ""
    print(f"wrote {out / 'summary.json'} and {len(seed_list)} run record(s){videos} under {out}")
    return 0
