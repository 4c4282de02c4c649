"""mjnav.measurement.measure (eq. 53) and mjnav.types.wrap_angle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjnav.measurement import measure, measure_along, measure_reference
from mjnav.types import Scene, wrap_angle
from mjnav.world import Shape, ShapeDistances

PI = math.pi


def test_hand_computed_facing_x():
    obstacle = Shape("circle", 0.0, 5.0, radius=1.0)
    y = measure(np.array([0.0, 0.0, 0.0]), np.array([3.0, 4.0]), [obstacle], 10.0)
    np.testing.assert_allclose(y, [5.0, math.atan2(4.0, 3.0), 4.0, PI / 2], atol=1e-12)


def test_hand_computed_rotated_and_offset_pose():
    obstacle = Shape("circle", 0.0, 5.0, radius=1.0)
    y = measure(np.array([1.0, 1.0, PI / 2]), np.array([4.0, 5.0]), [obstacle], 10.0)
    d_o = math.hypot(1.0, 4.0) - 1.0
    theta_o = math.atan2(4.0, -1.0) - PI / 2
    np.testing.assert_allclose(y, [5.0, math.atan2(4.0, 3.0) - PI / 2, d_o, theta_o], atol=1e-12)


@pytest.mark.parametrize(
    ("heading", "target", "expected"),
    [
        (0.0, (-1.0, 1.0), 3 * PI / 4),  # behind-left
        (0.0, (-1.0, -1.0), -3 * PI / 4),  # behind-right
        (PI / 2, (-1.0, -1.0), 3 * PI / 4),  # -5pi/4 before wrapping: behind-left
        (PI / 2, (1.0, -1.0), -3 * PI / 4),  # behind-right
        (-PI / 2, (-1.0, 1.0), -3 * PI / 4),  # 5pi/4 before wrapping: behind-right
        (3.0, (1.0, 0.1), math.atan2(0.1, 1.0) - 3.0),  # small in front, heading near pi
    ],
)
def test_target_bearing_wraps(heading, target, expected):
    y = measure(np.array([0.0, 0.0, heading]), np.array(target), [], 10.0)
    assert -PI < y[1] <= PI
    assert y[1] == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("heading", "target"),
    [(0.0, (-2.0, 0.0)), (PI / 2, (0.0, -2.0)), (-PI / 2, (0.0, 2.0)), (PI, (2.0, 0.0))],
)
def test_target_exactly_behind_is_plus_pi(heading, target):
    y = measure(np.array([0.0, 0.0, heading]), np.array(target), [], 10.0)
    assert y[0] == pytest.approx(2.0, abs=1e-12)
    assert y[1] == PI


def test_obstacle_exactly_behind_is_plus_pi():
    y = measure(
        np.array([0.0, 0.0, 0.0]),
        np.array([5.0, 0.0]),
        [Shape("circle", -3.0, 0.0, radius=1.0)],
        10.0,
    )
    assert y[2] == pytest.approx(2.0, abs=1e-12)
    assert y[3] == PI


def test_distance_to_surface_not_centre():
    y = measure(
        np.array([0.0, 0.0, 0.0]),
        np.array([9.0, 9.0]),
        [Shape("circle", 3.0, 0.0, radius=1.0)],
        10.0,
    )
    assert y[2] == pytest.approx(2.0, abs=1e-12)  # the centre is 3 m away
    assert y[3] == pytest.approx(0.0, abs=1e-12)


def test_box_bearing_points_at_the_closest_surface_point():
    # the centre (4, 1) bears atan2(1, 4); the closest surface point (3, 0) bears 0
    box = Shape("box", 4.0, 1.0, hx=1.0, hy=3.0)
    y = measure(np.array([0.0, 0.0, 0.0]), np.array([9.0, 9.0]), [box], 10.0)
    assert y[2] == pytest.approx(3.0, abs=1e-12)
    assert y[3] == pytest.approx(0.0, abs=1e-12)
    corner = Shape("box", 3.0, 3.0, hx=1.0, hy=1.0)
    y = measure(np.array([0.0, 0.0, PI / 2]), np.array([9.0, 9.0]), [corner], 10.0)
    assert y[2] == pytest.approx(2.0 * math.sqrt(2.0), abs=1e-12)
    assert y[3] == pytest.approx(-PI / 4, abs=1e-12)


def test_nearest_of_several_obstacles():
    obstacles = [
        Shape("circle", 6.0, 0.0, radius=1.0),  # 5 m
        Shape("circle", 0.0, -3.0, radius=0.5),  # 2.5 m, to the right
        Shape("circle", -4.0, 0.0, radius=0.5),  # 3.5 m
    ]
    y = measure(np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0]), obstacles, 10.0)
    np.testing.assert_allclose(y, [1.0, 0.0, 2.5, -PI / 2], atol=1e-12)


@pytest.mark.parametrize(
    "obstacles",
    [[], [Shape("circle", 20.0, 0.0, radius=1.0)], [Shape("box", 0.0, 12.0, hx=1.0, hy=1.0)]],
)
def test_nothing_in_range(obstacles):
    y = measure(np.array([0.0, 0.0, 0.7]), np.array([3.0, 4.0]), obstacles, 10.0)
    np.testing.assert_allclose(y, [5.0, math.atan2(4.0, 3.0) - 0.7, 10.0, 0.0], atol=1e-12)


def test_max_range_cuts_off():
    obstacle = [Shape("circle", 6.0, 0.0, radius=1.0)]  # surface 5 m away
    far = measure(np.array([0.0, 0.0, PI / 2]), np.array([1.0, 0.0]), obstacle, 4.0)
    near = measure(np.array([0.0, 0.0, PI / 2]), np.array([1.0, 0.0]), obstacle, 6.0)
    assert (far[2], far[3]) == (4.0, 0.0)
    assert (near[2], near[3]) == (pytest.approx(5.0, abs=1e-12), pytest.approx(-PI / 2))


def test_inside_an_obstacle_gives_zero_distance():
    y = measure(
        np.array([0.2, 0.0, 0.0]),
        np.array([5.0, 0.0]),
        [Shape("circle", 0.0, 0.0, radius=1.0)],
        10.0,
    )
    assert y[2] == 0.0
    assert y[3] == pytest.approx(0.0, abs=1e-12)  # the nearest surface point is (1, 0)


def test_at_the_target():
    y = measure(np.array([2.0, 3.0, 1.0]), np.array([2.0, 3.0]), [], 10.0)
    assert (y[0], y[1]) == (0.0, 0.0)


def _scene(obstacles, target=(3.0, 4.0), field=None, static=None):
    return Scene(0.0, np.array(target), tuple(obstacles), (-10.0, 10.0, -10.0, 10.0), None,
                 field, static)  # fmt: skip


def test_measure_along_rows():
    states = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, PI / 2], [3.0, 0.0, PI]])
    obstacles = (Shape("circle", 0.0, 5.0, radius=1.0),)
    ys = measure_along(states, _scene(obstacles), 10.0)
    assert ys.shape == (3, 4)
    for s, row in zip(states, ys, strict=True):
        np.testing.assert_array_equal(row, measure(s, np.array([3.0, 4.0]), obstacles, 10.0))
    assert ys[2, 0] == pytest.approx(4.0, abs=1e-12)
    assert ys[2, 1] == pytest.approx(-PI / 2, abs=1e-12)


# --------------------------------------------------------------------------- wrap_angle


@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (0.0, 0.0),
        (1.0, 1.0),
        (-1.0, -1.0),
        (PI, PI),
        (-PI, PI),
        (2 * PI + 0.5, 0.5),
        (-2 * PI - 0.5, -0.5),
        (3 * PI / 2, -PI / 2),
        (-3 * PI / 2, PI / 2),
        (7.0, 7.0 - 2 * PI),
        (-7.0, -7.0 + 2 * PI),
        (100.0, 100.0 - 32 * PI),
    ],
)
def test_wrap_angle_scalar(a, expected):
    w = wrap_angle(a)
    assert isinstance(w, float)
    assert -PI < w <= PI
    assert w == pytest.approx(expected, abs=1e-12)


def test_wrap_angle_minus_pi_is_exactly_plus_pi():
    assert wrap_angle(-PI) == PI
    assert wrap_angle(PI) == PI


def test_wrap_angle_array():
    a = np.array([[0.0, -PI, 3 * PI / 2], [PI, 2 * PI + 0.25, -0.25]])
    w = wrap_angle(a)
    assert isinstance(w, np.ndarray)
    assert w.shape == (2, 3)
    np.testing.assert_allclose(w, [[0.0, PI, -PI / 2], [PI, 0.25, -0.25]], atol=1e-12)


def test_wrap_angle_range_on_random_angles():
    a = np.random.default_rng(3).uniform(-50.0, 50.0, 2000)
    w = wrap_angle(a)
    assert np.all(w > -PI) and np.all(w <= PI)
    k = (a - w) / (2 * PI)  # differs from a by a whole number of turns
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)


def test_measure_along_with_a_field_is_the_analytic_measurement_within_half_a_cell():
    """Static obstacles from the distance field, the others analytic: d_o within half a cell,
    theta_o within a few degrees away from ridges, the rest identical."""
    from mjnav.maps import DistanceField

    static = (Shape("circle", 0.0, 5.0, radius=1.0), Shape("box", -4.0, -3.0, hx=1.0, hy=0.5))
    moving = (Shape("circle", 5.0, -4.0, radius=0.5),)
    obstacles = static + moving
    field = DistanceField.from_shapes((-10.0, 10.0, -10.0, 10.0), static, 0.05)
    rng = np.random.default_rng(3)
    states = np.column_stack([rng.uniform(-8, 8, 300), rng.uniform(-8, 8, 300),
                              rng.uniform(-PI, PI, 300)])  # fmt: skip
    mask = np.array([True, True, False])
    fast = measure_along(states, _scene(obstacles, field=field, static=mask), 8.0)
    slow = measure_along(states, _scene(obstacles), 8.0)
    np.testing.assert_array_equal(fast[:, :2], slow[:, :2])
    assert np.abs(fast[:, 2] - slow[:, 2]).max() <= 0.025
    seen = slow[:, 2] < 8.0
    dth = np.abs((fast[seen, 3] - slow[seen, 3] + PI) % (2 * PI) - PI)
    assert np.percentile(dth, 90) < np.radians(3)
    assert np.all(fast[~seen, 2:] == slow[~seen, 2:])  # beyond the range: max_range and 0


def _random_shapes(rng: np.random.Generator, k: int) -> list[Shape]:
    shapes = []
    for _ in range(k):
        cx, cy = rng.uniform(-3, 3, 2)
        if rng.random() < 0.6:
            r = float(rng.uniform(0.05, 1.5))
            shapes.append(Shape("circle", float(cx), float(cy), radius=r))
        else:
            hx, hy = rng.uniform(0.05, 1.0, 2)
            shapes.append(Shape("box", float(cx), float(cy), hx=float(hx), hy=float(hy),
                                yaw=float(rng.uniform(-3, 3))))  # fmt: skip
    return shapes


def test_measure_with_leading_arrays_is_the_shape_by_shape_reference():
    """The map's shapes as arrays give eq. 53 to the bit: the nearest within range (the first
    of a tie), and inside overlapping obstacles the one the shape-by-shape loop ends on."""
    rng = np.random.default_rng(11)
    inside = ties = 0
    for _ in range(1500):
        shapes = _random_shapes(rng, int(rng.integers(0, 10)))
        if shapes and rng.random() < 0.2:
            shapes.append(shapes[0])  # a tie
            ties += 1
        lead = ShapeDistances(shapes[: int(rng.integers(0, len(shapes) + 1))])
        for _ in range(4):
            pose = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-4, 4)])
            target, max_range = rng.uniform(-5, 5, 2), float(rng.uniform(0.3, 6.0))
            y = measure(pose, target, shapes, max_range, lead)
            np.testing.assert_array_equal(y, measure_reference(pose, target, shapes, max_range))
            inside += any(s.signed_distance(*map(float, pose[:2])) < 0 for s in shapes)
    assert inside > 300 and ties > 100  # both rules were exercised


def test_shape_distances_are_signed_distance():
    rng = np.random.default_rng(12)
    for _ in range(300):
        shapes = _random_shapes(rng, int(rng.integers(1, 12)))
        px, py = map(float, rng.uniform(-4, 4, 2))
        want = [float(s.signed_distance(px, py)) for s in shapes]
        np.testing.assert_array_equal(ShapeDistances(shapes).distances(px, py), want)


def test_a_read_goal_replaces_only_the_target_terms():
    """``goal=`` (a beacon's reading) stands in for d_g, theta_g; d_o, theta_o are the
    geometry's, as without it."""
    obstacles = (Shape("circle", 2.0, 1.0, radius=0.4), Shape("box", -1.0, 0.5, hx=0.3, hy=0.2))
    pose, target = np.array([0.3, -0.2, 0.7]), np.array([4.0, 3.0])
    plain = measure(pose, target, obstacles, 5.0, ShapeDistances(obstacles))
    read = measure(pose, target, obstacles, 5.0, ShapeDistances(obstacles), (4.25, -0.125))
    assert read.tolist() == [4.25, -0.125, plain[2], plain[3]]
    assert plain[2] == pytest.approx(math.hypot(1.0, 0.5))  # the box's corner, nearer
