"""mjnav.world: exact shape geometry, waypoint paths, clearance with walls, obstacle motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjnav.config import ObstacleConfig, PathConfig, TargetConfig, WorldConfig, load_config
from mjnav.world import Shape, World, clearance_grid, path_position

C30, S30 = math.cos(math.pi / 6), math.sin(math.pi / 6)


def _local_to_world(box: Shape, lx: float, ly: float) -> tuple[float, float]:
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    return box.cx + c * lx - s * ly, box.cy + s * lx + c * ly


def _boundary_samples(sh: Shape, n: int = 40000) -> np.ndarray:
    """(n, 2) points evenly spaced along the boundary of a shape."""
    if sh.kind == "circle":
        a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        return np.column_stack([sh.cx + sh.radius * np.cos(a), sh.cy + sh.radius * np.sin(a)])
    hx, hy = sh.hx, sh.hy
    per = 4 * (hx + hy)
    s = np.linspace(0.0, per, n, endpoint=False)
    lx, ly = np.empty(n), np.empty(n)
    for i, si in enumerate(s):
        if si < 2 * hx:  # bottom edge, left to right
            lx[i], ly[i] = -hx + si, -hy
        elif si < 2 * hx + 2 * hy:  # right edge, bottom to top
            lx[i], ly[i] = hx, -hy + (si - 2 * hx)
        elif si < 4 * hx + 2 * hy:  # top edge, right to left
            lx[i], ly[i] = hx - (si - 2 * hx - 2 * hy), hy
        else:  # left edge, top to bottom
            lx[i], ly[i] = -hx, hy - (si - 4 * hx - 2 * hy)
    c, sn = np.cos(sh.yaw), np.sin(sh.yaw)
    return np.column_stack([sh.cx + c * lx - sn * ly, sh.cy + sn * lx + c * ly])


# --------------------------------------------------------------------------- signed distance


@pytest.mark.parametrize(
    ("px", "py", "expected"),
    [
        (4.0, 6.0, 4.5),  # 3-4-5 triangle from the centre, minus the radius
        (1.0, 2.5, 0.0),  # on the surface
        (1.2, 2.0, -0.3),  # inside
        (1.0, 2.0, -0.5),  # the centre
    ],
)
def test_circle_signed_distance(px, py, expected):
    circle = Shape("circle", 1.0, 2.0, radius=0.5)
    assert float(circle.signed_distance(px, py)) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("px", "py", "expected"),
    [
        (3.0, 0.0, 1.0),  # outside the +x face
        (0.0, -3.5, 2.5),  # outside the -y face
        (5.0, 5.0, 5.0),  # beyond the (2, 1) corner: hypot(3, 4)
        (-5.0, -5.0, 5.0),  # beyond the (-2, -1) corner
        (2.0, 1.0, 0.0),  # on the corner
        (2.0, 0.3, 0.0),  # on a face
        (0.5, 0.2, -0.8),  # inside, nearest the y faces
        (1.8, 0.0, -0.2),  # inside, nearest the +x face
        (0.0, 0.0, -1.0),  # the centre
    ],
)
def test_axis_aligned_box_signed_distance(px, py, expected):
    box = Shape("box", 0.0, 0.0, hx=2.0, hy=1.0)
    assert float(box.signed_distance(px, py)) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("lx", "ly", "expected"),
    [
        (3.0, 0.0, 1.0),
        (0.0, 1.75, 0.75),
        (4.0, 3.0, 2.0 * math.sqrt(2.0)),  # beyond the corner (2, 1) by (2, 2)
        (-2.5, -1.0, 0.5),
        (2.0, 1.0, 0.0),  # corner
        (-2.0, 1.0, 0.0),  # corner
        (0.0, 0.4, -0.6),
        (-1.9, 0.0, -0.1),
    ],
)
def test_rotated_box_signed_distance(lx, ly, expected):
    box = Shape("box", 1.0, -1.0, hx=2.0, hy=1.0, yaw=math.pi / 6)
    px, py = 1.0 + C30 * lx - S30 * ly, -1.0 + S30 * lx + C30 * ly
    assert float(box.signed_distance(px, py)) == pytest.approx(expected, abs=1e-12)


def test_rotated_box_differs_from_unrotated():
    """World point (4, -1) is 3 m along +x from the centre: 1 m out of the unrotated box, but
    the box rotated by 30 degrees sees it at local (3 cos30, -3 sin30)."""
    rotated = Shape("box", 1.0, -1.0, hx=2.0, hy=1.0, yaw=math.pi / 6)
    flat = Shape("box", 1.0, -1.0, hx=2.0, hy=1.0)
    lx, ly = 3 * C30, -3 * S30
    expected = math.hypot(lx - 2.0, abs(ly) - 1.0)
    assert float(flat.signed_distance(4.0, -1.0)) == pytest.approx(1.0, abs=1e-12)
    assert float(rotated.signed_distance(4.0, -1.0)) == pytest.approx(expected, abs=1e-12)


def test_signed_distance_is_vectorised():
    box = Shape("box", 0.0, 0.0, hx=2.0, hy=1.0)
    d = box.signed_distance(np.array([[3.0, 0.0], [5.0, 0.5]]), np.array([[0.0, 0.0], [5.0, 0.2]]))
    assert d.shape == (2, 2)
    np.testing.assert_allclose(d, [[1.0, -1.0], [5.0, -0.8]], atol=1e-12)


# --------------------------------------------------------------------------- closest point

SHAPES = [
    Shape("circle", 1.0, 2.0, radius=0.5),
    Shape("circle", -3.0, 0.5, radius=2.0),
    Shape("box", 0.0, 0.0, hx=2.0, hy=1.0),
    Shape("box", 1.0, -1.0, hx=2.0, hy=1.0, yaw=math.pi / 6),
    Shape("box", -0.5, 0.7, hx=0.3, hy=1.4, yaw=-2.2),
]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: f"{s.kind}-{s.yaw:.2f}-{s.hx}")
def test_closest_point_on_surface_and_nearest(shape):
    rng = np.random.default_rng(1234)
    boundary = _boundary_samples(shape)
    spacing = float(np.max(np.linalg.norm(np.diff(boundary, axis=0), axis=1)))
    size = shape.radius + shape.hx + shape.hy
    pts = np.column_stack([shape.cx, shape.cy]) + rng.uniform(-3 * size, 3 * size, (60, 2))
    inside_seen = 0
    for px, py in pts:
        cp = shape.closest_point(float(px), float(py))
        sd = float(shape.signed_distance(px, py))
        inside_seen += sd < 0
        # on the surface
        assert abs(float(shape.signed_distance(cp[0], cp[1]))) < 1e-12
        # at the signed distance from the point
        dist = math.hypot(cp[0] - px, cp[1] - py)
        assert dist == pytest.approx(abs(sd), abs=1e-12)
        # no boundary sample is nearer (up to the sampling spacing)
        brute = float(np.min(np.hypot(boundary[:, 0] - px, boundary[:, 1] - py)))
        assert dist <= brute + 1e-12
        assert brute - dist <= spacing
    assert inside_seen >= 1  # the sampling covered the inside too


def test_closest_point_hand_computed():
    box = Shape("box", 1.0, -1.0, hx=2.0, hy=1.0, yaw=math.pi / 6)
    # outside beyond the corner -> the corner
    np.testing.assert_allclose(
        box.closest_point(*_local_to_world(box, 4.0, 3.0)),
        _local_to_world(box, 2.0, 1.0),
        atol=1e-12,
    )
    # inside, nearest the -x face -> projected onto it
    np.testing.assert_allclose(
        box.closest_point(*_local_to_world(box, -1.9, 0.2)),
        _local_to_world(box, -2.0, 0.2),
        atol=1e-12,
    )
    circle = Shape("circle", 1.0, 2.0, radius=0.5)
    np.testing.assert_allclose(circle.closest_point(4.0, 6.0), [1.3, 2.4], atol=1e-12)


# --------------------------------------------------------------------------- paths

L_PATH = ((0.0, 0.0), (3.0, 0.0), (3.0, 4.0))  # 3 m then 4 m: 7 m open, 12 m closed


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (-1.0, (0.0, 0.0)),
        (0.0, (0.0, 0.0)),
        (2.0, (2.0, 0.0)),
        (3.0, (3.0, 0.0)),
        (5.0, (3.0, 2.0)),
        (7.0, (3.0, 4.0)),
        (10.0, (3.0, 4.0)),
        (1000.0, (3.0, 4.0)),
    ],
)
def test_path_stop(t, expected):
    path = PathConfig(waypoints=L_PATH, speed=1.0, mode="stop")
    np.testing.assert_allclose(path_position(path, t), expected, atol=1e-12)


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (0.0, (0.0, 0.0)),
        (5.0, (3.0, 2.0)),
        (7.0, (3.0, 4.0)),
        (8.0, (3.0, 3.0)),
        (11.0, (3.0, 0.0)),
        (12.0, (2.0, 0.0)),
        (14.0, (0.0, 0.0)),
        (15.0, (1.0, 0.0)),
        (22.0, (3.0, 3.0)),
        (23.5, (3.0, 1.5)),
    ],
)
def test_path_pingpong(t, expected):
    path = PathConfig(waypoints=L_PATH, speed=1.0, mode="pingpong")
    np.testing.assert_allclose(path_position(path, t), expected, atol=1e-12)


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (0.0, (0.0, 0.0)),
        (5.0, (3.0, 2.0)),
        (7.0, (3.0, 4.0)),
        (10.0, (1.2, 1.6)),
        (12.0, (0.0, 0.0)),
        (13.0, (1.0, 0.0)),
        (29.0, (3.0, 2.0)),
    ],
)
def test_path_loop(t, expected):
    path = PathConfig(waypoints=L_PATH, speed=1.0, mode="loop")
    np.testing.assert_allclose(path_position(path, t), expected, atol=1e-12)


def test_path_speed_scales_time():
    path = PathConfig(waypoints=L_PATH, speed=0.5, mode="stop")
    np.testing.assert_allclose(path_position(path, 4.0), (2.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(path_position(path, 10.0), (3.0, 2.0), atol=1e-12)


def test_path_degenerate():
    one = PathConfig(waypoints=((2.0, 3.0),), speed=1.0, mode="loop")
    still = PathConfig(waypoints=L_PATH, speed=0.0, mode="pingpong")
    np.testing.assert_array_equal(path_position(one, 5.0), (2.0, 3.0))
    np.testing.assert_array_equal(path_position(still, 5.0), (0.0, 0.0))


# --------------------------------------------------------------------------- world


def _world() -> World:
    return World(
        WorldConfig(
            bounds=(0.0, 10.0, 0.0, 8.0),
            start=(1.0, 1.0, 0.0),
            target=TargetConfig(position=(9.0, 7.0)),
            obstacles=(
                ObstacleConfig(shape="circle", center=(5.0, 4.0), radius=1.0),
                ObstacleConfig(shape="box", center=(8.0, 2.0), size=(2.0, 1.0), yaw=0.4),
                ObstacleConfig(
                    shape="circle",
                    radius=0.5,
                    path=PathConfig(waypoints=((2.0, 6.0), (5.0, 2.0)), speed=0.5, mode="pingpong"),
                ),
            ),
        )
    )


@pytest.mark.parametrize(
    ("p", "t", "dist", "idx"),
    [
        ((0.5, 3.0), 0.0, 0.5, -1),  # west wall nearest
        ((5.0, 7.5), 0.0, 0.5, -1),  # north wall nearest
        ((5.0, 2.5), 0.0, 0.5, 0),  # circle below its centre
        ((5.2, 4.0), 0.0, -0.8, 0),  # inside the circle
        ((2.0, 5.2), 0.0, 0.3, 2),  # the moving circle at its first waypoint
        ((5.0, 2.2), 10.0, -0.3, 2),  # moving circle at (5, 2) after 5 m; inside it
    ],
)
def test_clearance_includes_walls(p, t, dist, idx):
    d, i = _world().clearance(p, t)
    assert i == idx
    assert d == pytest.approx(dist, abs=1e-12)


def test_clearance_outside_arena_is_negative():
    d, i = _world().clearance((-0.5, 3.0), 0.0)
    assert (d, i) == (pytest.approx(-0.5, abs=1e-12), -1)


@pytest.mark.parametrize("t", [0.0, 3.3, 10.0])
def test_clearance_grid_equals_pointwise(t):
    w = _world()
    xs = np.linspace(-0.5, 10.5, 23)
    ys = np.linspace(-0.3, 8.2, 17)
    slow = np.array([[w.clearance((x, y), t)[0] for x in xs] for y in ys])
    fast = clearance_grid(xs, ys, w.bounds, w.obstacles_at(t))
    assert fast.shape == (len(ys), len(xs))
    np.testing.assert_allclose(fast, slow, atol=1e-12)
    np.testing.assert_allclose(w.signed_distance_grid(xs, ys, t), slow, atol=1e-12)


def test_signed_distance_grid_static_only_ignores_moving():
    w = _world()
    xs, ys = np.array([2.0]), np.array([5.8])  # 0.2 m inside the moving circle at t = 0
    assert float(w.signed_distance_grid(xs, ys, 0.0)[0, 0]) == pytest.approx(-0.3, abs=1e-12)
    static = float(w.signed_distance_grid(xs, ys, 0.0, static_only=True)[0, 0])
    assert static == pytest.approx(2.0, abs=1e-12)  # the west wall


def test_obstacle_velocities_equal_speed_times_direction():
    w = _world()
    direction = np.array([3.0, -4.0]) / 5.0
    v_out = w.obstacle_velocities(2.0)  # outbound, 1 m along the 5 m segment
    assert v_out.shape == (3, 2)
    np.testing.assert_allclose(v_out[:2], 0.0, atol=1e-12)
    np.testing.assert_allclose(v_out[2], 0.5 * direction, atol=1e-9)
    v_back = w.obstacle_velocities(14.0)  # 7 m: on the way back
    np.testing.assert_allclose(v_back[2], -0.5 * direction, atol=1e-9)


def test_obstacle_velocities_loop_second_segment():
    w = World(
        WorldConfig(
            obstacles=(
                ObstacleConfig(
                    radius=0.2,
                    path=PathConfig(waypoints=L_PATH, speed=0.25, mode="loop"),
                ),
            ),
        )
    )
    # 5 m at 0.25 m/s is 20 s: on the (3, 0) -> (3, 4) segment
    np.testing.assert_allclose(w.obstacle_velocities(20.0), [[0.0, 0.25]], atol=1e-9)
    # 10 m is on the closing (3, 4) -> (0, 0) segment
    np.testing.assert_allclose(w.obstacle_velocities(40.0), [[-0.15, -0.2]], atol=1e-9)


def test_world_target_and_flags():
    w = _world()
    assert w.n_obstacles == 3
    assert w.has_moving
    assert [w.is_moving(i) for i in range(3)] == [False, False, True]
    assert len(w.static_obstacles()) == 2
    np.testing.assert_array_equal(w.target_position(5.0), (9.0, 7.0))
    moving_target = World(
        WorldConfig(target=TargetConfig(path=PathConfig(waypoints=L_PATH, speed=1.0, mode="stop")))
    )
    np.testing.assert_allclose(moving_target.target_position(5.0), (3.0, 2.0), atol=1e-12)


def test_nearest_obstacle_excludes_walls():
    w = _world()
    p = np.array([3.0, 1.0])
    assert w.clearance(p, 10.0) == (pytest.approx(1.0, abs=1e-12), -1)  # the south wall
    d, point, idx = w.nearest_obstacle(p, 10.0)
    # the moving circle is at (5, 2) at t = 10, sqrt(5) m from p
    assert idx == 2
    assert d == pytest.approx(math.sqrt(5.0) - 0.5, abs=1e-12)
    toward = np.array([-2.0, -1.0]) / math.sqrt(5.0)
    np.testing.assert_allclose(point, np.array([5.0, 2.0]) + 0.5 * toward, atol=1e-12)


def test_clearance_along_is_the_pointwise_clearance_at_each_time():
    from mjnav.config import load_config

    world = World(load_config("paper-indoor").world)  # walls, boxes, moving robots
    rng = np.random.default_rng(0)
    xmin, xmax, ymin, ymax = world.bounds
    pts = np.column_stack([rng.uniform(xmin, xmax, 200), rng.uniform(ymin, ymax, 200)])
    times = rng.uniform(0.0, 60.0, 200)
    expected = [world.clearance(p, t)[0] for p, t in zip(pts, times, strict=True)]
    np.testing.assert_array_equal(world.clearance_along(pts, times), expected)
    assert world.has_moving


@pytest.mark.parametrize("scenario", ["paper-static", "paper-dynamic", "paper-indoor"])
def test_clearance_and_a_circles_distance_at_one_point_are_the_array_forms(scenario):
    """`World.clearance` (static shapes built once) and `Shape.signed_distance` of one float
    point (no arrays) give the values the arrays give, to the bit."""
    world = World(load_config(scenario).world)
    rng = np.random.default_rng(0)
    xmin, xmax, ymin, ymax = world.bounds
    for _ in range(300):
        px, py, t = (
            rng.uniform(xmin - 1, xmax + 1),
            rng.uniform(ymin - 1, ymax + 1),
            rng.uniform(0, 60),
        )
        best, idx = world.wall_distance(px, py), -1
        for i, sh in enumerate(world.obstacles_at(t)):
            d = float(sh.signed_distance(np.asarray(px), np.asarray(py)))
            fast = sh.signed_distance(float(px), float(py))
            assert type(fast) is np.float64 and float(fast) == d
            if d < best:
                best, idx = d, i
        assert world.clearance(np.array([px, py]), t) == (best, idx)


def test_clearance_of_a_still_world_is_the_shape_by_shape_loop():
    """A world without moving obstacles takes its shapes as arrays: the same distance and
    index as the loop over them (walls first, the first nearest shape when nearer)."""
    rng = np.random.default_rng(21)
    obstacles = []
    for _ in range(12):
        c = tuple(map(float, rng.uniform(1.0, 9.0, 2)))
        if rng.random() < 0.5:
            r = float(rng.uniform(0.1, 1))
            obstacles.append(ObstacleConfig(shape="circle", radius=r, center=c))
        else:
            size = tuple(map(float, rng.uniform(0.2, 2.0, 2)))
            obstacles.append(ObstacleConfig(shape="box", size=size, yaw=float(rng.uniform(-3, 3)),
                                            center=c))  # fmt: skip
    obstacles.append(obstacles[0])  # a tie: the first keeps it
    target = TargetConfig(position=(9.0, 7.0))
    w = World(WorldConfig(bounds=(0.0, 10.0, 0.0, 8.0), start=(0.5, 0.5, 0.0), target=target,
                          obstacles=tuple(obstacles)))  # fmt: skip
    assert w._arrays is not None
    shapes = w.obstacles_at(0.0)
    hit_shape = inside = 0
    for p in rng.uniform(-0.5, 10.5, size=(3000, 2)):
        px, py = float(p[0]), float(p[1])
        best, idx = w.wall_distance(px, py), -1
        for i, sh in enumerate(shapes):
            d = float(sh.signed_distance(px, py))
            if d < best:
                best, idx = d, i
        assert w.clearance(p, 0.0) == (best, idx)
        hit_shape += idx >= 0
        inside += best < 0 and idx >= 0
    assert hit_shape > 1000 and inside > 100
