"""``mjnav experiment plants``: the same scenarios, seeds and navigator on the kinematic and the
MuJoCo plant, side by side.

Writes under ``--out`` (default ``runs/plants-<date>-<time>``):
  plants.md                 the table (mean over seeds per scenario and plant)
  plants.json               the same numbers, and every run's metrics
  overlay-<scenario>.png    both plants' trajectories for every seed over the world
  <scenario>/<plant>/seed-<S>/   the usual run records (mjnav.record)

Wheel slip is the mean over control steps of the two wheels' |rim speed - ground speed|
[m/s] reported by the MuJoCo plant; the kinematic plant has none by construction (0).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjnav.build import build_navigator, check_available
from mjnav.config import Config, load_config
from mjnav.loop import Episode, run_episode
from mjnav.metrics import aggregate, run_metrics
from mjnav.record import RunRecord, write_json
from mjnav.study.plotting import draw_shape, pyplot, save_figure
from mjnav.types import PlantState
from mjnav.world import World

DEFAULT_SEEDS = 5
PLANTS = ("kinematic", "mujoco")
DEFAULT_SCENARIOS = ("paper-static", "paper-dynamic", "paper-indoor")
COLUMNS = (  # (key in a row, header, format)
    ("scenario", "scenario", "{}"),
    ("plant", "plant", "{}"),
    ("runs", "runs", "{}"),
    ("success_rate", "success", "{:.2f}"),
    ("tracking_error_m_mean", "track[m]", "{:.3f}"),
    ("terminal_error_m_mean", "term[m]", "{:.3f}"),
    ("path_length_m_mean", "path[m]", "{:.3f}"),
    ("wheel_slip_m_s_mean", "slip[m/s]", "{:.4f}"),
    ("plan_time_s_total_mean", "plan[s]", "{:.3f}"),
    ("control_time_ms_p50_mean", "ctl50[ms]", "{:.3f}"),
    ("real_time_factor_mean", "RTF", "{:.1f}"),
)


class SlipMeter:
    """Wraps a plant and keeps the mean |wheel slip| of its steps (the plant is unchanged;
    everything else is the plant's own: sensors, link, name)."""

    def __init__(self, plant: Any) -> None:
        self.plant = plant
        self.dt = plant.dt
        self.slips: list[float] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.plant, name)

    def reset(self, pose: np.ndarray) -> PlantState:
        self.slips = []
        return self.plant.reset(pose)

    def step(self, u: np.ndarray, brake: bool = False) -> PlantState:
        state = self.plant.step(u, brake)
        slip = state.wheel_slip if state.wheel_slip is not None else np.zeros(2)
        self.slips.append(float(np.mean(np.abs(slip))))
        return state

    def close(self) -> None:
        self.plant.close()

    @property
    def mean_slip(self) -> float:
        return float(np.mean(self.slips)) if self.slips else 0.0


def run_plants(
    scenarios: list[str],
    seeds: list[int],
    out: Path,
    *,
    overrides: list[str] | None = None,
    plot: bool = True,
) -> dict[str, Any]:
    """Run every scenario x plant x seed; returns ``{"rows": [...], "runs": [...]}``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows, all_runs = [], []
    configs = {
        (sc, plant): load_config(sc, [*(overrides or []), f'plant.kind="{plant}"'])
        for sc in scenarios
        for plant in PLANTS
    }
    for cfg in configs.values():
        check_available(cfg)
    for sc in scenarios:
        name = configs[(sc, PLANTS[0])].scenario.name  # a file's stem, or the built-in name
        episodes: dict[str, list[Episode]] = {}
        for plant in PLANTS:
            cfg = configs[(sc, plant)]
            runs, episodes[plant] = [], []
            for seed in seeds:
                metrics, ep = _one_run(cfg, seed, out / name / plant / f"seed-{seed}")
                runs.append(metrics)
                episodes[plant].append(ep)
            agg = aggregate(runs)
            rows.append({"scenario": name, "plant": plant, **agg})
            all_runs += [{"scenario": name, "plant": plant, **r} for r in runs]
        if plot:
            plot_overlay(configs[(sc, PLANTS[0])], episodes, seeds, out / f"overlay-{name}.png")
        result = {"seeds": seeds, "overrides": overrides or [], "rows": rows, "runs": all_runs}
        write_json(out / "plants.json", result)  # after each scenario: partial results stay
    (out / "plants.md").write_text(format_table(rows) + "\n")
    return result


def _one_run(cfg: Config, seed: int, run_dir: Path) -> tuple[dict[str, Any], Episode]:
    record = RunRecord(run_dir, cfg, seed)
    try:
        nav = build_navigator(cfg, seed)
        meter = SlipMeter(nav.plant)
        nav.plant = meter
        try:
            ep = run_episode(cfg, nav, record)
        finally:
            meter.close()
        metrics = run_metrics(cfg, ep, seed)
        metrics["wheel_slip_m_s"] = meter.mean_slip
        metrics["real_time_factor"] = ep.final_t / ep.wall_time_s if ep.wall_time_s > 0 else None
        record.finish(metrics)
    finally:
        record.close()
    return metrics, ep


def format_table(rows: list[dict[str, Any]]) -> str:
    """A Markdown table of the rows (means over seeds)."""

    def cell(row: dict[str, Any], key: str, spec: str) -> str:
        v = row.get(key)
        return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else spec.format(v)

    lines = ["| " + " | ".join(h for _, h, _ in COLUMNS) + " |"]
    lines.append("|" + "|".join(" --- " for _ in COLUMNS) + "|")
    for row in rows:
        lines.append("| " + " | ".join(cell(row, k, s) for k, _, s in COLUMNS) + " |")
    return "\n".join(lines)


def plot_overlay(
    cfg: Config, episodes: dict[str, list[Episode]], seeds: list[int], path: Path
) -> Path:
    """Both plants' trajectories, every seed, over the world at t = 0 (moving obstacles with
    their paths dotted)."""
    plt = pyplot()
    world = World(cfg.world)
    fig, ax = plt.subplots(figsize=(6.4, 6.4), dpi=110)
    xmin, xmax, ymin, ymax = world.bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k-", lw=1.5)
    for i, sh in enumerate(world.obstacles_at(0.0)):
        ob = cfg.world.obstacles[i]
        moving = ob.path is not None
        draw_shape(ax, sh, color="tab:orange" if moving else "0.45", alpha=0.4)
        if moving:
            wp = np.array(ob.path.waypoints)
            ax.plot(wp[:, 0], wp[:, 1], ":", color="tab:orange", lw=1)
    tgt = world.target_position(0.0)
    ax.add_patch(plt.Circle(tgt, cfg.loop.beta, color="tab:green", alpha=0.15))
    ax.plot(*tgt, "*", color="tab:green", ms=14, label="target")
    colors = {"kinematic": "tab:blue", "mujoco": "tab:red"}
    start = np.asarray(cfg.world.start)[None, :2]
    for plant, eps in episodes.items():
        for k, ep in enumerate(eps):
            p = np.vstack([start, np.array(ep.poses)[:, :2]]) if ep.poses else start
            ax.plot(
                p[:, 0],
                p[:, 1],
                "-",
                color=colors.get(plant, "k"),
                lw=1.2,
                alpha=0.7,
                label=f"{plant}" if k == 0 else None,
            )
            if ep.outcome == "collided":
                ax.plot(p[-1, 0], p[-1, 1], "x", color=colors.get(plant, "k"), ms=9, mew=2)
    ax.plot(*start[0], "o", color="k", label="start")
    ax.set_aspect("equal")
    ax.set_xlim(xmin - 0.3, xmax + 0.3)
    ax.set_ylim(ymin - 0.3, ymax + 0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"{cfg.scenario.name}: kinematic vs MuJoCo, {cfg.planner.kind}+{cfg.tracker.kind}, "
        f"{cfg.disturbance.model}, seeds {seeds[0]}..{seeds[-1]}  (x: collision)",
        fontsize=9,
    )
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, path)
    return path
