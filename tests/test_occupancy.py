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


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")  # (NaN poses: NumPy's)
def test_returns_at_is_scan_points_and_distance_at_to_the_bit():
    """The compiled pass gives the world points of ``Scan.points`` and the field of
    ``distance_at`` there, bit for bit: random poses and scans, beams off the grid, and
    ranges that are not finite (not ``ok``), or a pose that is not (no cell: off the grid)."""
    from mjnav.sensing.lidar import Scan

    grid = build_occupancy((0.0, 6.0, 0.0, 4.0), [Shape("circle", 3.0, 2.0, radius=0.5)], 0.05)
    rng = np.random.default_rng(3)
    angles = -np.pi + 2 * np.pi * np.arange(180) / 180
    checked = 0
    for trial in range(400):
        pose = np.array([rng.uniform(-1, 7), rng.uniform(-1, 5), rng.uniform(-4, 4)])
        if trial % 50 == 0:
            pose[trial % 3] = np.nan
        ranges = rng.uniform(0.0, 9.0, angles.size)
        ranges[rng.random(angles.size) < 0.05] = np.inf
        ranges[rng.random(angles.size) < 0.05] = np.nan
        valid = rng.random(angles.size) < 0.8
        ok = valid & np.isfinite(ranges)
        offset = (float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.1, 0.1)))
        scan = Scan(0.0, angles, ranges, valid, 9.0, offset)
        ref_pts = Scan(0.0, angles, ranges, ok, 9.0, offset).points(pose)
        ref_d = grid.distance_at(ref_pts[:, 0], ref_pts[:, 1])
        pts, d = grid.returns_at(pose, scan, ok)
        assert pts.shape == ref_pts.shape and d.shape == ref_d.shape
        assert np.array_equal(pts, ref_pts, equal_nan=True)
        assert np.array_equal(d, ref_d)
        checked += int(ok.sum())
        # the NumPy path (other dtypes: big-endian float64 here, the same values) too
        wide = Scan(0.0, angles.astype(">f8"), ranges.astype(">f8"), valid, 9.0, offset)
        p2, d2 = grid.returns_at(pose, wide, ok)
        assert np.array_equal(p2, pts, equal_nan=True) and np.array_equal(d2, d)
    assert checked > 50_000
    far = Scan(0.0, angles, np.ones(180), np.ones(180, bool), 9.0)
    off = grid.returns_at(np.array([50.0, 0.0, 0.0]), far, np.ones(180, bool))[1]
    assert np.all(off == grid.distance_max)
