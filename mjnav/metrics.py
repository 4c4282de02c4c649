"""Per-run metrics (the keys of ``summary.json``) and their aggregate."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjnav.config import Config
from mjnav.loop import STOPPED_SPEED, Episode
from mjnav.types import Outcome
from mjnav.world import World


def run_metrics(cfg: Config, ep: Episode, seed: int) -> dict[str, Any]:
    world = World(cfg.world)
    poses = np.array(ep.poses) if ep.poses else np.zeros((0, 3))
    start = np.asarray(cfg.world.start, dtype=float)
    path = np.vstack([start[None, :2], poses[:, :2]]) if len(poses) else start[None, :2]
    path_length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    target = world.target_position(ep.final_t)
    terminal = float(np.hypot(*(ep.final_pose[:2] - target)))
    # footprint to the nearest surface at every step (exact, every shape and wall), the start
    clear = world.clearance_along(path, np.concatenate([[0.0], ep.times])) - cfg.robot.radius
    track = _tracking_errors(ep)
    collided = ep.outcome == Outcome.COLLIDED
    success = (
        ep.outcome == Outcome.REACHED
        and not collided
        and terminal <= cfg.loop.beta
        and ep.final_speed <= STOPPED_SPEED
        and ep.final_t <= cfg.scenario.time_limit + 1e-9
    )
    ms = np.array(ep.control_ms) if ep.control_ms else np.zeros(1)
    return {
        "seed": seed,
        "success": bool(success),
        "outcome": ep.outcome,
        "collided": collided,
        "steps": len(ep.poses),
        "sim_time_s": float(ep.final_t),
        "wall_time_s": float(ep.wall_time_s),
        "path_length_m": path_length,
        "terminal_error_m": terminal,
        "tracking_error_m": float(np.mean(track)) if len(track) else float("nan"),
        "min_clearance_m": float(clear.min()),
        "clearance_p05_m": float(np.percentile(clear, 5)),
        # steps where the footprint came closer to a surface than robot.safety_margin
        "clearance_violations": int(np.sum(clear[1:] < cfg.robot.safety_margin)),
        "plans": len(ep.plans),
        # who made them: a fallback's plan is not the configured planner's (say who did it)
        "plans_by": {
            name: sum(p.planner == name for p in ep.plans)
            for name in sorted({p.planner for p in ep.plans})
        },
        "fallback_plans": sum(p.planner != cfg.planner.kind for p in ep.plans),
        "plan_time_s_total": float(sum(p.wall_time_s for p in ep.plans)),
        "control_time_ms_p50": float(np.percentile(ms, 50)),
        "control_time_ms_p99": float(np.percentile(ms, 99)),
        **_tracker_metrics(ep),
        **_localization_metrics(cfg, ep),
    }


def _localization_metrics(cfg: Config, ep: Episode) -> dict[str, Any]:
    """[m] RMS and largest position error of the sensing's estimate against the true pose,
    for sensing that estimates (not ``truth``)."""
    if cfg.sensing.kind == "truth" or not ep.estimates:
        return {}
    err = np.hypot(*(np.array(ep.estimates)[:, :2] - np.array(ep.poses)[:, :2]).T)
    return {
        "localization_rmse_m": float(np.sqrt(np.mean(err**2))),
        "localization_max_m": float(err.max()),
    }


def _tracker_metrics(ep: Episode) -> dict[str, Any]:
    """``tube_exits`` (steps with J_min above the tube level, eq. 24; a step without an
    accepted solution reports None and is not counted), with ``solver = "sqp"`` the steps it
    handed over to the interior-point solver (``nmpc_sqp_handed_over``), and the solver's
    time, for trackers that report them in ``Control.info`` (the NMPC)."""
    out: dict[str, Any] = {}
    flags = [i["in_tube"] for i in ep.tracker_info if "in_tube" in i]
    if flags:
        out["tube_exits"] = int(sum(f is False for f in flags))
    statuses = [str(i.get("status", "")) for i in ep.tracker_info]
    sqp = [s for s in statuses if s.startswith("sqp ")]
    if sqp:  # solver = sqp: the steps it did not finish, solved by fatrop (or ipopt) instead
        out["nmpc_sqp_handed_over"] = sum(";" in s for s in sqp)
    ms = [i["solve_ms"] for i in ep.tracker_info if i.get("solve_ms") is not None]
    if ms:
        out["solve_time_ms_p50"] = float(np.percentile(ms, 50))
        out["solve_time_ms_p99"] = float(np.percentile(ms, 99))
    return out


def _tracking_errors(ep: Episode) -> np.ndarray:
    """[m] |actual - planned| position at the same time, against the plan active then."""
    if not ep.poses:
        return np.zeros(0)
    poses, refs = np.array(ep.poses), np.array(ep.references)
    return np.hypot(poses[:, 0] - refs[:, 0], poses[:, 1] - refs[:, 1])


def own_planner_success(runs: list[dict[str, Any]]) -> float:
    """The share of runs that succeeded with every plan made by the configured planner."""
    return float(np.mean([bool(r["success"]) and not r.get("fallback_plans", 0) for r in runs]))


def aggregate(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """``success_rate`` and the mean of every numeric run key (booleans excluded)."""
    if not runs:
        return {"runs": 0}
    out: dict[str, Any] = {
        "runs": len(runs),
        "success_rate": float(np.mean([r["success"] for r in runs])),
        # the runs the configured planner carried alone: a success with a fallback's plan in it
        # is the navigator's, not the planner's (say who did the work)
        "success_rate_own_planner": own_planner_success(runs),
        "runs_with_fallback": sum(int(r.get("fallback_plans", 0)) > 0 for r in runs),
    }
    for key, val in runs[0].items():
        if key == "seed" or isinstance(val, bool) or not isinstance(val, int | float):
            continue
        vals = [r[key] for r in runs if r.get(key) is not None and np.isfinite(r[key])]
        out[f"{key}_mean"] = float(np.mean(vals)) if vals else None
    mins = [r["min_clearance_m"] for r in runs if r.get("min_clearance_m") is not None]
    if mins:  # the near-misses of the worst runs, not hidden by the mean
        out["min_clearance_m_p05"] = float(np.percentile(mins, 5))
    return out
