"""What the experiments share: a table row's configuration, running a set of runs with their
episodes, the experiments' per-run keys, rows of means, Markdown tables, and writing
``<name>.md`` / ``<name>.json``.

Definitions (ours where the paper gives none):
- prediction cost [s]: wall time of the run's first plan (the one plan of the static world);
  computation cost [s] (Table 3): the run's total planning wall time. OPTI's includes its A*
  warm start.
- plan steps: steps of the first plan at ``planner.dt``; control steps: steps of the control
  loop at ``loop.control_period`` (the robot's actual steps).
- distance: the driven path length; terminal error: |final position - target|.
- tracking error = bias: the mean over control steps of |actual position - planned position
  at the same time| (against the plan active then). The largest bias per step (Fig. 12) is
  the maximum of that distance over the seeds at each step.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.build import check_available
from mjnav.config import Config, config_to_dict, load_config
from mjnav.loop import Episode
from mjnav.metrics import own_planner_success
from mjnav.record import write_json
from mjnav.study.batch import run_seeds, summary_header
from mjnav.study.plotting import draw_shape
from mjnav.world import World

Columns = tuple[tuple[str, str, str], ...]  # (key in a row, header, format)

KIND_KEYS = {  # a table row's choices -> the configuration keys they set
    "plant": "plant.kind",
    "planner": "planner.kind",
    "tracker": "tracker.kind",
    "disturbance": "disturbance.model",
    "learning": "tracker.learning.enabled",
}


# --------------------------------------------------------------------------- running


def row_config(scenario: str, base: list[str], **kinds: Any) -> Config:
    """The configuration of one table row: its choices (``KIND_KEYS``) and its own overrides
    (``set=(...)``), then the user's ``--set`` (``base``), which wins."""
    fixed = list(kinds.pop("set", ()))
    extra = [
        f"{KIND_KEYS[k]}={str(v).lower()}" if isinstance(v, bool) else f'{KIND_KEYS[k]}="{v}"'
        for k, v in kinds.items()
    ]
    cfg = load_config(scenario, [*extra, *fixed, *base])
    check_available(cfg)
    return cfg


def run_set(
    cfg: Config, seeds: list[int], out: Path, video: bool
) -> tuple[dict[str, Any], list[Episode]]:
    """`run_seeds` with the in-memory episodes kept; adds the experiments' per-run keys."""
    episodes: list[Episode] = []
    summary = run_seeds(
        cfg,
        seeds,
        out,
        plot=False,
        video=video,
        on_episode=lambda _seed, ep: episodes.append(ep),
    )
    for run, ep in zip(summary["runs"], episodes, strict=True):
        run.update(extra_metrics(cfg, ep))
    write_json(out / "summary.json", summary)
    return summary, episodes


def extra_metrics(cfg: Config, ep: Episode) -> dict[str, Any]:
    first = ep.plans[0] if ep.plans else None
    bias = bias_per_step(ep)
    return {
        "prediction_cost_s": first.wall_time_s if first else None,
        "plan_steps": first.steps if first else None,
        "predicted_distance_m": first.info.get("predicted_distance_m") if first else None,
        "predicted_terminal_error_m": (
            first.info.get("predicted_terminal_error_m") if first else None
        ),
        "bias_m": float(bias.mean()) if len(bias) else None,
        "bias_max_m": float(bias.max()) if len(bias) else None,
        "fallbacks": sum(e["event"] == "fallback" for e in ep.events),
        "nlp_time_s_total": sum(float(p.info.get("nlp_time_s", 0.0)) for p in ep.plans),
        "plan_failures": sum(e["event"] == "plan_failure" for e in ep.events),
    }


def bias_per_step(ep: Episode) -> np.ndarray:
    """[m] |actual - planned position at the same time| per control step."""
    if not ep.poses:
        return np.zeros(0)
    p, r = np.array(ep.poses), np.array(ep.references)
    return np.hypot(p[:, 0] - r[:, 0], p[:, 1] - r[:, 1])


def mean(runs: list[dict[str, Any]], key: str) -> float | None:
    """Mean of ``key`` over the runs that have a finite value, None if none has."""
    vals = [r[key] for r in runs if r.get(key) is not None and np.isfinite(r[key])]
    return float(np.mean(vals)) if vals else None


def mean_row(label: str, runs: list[dict[str, Any]], keys: tuple[str, ...]) -> dict[str, Any]:
    """A table row: the label, the run count, the success rate and the mean of each key."""
    row: dict[str, Any] = {"row": label, "runs": len(runs)}
    row["success_rate"] = float(np.mean([r["success"] for r in runs])) if runs else None
    row["success_rate_own_planner"] = own_planner_success(runs) if runs else None
    row["fallback_plans"] = mean(runs, "fallback_plans")
    for k in keys:
        row[k] = mean(runs, k)
    return row


def ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else a / b


def run_sets(
    cfgs: dict[str, Config],
    labels: dict[str, str],
    keys: tuple[str, ...],
    paper: dict[str, dict],
    paper_row: Callable[[dict], dict[str, Any]],
    seeds: list[int],
    out: Path,
    video: bool,
) -> tuple[list[dict], dict[str, dict], dict[str, dict], dict[str, list[Episode]]]:
    """Each set's runs under ``out/<key>``: its row (source mjnav), the paper's row beside it
    where the paper has one (``paper_row`` maps the paper's values to our columns), and what
    the JSON keeps. Returns (rows, our row per key, sets for the JSON, episodes per key)."""
    rows, mine, result_sets, eps = [], {}, {}, {}
    for key, cfg in cfgs.items():
        summary, eps[key] = run_set(cfg, seeds, out / key, video)
        row = {**mean_row(labels[key], summary["runs"], keys), "source": "mjnav"}
        rows.append(row)
        mine[key] = row
        if key in paper:
            rows.append({"row": labels[key], "source": "paper", **paper_row(paper[key])})
        result_sets[key] = {"config": config_to_dict(cfg), "runs": summary["runs"], "row": row}
    return rows, mine, result_sets, eps


# --------------------------------------------------------------------------- writing


def cell(v: Any, spec: str) -> str:
    """One formatted table cell; ``-`` for a missing or non-finite value."""
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return spec.format(v)


def markdown_table(rows: list[dict[str, Any]], columns: Columns) -> str:
    lines = ["| " + " | ".join(h for _, h, _ in columns) + " |"]
    lines.append("|" + "|".join(" --- " for _ in columns) + "|")
    for row in rows:
        lines.append("| " + " | ".join(cell(row.get(k), s) for k, _, s in columns) + " |")
    return "\n".join(lines)


def header(name: str, cfg: Config, seeds: list[int], args_text: str) -> list[str]:
    """The lines that open ``<name>.md``: command, scenario, plant, sensing, seeds, versions."""
    import casadi

    import mjnav

    h = summary_header(cfg)
    return [
        f"# {name}: mjnav beside the paper (Zhu et al. 2018)",
        "",
        f"- command: `mjnav experiment {name} {args_text}`".rstrip(),
        f"- scenario {h['scenario']}, plant **{h['plant']}**, sensing **{h['sensing']}**, "
        f"seeds {seeds[0]}..{seeds[-1]} ({len(seeds)})",
        f"- RFNN rows: route **{cfg.planner.rfnn.route}**, readings "
        f"**{cfg.planner.rfnn.readings}** (`planner.rfnn.readings`; paper: each knob as printed)",
        f"- mjnav {mjnav.__version__}, casadi {casadi.__version__}, numpy {np.__version__}, "
        f"Python {sys.version.split()[0]}",
        "- paper values: ../shared/design/method-notes.md (last section) and the paper's "
        "Table 4; the paper's runs were Matlab on a 2.3 GHz i5, ours on this machine",
        "",
    ]


def finish(out: Path, name: str, md: list[str], figs: list[Path], result: dict) -> dict:
    """Write ``<name>.md`` (with the figures' names) and ``<name>.json``; returns ``result``."""
    if figs:
        md = [*md, "Figures: " + ", ".join(f"`{f.name}`" for f in figs), ""]
    (out / f"{name}.md").write_text("\n".join(md))
    write_json(out / f"{name}.json", result)
    return result


# --------------------------------------------------------------------------- figures


def draw_world(ax, cfg: Config, t: float = 0.0) -> None:
    """Arena, obstacles (moving ones orange) at ``t``, the target with its beta circle, start."""
    from matplotlib.patches import Circle

    world = World(cfg.world)
    xmin, xmax, ymin, ymax = world.bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k-", lw=1.2)
    for i, sh in enumerate(world.obstacles_at(t)):
        moving = cfg.world.obstacles[i].path is not None
        draw_shape(ax, sh, color="tab:orange" if moving else "0.45", alpha=0.4)
    tgt = world.target_position(t)
    ax.add_patch(Circle(tgt, cfg.loop.beta, color="tab:green", alpha=0.12))
    ax.plot(*tgt, "*", color="tab:green", ms=12)
    ax.plot(*cfg.world.start[:2], "ko", ms=5)
    ax.set_aspect("equal")
    ax.set_xlim(xmin - 0.3, xmax + 0.3)
    ax.set_ylim(ymin - 0.3, ymax + 0.3)
    ax.grid(alpha=0.3)


def driven_path(cfg: Config, ep: Episode) -> np.ndarray:
    """[m] (n, 2) the start and every position the robot reached."""
    start = np.asarray(cfg.world.start, float)[None, :2]
    return np.vstack([start, np.array(ep.poses)[:, :2]]) if ep.poses else start
