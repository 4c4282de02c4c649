"""mjnav.planning.opti: the OPTI baseline NLP (collision-free, eq. 52, bounds, typed failures)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mjnav.build import build_navigator
from mjnav.config import load_config
from mjnav.errors import PlanningFailure
from mjnav.planning import AStarPlanner
from mjnav.planning.opti import OptiFailure, OptiInfeasible, OptiPlanner, OptiSolveFailed
from mjnav.sensing.truth import scene_at
from mjnav.types import wrap_angle
from mjnav.world import World


def _planner(cfg):
    astar = AStarPlanner(cfg.planner.astar, cfg.robot, cfg.planner.dt, cfg.sensing.max_range)
    return OptiPlanner(cfg.planner.opti, cfg.robot, cfg.planner.dt, cfg.sensing.max_range, astar)


@pytest.fixture(scope="module")
def static_plan():
    cfg = load_config("paper-static", ['planner.kind="opti"'])
    world = World(cfg.world)
    scene = scene_at(world, 0.0)
    plan = _planner(cfg).plan(np.asarray(cfg.world.start, float), 0.0, scene)
    return cfg, world, plan


def test_plan_collision_free_on_paper_static(static_plan):
    cfg, world, plan = static_plan
    # dense check along the chords, not only at the samples the NLP constrains
    pts = []
    for a, b in zip(plan.states[:-1, :2], plan.states[1:, :2], strict=True):
        pts += [a + s * (b - a) for s in np.linspace(0.0, 1.0, 11)]
    pts = np.array(pts)
    clear = np.min(
        [sh.signed_distance(pts[:, 0], pts[:, 1]) for sh in world.obstacles_at(0.0)], axis=0
    )
    assert clear.min() >= cfg.robot.radius - 1e-6
    xmin, xmax, ymin, ymax = world.bounds
    assert np.all((pts[:, 0] > xmin + cfg.robot.radius) & (pts[:, 0] < xmax - cfg.robot.radius))
    assert np.all((pts[:, 1] > ymin + cfg.robot.radius) & (pts[:, 1] < ymax - cfg.robot.radius))
    terminal = np.hypot(*(plan.states[-1, :2] - world.target_position(0.0)))
    assert terminal <= cfg.planner.opti.terminal_tolerance + 1e-6
    assert plan.info["predicted_terminal_error_m"] == pytest.approx(terminal)
    assert plan.planner == "opti" and plan.wall_time_s > 0
    assert plan.info["nlp_time_s"] > 0 and plan.info["astar_time_s"] > 0


def test_plan_satisfies_eq52_and_bounds(static_plan):
    cfg, _, plan = static_plan
    dt, z, u = cfg.planner.dt, plan.states, plan.commands
    assert np.allclose(np.diff(plan.times), dt)
    pred = z[:-1, :2] + dt * np.column_stack(
        [u[:, 0] * np.cos(z[:-1, 2]), u[:, 0] * np.sin(z[:-1, 2])]
    )
    tol = 10 * cfg.planner.opti.tolerance
    assert np.abs(z[1:, :2] - pred).max() < tol
    assert np.abs(wrap_angle(z[1:, 2] - z[:-1, 2] - dt * u[:, 1])).max() < tol
    rb = cfg.robot
    assert u[:, 0].min() >= -tol and u[:, 0].max() <= rb.v_max + tol
    assert np.abs(u[:, 1]).max() <= rb.omega_max + tol
    wheels = np.abs(
        np.column_stack([u[:, 0] + rb.half_track * u[:, 1], u[:, 0] - rb.half_track * u[:, 1]])
    )
    assert wheels.max() <= rb.wheel_speed_max + tol
    # no longer than its A* warm start (it optimises the same path's length)
    assert plan.length_m <= plan.info["warm_start_distance_m"] + 1e-6


def test_too_few_steps_raise_typed_failure():
    # half the warm start's steps: the path cannot be driven within v_max -> infeasible NLP
    cfg = load_config("paper-static", ['planner.kind="opti"', "planner.opti.steps_scale=0.4"])
    scene = scene_at(World(cfg.world), 0.0)
    with pytest.raises(OptiFailure) as info:
        _planner(cfg).plan(np.asarray(cfg.world.start, float), 0.0, scene)
    assert isinstance(info.value, PlanningFailure)
    assert isinstance(info.value, OptiInfeasible | OptiSolveFailed)


def test_iteration_limit_raises_solve_failed():
    cfg = load_config("paper-static", ['planner.kind="opti"', "planner.opti.max_iter=1"])
    scene = scene_at(World(cfg.world), 0.0)
    with pytest.raises(OptiSolveFailed):
        _planner(cfg).plan(np.asarray(cfg.world.start, float), 0.0, scene)


def test_build_opti_falls_back_to_astar():
    cfg = load_config("paper-static", ['planner.kind="opti"', 'tracker.kind="pid"'])
    cfg = dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, kind="kinematic"))
    nav = build_navigator(cfg, 0)
    assert nav.planner.name == "opti" and nav.fallback.name == "astar"
