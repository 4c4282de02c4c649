"""mjnav.planning.grid: the compiled A* expands what the heapq reference does (the same cells on
the same grid), the compiled shortcut keeps what the reference keeps, and `route` plans through
a distance field with typed failures."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mjnav.config import load_config
from mjnav.errors import GoalOccupied, NoValidPath, StartOccupied
from mjnav.maps import DistanceField, static_field
from mjnav.planning import AStarPlanner
from mjnav.planning.astar import astar_grid, shortcut
from mjnav.planning.grid import MARGIN_COST, astar_cells, inflated_cost, route, shortcut_path
from mjnav.sensing.truth import scene_at
from mjnav.world import Shape, World, clearance_grid

SEEDS = range(12)


def _random_grid(seed: int, shape=(40, 55)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cost = rng.choice([1.0, 1.0, 1.0, 2.0, 8.0, np.inf], size=shape)
    cost[0, 0] = cost[-1, -1] = 1.0
    return cost


@pytest.mark.parametrize("seed", SEEDS)
def test_compiled_astar_returns_the_reference_cells(seed):
    cost = _random_grid(seed)
    goal = (cost.shape[0] - 1, cost.shape[1] - 1)
    try:
        ref = astar_grid(cost, (0, 0), goal)
    except NoValidPath:
        with pytest.raises(NoValidPath, match=r"^no collision-free path from cell \(0, 0\)"):
            astar_cells(cost, (0, 0), goal)
        return
    assert astar_cells(cost, (0, 0), goal) == ref


def test_the_random_grids_have_paths_and_walls():
    solved = 0
    for seed in SEEDS:
        try:
            astar_grid(_random_grid(seed), (0, 0), (39, 54))
            solved += 1
        except NoValidPath:
            pass
    assert 3 <= solved < len(SEEDS)  # both branches of the test above run


def _paper_static_grid():
    cfg = load_config("paper-static")
    world = World(cfg.world)
    scene = scene_at(world, 0.0, static_field(world, cfg.world.field_resolution))
    planner = AStarPlanner(cfg.planner.astar, cfg.robot, cfg.planner.dt, cfg.sensing.max_range)
    return cfg, scene, planner


def test_on_paper_static_the_grid_and_path_are_the_references():
    cfg, scene, planner = _paper_static_grid()
    xs, ys, clearance, cost = planner.grid(scene, np.zeros(2))
    # the field's nodes are the A* cells: the exact clearance the reference computes
    np.testing.assert_array_equal(clearance, clearance_grid(xs, ys, scene.bounds, scene.obstacles))
    res = cfg.planner.astar.resolution

    def cell(p):
        return int((p[1] - scene.bounds[2]) // res), int((p[0] - scene.bounds[0]) // res)

    start, goal = cell(cfg.world.start), cell(scene.target)
    cells = astar_cells(cost, start, goal)
    assert cells == astar_grid(cost, start, goal)
    pts = np.array([[xs[c], ys[r]] for r, c in cells])
    fast = shortcut_path(pts, cost, (scene.bounds[0], scene.bounds[2]), res)
    slow = shortcut(pts, lambda p: cost[cell(p)], res)
    np.testing.assert_array_equal(fast, slow)
    assert 3 <= len(fast) < len(pts) / 10  # it did shortcut


def test_the_safety_margin_moves_the_paper_static_path_by_at_most_a_cell():
    cfg, scene, planner = _paper_static_grid()
    with_margin = planner.plan(np.zeros(3), 0.0, scene)
    planner.robot = dataclasses.replace(cfg.robot, safety_margin=0.0)
    without = planner.plan(np.zeros(3), 0.0, scene)
    n = min(len(with_margin.states), len(without.states))
    gap = np.hypot(*(with_margin.states[:n, :2] - without.states[:n, :2]).T)
    assert gap.max() <= cfg.planner.astar.resolution
    clear = scene.clearance(with_margin.states[:, 0], with_margin.states[:, 1])
    assert clear.min() - cfg.robot.radius >= cfg.robot.safety_margin


def test_inflated_cost_levels():
    clearance = np.array([[0.0, 0.27, 0.3, 0.36, 0.5]])
    cost = inflated_cost(clearance, 0.05, radius=0.25, safety_margin=0.05, inflation=0.15)
    # lethal below 0.25 + 0.035; the margin up to 0.335; the soft inflation up to 0.4
    assert cost.tolist() == [[np.inf, np.inf, MARGIN_COST, 8.0, 1.0]]


def test_route_through_a_field_and_its_typed_failures():
    bounds = (0.0, 6.0, 0.0, 4.0)
    wall = (Shape("box", 3.0, 1.25, hx=0.1, hy=1.25), Shape("box", 3.0, 3.55, hx=0.1, hy=0.45))
    field = DistanceField.from_shapes(bounds, wall, 0.05)  # a door between y = 2.5 and 3.1
    path = route(field, np.array([1.0, 1.0]), np.array([5.0, 1.0]), radius=0.15)
    assert np.allclose(path[0], [1.0, 1.0]) and np.allclose(path[-1], [5.0, 1.0])
    seg = np.linspace(path[:-1], path[1:], 50, axis=1).reshape(-1, 2)
    assert field.distance(seg[:, 0], seg[:, 1]).min() >= 0.15  # through the door, clear
    assert seg[:, 1].max() > 2.5
    with pytest.raises(NoValidPath):
        route(field, np.array([1.0, 1.0]), np.array([5.0, 1.0]), radius=0.25)  # too narrow
    with pytest.raises(StartOccupied, match=r"^start \(3\.00, 1\.00\) m is within the robot"):
        route(field, np.array([3.0, 1.0]), np.array([5.0, 1.0]), radius=0.15)
    with pytest.raises(GoalOccupied, match=r"^goal \(3\.00, 3\.50\) m"):
        route(field, np.array([1.0, 1.0]), np.array([3.0, 3.5]), radius=0.15)
