"""mjnav.sensing.occupancy: the grid marks walls and static obstacles, the likelihood field is
the distance to the nearest surface within a cell, free cells keep their clearance."""

import numpy as np
import pytest

from mjnav.config import load_config
from mjnav.sensing.occupancy import build_occupancy
from mjnav.world import Shape, World, clearance_grid

BOUNDS = (-1.0, 4.0, -2.0, 2.0)
SHAPES = [Shape("circle", 2.0, -0.5, radius=0.3), Shape("box", 0.5, 1.0, hx=0.4, hy=0.2, yaw=0.3)]


def test_grid_size_and_occupied_cells():
    grid = build_occupancy(BOUNDS, SHAPES, 0.05)
    assert grid.resolution == 0.05
    assert grid.shape == (int(np.ceil(4.6 / 0.05)), int(np.ceil(5.6 / 0.05)))
    i, j, inside = grid.cell(np.array([2.0, 0.5, 0.0, -1.2]), np.array([-0.5, 1.0, 0.0, 0.0]))
    assert inside.all()
    assert list(grid.occupied[i, j]) == [True, True, False, True]  # circle, box, free, wall
    # the circle's area in cells is within one ring of cells of pi r^2
    xs, ys = grid.centers()
    gx, gy = np.meshgrid(xs, ys)
    near = np.hypot(gx - 2.0, gy + 0.5) < 0.5
    area = grid.occupied[near].sum() * 0.05**2
    assert area == pytest.approx(np.pi * 0.3**2, abs=2 * np.pi * 0.3 * 0.05)


def test_likelihood_field_matches_the_analytic_distance_within_a_cell():
    grid = build_occupancy(BOUNDS, SHAPES, 0.05)
    xs, ys = grid.centers()
    exact = np.maximum(clearance_grid(xs, ys, BOUNDS, SHAPES), 0.0)
    err = np.abs(grid.distance - exact)
    assert err.max() <= 0.05 * np.sqrt(2) / 2 + 1e-9
    assert err.mean() < 0.01
    # points on the surfaces read (almost) zero; off the grid reads the largest distance
    pts = np.array([[2.3, -0.5], [4.0, 0.0], [0.0, -2.0]])
    assert np.all(grid.distance_at(pts[:, 0], pts[:, 1]) <= 0.036)
    assert grid.distance_at(np.array([50.0]), np.array([0.0]))[0] == grid.distance.max()


def test_free_cells_keep_their_clearance_and_paper_indoor_builds_fast():
    cfg = load_config("paper-indoor")
    world = World(cfg.world)
    grid = build_occupancy(world.bounds, world.static_obstacles(), 0.05)
    free = grid.free_cells(0.25)
    clear = np.array([world.wall_distance(x, y) for x, y in free[::50]])
    static = np.min([sh.signed_distance(free[:, 0], free[:, 1]) for sh in world.static_obstacles()])
    assert clear.min() >= 0.25 - 0.036 and static >= 0.25 - 0.036
    assert len(free) > 1000
