"""mjnav.maps: the signed distance field against analytic distances (circles, rotated boxes,
walls), its gradient against finite differences, the numba lookups against NumPy, a field from
an occupancy mask against the field from shapes."""

from __future__ import annotations

import numpy as np
import pytest

from mjnav.maps import DistanceField
from mjnav.maps.kernels import field_clearance, field_distance, field_query
from mjnav.world import Shape, clearance_grid

BOUNDS = (-1.0, 5.0, -2.0, 3.0)
SHAPES = (
    Shape("circle", 1.0, 0.5, radius=0.4),
    Shape("circle", 3.1, -0.7, radius=0.075),
    Shape("box", 2.5, 1.6, hx=0.6, hy=0.2, yaw=0.7),
)
RES = 0.05


@pytest.fixture(scope="module")
def field():
    return DistanceField.from_shapes(BOUNDS, SHAPES, RES)


def _exact(x, y):
    return clearance_grid(np.atleast_1d(x), np.atleast_1d(y), BOUNDS, SHAPES)


def _points(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(BOUNDS[0], BOUNDS[1], n), rng.uniform(BOUNDS[2], BOUNDS[3], n)


def _mask_field(field):
    """The occupancy of SHAPES at the field's nodes and the field built from that mask."""
    ny, nx = field.shape
    gx, gy = np.meshgrid(*field.nodes())
    occupied = np.zeros((ny, nx), dtype=bool)
    for sh in SHAPES:
        occupied |= sh.signed_distance(gx, gy) <= 0
    return occupied, DistanceField.from_mask(occupied, BOUNDS, RES)


def test_nodes_are_the_exact_signed_distances_at_cell_centres(field):
    ny, nx = field.shape
    assert (nx, ny) == (120, 100)  # 6 m x 5 m at 5 cm
    assert (field.x0, field.y0) == (pytest.approx(-0.975), pytest.approx(-1.975))
    xs, ys = field.nodes()
    np.testing.assert_allclose(np.diff(xs), RES) and np.testing.assert_allclose(np.diff(ys), RES)
    np.testing.assert_array_equal(field.clearance_grid(), clearance_grid(xs, ys, BOUNDS, SHAPES))
    far = clearance_grid(xs, ys, (-1e9, 1e9, -1e9, 1e9), SHAPES)  # obstacles only
    np.testing.assert_array_equal(field.values, far)


def test_the_clearance_grid_is_computed_once_and_handed_out_as_a_copy(field):
    xs, ys = field.nodes()
    first = field.clearance_grid()
    first[:] = -7.0  # the A* grid lowers its copy in place: the next caller must not see it
    again = field.clearance_grid()
    np.testing.assert_array_equal(again, clearance_grid(xs, ys, BOUNDS, SHAPES))
    assert again is not field.clearance_grid() and again.flags.writeable


def test_between_nodes_within_half_a_cell_of_the_analytic_distance(field):
    x, y = _points()
    exact = np.array([_exact(a, b)[0, 0] for a, b in zip(x, y, strict=True)])
    err = np.abs(field.distance(x, y) - exact)
    outside = exact > 0
    assert err[outside].max() <= RES / 2
    assert np.median(err) < 0.002  # away from the ridges it is much closer
    # inside, the cone of a circle's centre or a box's axis is a kink: there the bound is the
    # one of any 1-Lipschitz function, the distance to the farthest node of the cell
    assert err.max() <= RES * np.sqrt(0.5) + 1e-12
    for p, want in (((1.0, 0.5), -0.4), ((2.5, 1.6), -0.2), ((4.99, 0.0), 0.01)):
        assert field.distance(*p) == pytest.approx(want, abs=RES * np.sqrt(0.5) + 1e-12)
    assert field.distance(1.0, 0.5) < 0 and field.distance(2.5, 1.6) < 0


def _obstacles(x, y):
    return np.min([sh.signed_distance(x, y) for sh in SHAPES], axis=0)


def test_gradient_against_finite_differences_of_the_analytic_distance(field):
    x, y = _points(2000, seed=1)
    h = 1e-4
    gx = (_obstacles(x + h, y) - _obstacles(x - h, y)) / (2 * h)
    gy = (_obstacles(x, y + h) - _obstacles(x, y - h)) / (2 * h)
    g = field.obstacle_gradient(x, y)
    # away from ridges (the medial axis, where the nearest surface switches) and surfaces'
    # corners the gradient of the field is the analytic one to a few percent
    clear = _ridge_free(x, y, walls=False)
    err = np.hypot(g[clear, 0] - gx[clear], g[clear, 1] - gy[clear])
    assert clear.mean() > 0.8
    assert np.percentile(err, 95) < 0.05
    # with the walls: the unit normal of the nearest surface, obstacle or wall
    full = _ridge_free(x, y, walls=True)
    cx = (_exact(x + h, y).diagonal() - _exact(x - h, y).diagonal()) / (2 * h)
    cy = (_exact(x, y + h).diagonal() - _exact(x, y - h).diagonal()) / (2 * h)
    n = field.normal(x, y)
    np.testing.assert_allclose(np.hypot(n[:, 0], n[:, 1]), 1.0)
    err = np.hypot(n[full, 0] - cx[full], n[full, 1] - cy[full])
    assert full.mean() > 0.7 and np.percentile(err, 95) < 0.05


def _ridge_free(x, y, gap=0.1, walls=True):
    """Points whose nearest and second-nearest surfaces (shapes, and the four walls) differ
    by more than ``gap``: the distance is smooth there."""
    d = [sh.signed_distance(x, y) for sh in SHAPES]
    xmin, xmax, ymin, ymax = BOUNDS
    if walls:
        d += [x - xmin, xmax - x, y - ymin, ymax - y]
    d = np.sort(np.array(d), axis=0)
    return (d[1] - d[0] > gap) & (np.abs(d[0]) > 0.05)


def test_numba_lookups_equal_numpy(field):
    arrays = field.arrays()
    x, y = _points(500, seed=2)
    x = np.concatenate([x, [BOUNDS[0] - 1.0, BOUNDS[1] + 1.0]])  # off the grid: its edge
    y = np.concatenate([y, [BOUNDS[2] - 1.0, BOUNDS[3] + 1.0]])
    d = field.obstacle_distance(x, y)
    n = field.obstacle_normal(x, y)
    clear = field.distance_reference(x, y)
    np.testing.assert_array_equal(field.distance(x, y), clear)  # the compiled batch
    for k in range(len(x)):
        assert field_distance(arrays, x[k], y[k]) == d[k]
        dk, nx, ny = field_query(arrays, x[k], y[k])
        assert (dk, nx, ny) == (d[k], n[k, 0], n[k, 1])
        assert field_clearance(arrays, x[k], y[k]) == clear[k]


def test_field_from_an_occupancy_mask_matches_the_field_from_shapes(field):
    occupied, from_mask = _mask_field(field)
    free = ~occupied
    # cell centres to cell edges: within one cell of the exact distance
    assert np.abs(from_mask.values[free] - field.values[free]).max() <= RES
    near = field.values < 1.0  # the nearer part, where it matters
    assert np.abs(from_mask.values[free & near] - field.values[free & near]).max() <= RES / 2
    assert np.all(from_mask.values[occupied] < 0)
    with pytest.raises(ValueError, match=r"occupancy grid \(3, 3\) != field grid \(100, 120\)"):
        DistanceField.from_mask(np.zeros((3, 3), bool), BOUNDS, RES)


def test_labels_name_the_nearest_shape_and_the_kernel_reads_them_alike(field):
    from mjnav.maps.kernels import field_label

    gx, gy = np.meshgrid(*field.nodes())
    each = np.array([sh.signed_distance(gx, gy) for sh in SHAPES])
    np.testing.assert_array_equal(field.labels, np.argmin(each, axis=0))
    x, y = _points(300, seed=4)
    lab = field.label(x, y)
    arrays = field.arrays()
    assert [field_label(arrays, a, b) for a, b in zip(x, y, strict=True)] == lab.tolist()
    assert field.label(1.0, 0.5) == 0 and field.label(2.5, 1.6) == 2  # inside circle 0, box 2
    empty = DistanceField.from_shapes(BOUNDS, (), RES)
    assert np.all(empty.labels == -1) and np.all(empty.values > 1e5)


def test_the_compiled_surface_equals_the_numpy_reference(field):
    """`surface` (numba) against `surface_reference` (NumPy), to the bit: shapes (circles and
    a rotated box, inside and out), the walls, points off the grid, a field from a mask (no
    shapes: the gradient's direction), scalars and 2-d arrays."""
    _, from_mask = _mask_field(field)
    x, y = _points(3000, seed=5)
    x = np.concatenate([x, [BOUNDS[0] - 1.0, BOUNDS[1] + 1.0, 1.0, 2.5]])
    y = np.concatenate([y, [BOUNDS[2] - 1.0, BOUNDS[3] + 1.0, 0.5, 1.6]])  # + two centres
    for f in (field, from_mask):
        d, n = f.surface(x, y)
        d0, n0 = f.surface_reference(x, y)
        np.testing.assert_array_equal(f.distance(x, y), f.distance_reference(x, y))
        np.testing.assert_array_equal(d, d0)
        np.testing.assert_array_equal(n, n0)
        d2, n2 = f.surface(x[:600].reshape(20, 30), y[:600].reshape(20, 30))
        assert d2.shape == (20, 30) and n2.shape == (20, 30, 2)
        np.testing.assert_array_equal(d2.ravel(), d0[:600])
        ds, ns = f.surface(x[7], y[7])
        assert ds.shape == () and ns.shape == (2,) and ds == d0[7]
    # which surface: a wall nearer than any shape, and the box's face from inside
    d, n = field.surface(np.array([-0.95, 2.5]), np.array([0.0, 1.6]))
    assert d[0] == pytest.approx(0.05) and n[0].tolist() == [1.0, 0.0]
    assert d[1] == pytest.approx(-0.2)
