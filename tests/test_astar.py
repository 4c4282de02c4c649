"""mjnav.planning.astar: optimal grid search, no corner cutting, typed failures, plans."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest

from mjnav.config import AStarConfig, RobotConfig, load_config
from mjnav.errors import GoalOccupied, NoValidPath, PlanningFailure, StartOccupied
from mjnav.measurement import measure_along
from mjnav.planning import AStarPlanner, astar_grid, time_path
from mjnav.types import Scene, wrap_angle
from mjnav.world import Shape, World

INF = np.inf
SQRT2 = math.sqrt(2.0)
MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]


def _step_ok(cost: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    dr, dc = b[0] - a[0], b[1] - a[1]
    if max(abs(dr), abs(dc)) != 1 or cost[b] == INF:
        return False
    # a diagonal may not cut a blocked corner
    return not (dr and dc and (cost[a[0], b[1]] == INF or cost[b[0], a[1]] == INF))


def _path_cost(cost: np.ndarray, path: list[tuple[int, int]]) -> float:
    total = 0.0
    for a, b in itertools.pairwise(path):
        assert _step_ok(cost, a, b), (a, b)
        total += (SQRT2 if a[0] != b[0] and a[1] != b[1] else 1.0) * cost[b]
    return total


def _dijkstra(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    rows, cols = cost.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, a = heapq.heappop(heap)
        if a in done:
            continue
        done.add(a)
        if a == goal:
            return d
        for dr, dc in MOVES:
            b = (a[0] + dr, a[1] + dc)
            if not (0 <= b[0] < rows and 0 <= b[1] < cols) or not _step_ok(cost, a, b):
                continue
            nd = d + (SQRT2 if dr and dc else 1.0) * cost[b]
            if nd < dist.get(b, INF):
                dist[b] = nd
                heapq.heappush(heap, (nd, b))
    return INF


# --------------------------------------------------------------------------- astar_grid


def test_open_grid_diagonal():
    path = astar_grid(np.ones((3, 3)), (0, 0), (2, 2))
    assert path == [(0, 0), (1, 1), (2, 2)]
    assert _path_cost(np.ones((3, 3)), path) == pytest.approx(2 * SQRT2)


def test_start_is_goal():
    assert astar_grid(np.ones((4, 4)), (2, 1), (2, 1)) == [(2, 1)]


def test_blocked_centre_forces_the_edge():
    cost = np.ones((3, 3))
    cost[1, 1] = INF
    path = astar_grid(cost, (0, 0), (2, 2))
    # every diagonal of a 3x3 grid touches the centre, so only 4 straight moves remain
    assert _path_cost(cost, path) == pytest.approx(4.0)
    assert len(path) == 5


def test_no_corner_cutting():
    cost = np.array([[1.0, INF], [1.0, 1.0]])
    path = astar_grid(cost, (0, 0), (1, 1))
    assert path == [(0, 0), (1, 0), (1, 1)]
    assert _path_cost(cost, path) == pytest.approx(2.0)


def test_diagonal_gap_is_closed():
    cost = np.array([[1.0, INF], [INF, 1.0]])  # two cells touching only at a corner
    with pytest.raises(NoValidPath, match=r"from cell \(0, 0\) to cell \(1, 1\)"):
        astar_grid(cost, (0, 0), (1, 1))


def test_cost_is_that_of_the_cell_entered():
    cost = np.array([[1.0, 5.0, 1.0]])
    assert _path_cost(cost, astar_grid(cost, (0, 0), (0, 2))) == pytest.approx(6.0)
    detour = np.array([[1.0, 5.0, 1.0], [1.0, 1.0, 1.0]])
    path = astar_grid(detour, (0, 0), (0, 2))
    assert _path_cost(detour, path) == pytest.approx(2 * SQRT2)  # around, beats 6


def test_wall_with_a_gap():
    cost = np.ones((5, 5))
    cost[:, 2] = INF
    cost[4, 2] = 1.0  # the gap, bottom row
    path = astar_grid(cost, (0, 0), (0, 4))
    # the gap can only be entered from (4, 1) and left to (4, 3) (no corner cutting):
    # (0,0) -> (4,1) is 3 + sqrt2, through the gap 2, (4,3) -> (0,4) is 3 + sqrt2
    assert path[path.index((4, 2)) - 1] == (4, 1)
    assert path[path.index((4, 2)) + 1] == (4, 3)
    assert _path_cost(cost, path) == pytest.approx(8 + 2 * SQRT2)
    assert _dijkstra(cost, (0, 0), (0, 4)) == pytest.approx(8 + 2 * SQRT2)


def test_blocked_goal_has_no_path():
    cost = np.ones((3, 3))
    cost[2, 2] = INF
    with pytest.raises(NoValidPath):
        astar_grid(cost, (0, 0), (2, 2))


@pytest.mark.parametrize("seed", range(8))
def test_optimal_against_dijkstra(seed):
    rng = np.random.default_rng(seed)
    rows, cols = rng.integers(8, 20, size=2)
    cost = rng.choice([1.0, 1.0, 1.0, 2.0, 8.0], size=(rows, cols)) + rng.uniform(
        0, 1, (rows, cols)
    )
    cost[rng.uniform(size=(rows, cols)) < 0.3] = INF
    free = np.argwhere(cost < INF)
    solved = unreachable = 0
    for _ in range(6):
        a, b = free[rng.choice(len(free), size=2, replace=False)]
        start, goal = (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))
        best = _dijkstra(cost, start, goal)
        if best == INF:
            unreachable += 1
            with pytest.raises(NoValidPath):
                astar_grid(cost, start, goal)
            continue
        solved += 1
        path = astar_grid(cost, start, goal)
        assert path[0] == start and path[-1] == goal
        assert _path_cost(cost, path) == pytest.approx(best, rel=1e-12)
    assert solved >= 1


# --------------------------------------------------------------------------- AStarPlanner

ROBOT = RobotConfig()  # radius 0.25


def _planner(resolution: float = 0.1) -> AStarPlanner:
    return AStarPlanner(AStarConfig(resolution=resolution), ROBOT, dt=0.2, max_range=10.0)


def _scene(target, obstacles, bounds=(0.0, 6.0, 0.0, 4.0)) -> Scene:
    return Scene(0.0, np.array(target, float), tuple(obstacles), bounds, None)


def test_start_occupied():
    scene = _scene((5.0, 2.0), [Shape("circle", 1.0, 2.0, radius=0.5)])
    with pytest.raises(StartOccupied, match=r"start \(1\.10, 2\.00\) m is within the robot"):
        _planner().plan(np.array([1.1, 2.0, 0.0]), 0.0, scene)


def test_goal_occupied():
    scene = _scene((5.0, 2.0), [Shape("box", 5.0, 2.2, hx=0.3, hy=0.3)])
    with pytest.raises(GoalOccupied, match=r"goal \(5\.00, 2\.00\) m is within the robot"):
        _planner().plan(np.array([1.0, 2.0, 0.0]), 0.0, scene)


def test_goal_near_the_wall_is_occupied():
    scene = _scene((5.9, 2.0), [])  # 0.1 m from the east wall, radius 0.25
    with pytest.raises(GoalOccupied):
        _planner().plan(np.array([1.0, 2.0, 0.0]), 0.0, scene)


def test_no_valid_path():
    wall = Shape("box", 3.0, 2.0, hx=0.2, hy=3.0)  # splits the arena
    scene = _scene((5.0, 2.0), [wall])
    with pytest.raises(NoValidPath) as info:
        _planner().plan(np.array([1.0, 2.0, 0.0]), 0.0, scene)
    assert isinstance(info.value, PlanningFailure)


def test_gap_too_narrow_for_the_robot():
    # two boxes leave a 0.4 m gap (y 1.8 .. 2.2): narrower than the 0.5 m footprint
    top = Shape("box", 3.0, 3.2, hx=0.2, hy=1.0)
    bottom = Shape("box", 3.0, 0.8, hx=0.2, hy=1.0)
    scene = _scene((5.0, 2.0), [top, bottom])
    assert float(top.signed_distance(3.0, 2.0)) == pytest.approx(0.2, abs=1e-12)
    with pytest.raises(NoValidPath):
        _planner().plan(np.array([1.0, 2.0, 0.0]), 0.0, scene)


def test_gap_below_the_cell_margin_is_closed_on_a_coarse_grid():
    # the same 0.7 m gap on a 10 cm grid: the centre cells (y 1.95, 2.05) have 0.30 m < 0.32 m
    top = Shape("box", 3.0, 3.35, hx=0.2, hy=1.0)
    bottom = Shape("box", 3.0, 0.65, hx=0.2, hy=1.0)
    with pytest.raises(NoValidPath, match="no collision-free path"):  # the boxes meet the walls
        _planner(0.1).plan(np.array([1.0, 2.0, 0.0]), 0.0, _scene((5.0, 2.0), [top, bottom]))


def test_gap_wide_enough_for_the_robot():
    # a 0.7 m gap (y 1.65 .. 2.35) leaves 0.35 m on the centre line: passable on a 5 cm grid,
    # whose cells are lethal below radius + res/sqrt(2) = 0.285 m
    top = Shape("box", 3.0, 3.35, hx=0.2, hy=1.0)
    bottom = Shape("box", 3.0, 0.65, hx=0.2, hy=1.0)
    scene = _scene((5.0, 2.0), [top, bottom])
    plan = _planner(0.05).plan(np.array([1.0, 2.0, 0.0]), 0.0, scene)
    clearance = np.minimum(
        top.signed_distance(plan.states[:, 0], plan.states[:, 1]),
        bottom.signed_distance(plan.states[:, 0], plan.states[:, 1]),
    )
    assert clearance.min() >= ROBOT.radius
    np.testing.assert_allclose(plan.states[-1, :2], (5.0, 2.0), atol=1e-12)
    assert plan.length_m == pytest.approx(4.0, abs=1e-9)  # straight through


@pytest.fixture(scope="module")
def static_plan():
    cfg = load_config("paper-static")
    world = World(cfg.world)
    scene = Scene(
        0.0,
        world.target_position(0.0),
        tuple(world.obstacles_at(0.0)),
        world.bounds,
        world.obstacle_velocities(0.0),
    )
    planner = AStarPlanner(cfg.planner.astar, cfg.robot, cfg.planner.dt, cfg.sensing.max_range)
    pose = np.array(cfg.world.start, float)
    return cfg, scene, pose, planner.plan(pose, 0.0, scene)


def test_static_plan_is_collision_free(static_plan):
    cfg, scene, _, plan = static_plan
    assert plan.steps > 10
    clearance = np.min(
        [sh.signed_distance(plan.states[:, 0], plan.states[:, 1]) for sh in scene.obstacles], axis=0
    )
    assert clearance.min() >= cfg.robot.radius
    # and densely between the states, as the tracker follows state_at
    ts = np.linspace(plan.times[0], plan.t_end, 20 * plan.steps + 1)
    pts = np.array([plan.state_at(t)[:2] for t in ts])
    dense = np.min([sh.signed_distance(pts[:, 0], pts[:, 1]) for sh in scene.obstacles], axis=0)
    assert dense.min() >= cfg.robot.radius


def test_static_plan_starts_at_pose_and_ends_at_target(static_plan):
    _, scene, pose, plan = static_plan
    np.testing.assert_array_equal(plan.states[0], pose)
    np.testing.assert_allclose(plan.states[-1, :2], (7.0, 7.14), atol=1e-12)
    np.testing.assert_allclose(plan.states[-1, :2], scene.target, atol=1e-12)
    assert plan.info["predicted_terminal_error_m"] == pytest.approx(0.0, abs=1e-12)
    assert plan.planner == "astar"


def test_static_plan_timing(static_plan):
    cfg, _, _, plan = static_plan
    dt, speed = cfg.planner.dt, cfg.planner.astar.cruise_speed
    np.testing.assert_allclose(np.diff(plan.times), dt, atol=1e-12)
    assert plan.times[0] == 0.0
    steps = np.linalg.norm(np.diff(plan.states[:, :2], axis=0), axis=1)
    assert np.all(steps <= speed * dt + 1e-12)
    np.testing.assert_allclose(plan.commands[:, 0], steps / dt, atol=1e-12)
    # no shorter than the straight line, not much longer than going around three circles
    straight = math.hypot(7.0, 7.14)
    assert straight <= plan.length_m < 1.2 * straight
    assert plan.info["predicted_distance_m"] == pytest.approx(plan.length_m, abs=1e-12)


def test_static_plan_measurements(static_plan):
    cfg, scene, _, plan = static_plan
    expected = measure_along(plan.states, scene, cfg.sensing.max_range)
    np.testing.assert_allclose(plan.measurements, expected, atol=1e-12)


def test_static_plan_headings_follow_eq52(static_plan):
    cfg, _, _, plan = static_plan
    dt = cfg.planner.dt
    th = plan.states[:-1, 2] + dt * plan.commands[:, 1]
    np.testing.assert_allclose(wrap_angle(th - plan.states[1:, 2]), 0.0, atol=1e-9)


def test_static_plan_commands_reproduce_states_via_eq52(static_plan):
    cfg, _, _, plan = static_plan
    dt = cfg.planner.dt
    z = plan.states
    v, w = plan.commands[:, 0], plan.commands[:, 1]
    pred = np.column_stack(
        [
            z[:-1, 0] + dt * v * np.cos(z[:-1, 2]),
            z[:-1, 1] + dt * v * np.sin(z[:-1, 2]),
            z[:-1, 2] + dt * w,
        ]
    )
    err = pred - z[1:]
    err[:, 2] = wrap_angle(err[:, 2])
    assert np.max(np.abs(err)) < 1e-9


def test_time_path_corner_follows_eq52():
    """An L-shaped path at 0.5 m/s, dt = 1 s: states (0,0) (0.5,0) (1,0) (1,0.5) (1,1). From
    (1, 0) the command must drive +y, so the heading of state 2 must be pi/2."""
    times, states, commands = time_path(
        np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), np.zeros(3), 0.0, 0.5, 1.0
    )
    np.testing.assert_allclose(
        states[:, :2], [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]], atol=1e-12
    )
    np.testing.assert_allclose(times, [0, 1, 2, 3, 4], atol=1e-12)
    nxt = states[2, :2] + commands[2, 0] * np.array([np.cos(states[2, 2]), np.sin(states[2, 2])])
    np.testing.assert_allclose(nxt, states[3, :2], atol=1e-9)


def test_compiled_lower_equals_the_shape_by_shape_reference():
    """The A* grid's clearance lowered to moving and swept shapes (circles, rotated boxes,
    shapes half outside the grid): the compiled kernel gives the reference's values to the
    bit, and leaves cells beyond reach alone."""
    from mjnav.planning.astar import lower, lower_reference
    from mjnav.world import Shape

    rng = np.random.default_rng(7)
    xs, ys = np.arange(-2.0 + 0.05, 4.0, 0.1), np.arange(-1.0 + 0.05, 3.0, 0.1)
    shapes = [Shape("circle", float(rng.uniform(-3, 5)), float(rng.uniform(-2, 4)),
                    radius=float(rng.uniform(0.1, 0.6))) for _ in range(8)]  # fmt: skip
    shapes += [Shape("box", float(rng.uniform(-3, 5)), float(rng.uniform(-2, 4)),
                     hx=float(rng.uniform(0.1, 0.5)), hy=float(rng.uniform(0.1, 0.5)),
                     yaw=float(rng.uniform(-np.pi, np.pi))) for _ in range(8)]  # fmt: skip
    start = rng.uniform(0.2, 3.0, (len(ys), len(xs)))
    fast, slow = start.copy(), start.copy()
    lower(fast, xs, ys, shapes, 0.45)
    lower_reference(slow, xs, ys, shapes, 0.45)
    assert np.array_equal(fast, slow)
    assert 0 < np.count_nonzero(fast != start) < start.size  # lowered somewhere, not everywhere
    empty = start.copy()
    lower(empty, xs, ys, [], 0.45)
    assert np.array_equal(empty, start)


def test_a_static_scenes_grid_is_made_once_and_is_a_fresh_planners():
    """Scenes with nothing but their field are given copies of one grid, the values of a new
    planner's; a detected obstacle or another field makes them anew."""
    from mjnav.maps.field import DistanceField

    bounds = (0.0, 6.0, 0.0, 4.0)
    static = (Shape("circle", 3.0, 2.0, radius=0.5), Shape("box", 1.5, 1.0, hx=0.3, hy=0.2))
    field = DistanceField.from_shapes(bounds, static, 0.1)
    cfg, robot = AStarConfig(resolution=0.1), RobotConfig()

    def scene(f, extra=()):
        obstacles = static + tuple(extra)
        mask = np.array([True] * len(static) + [False] * len(extra))
        return Scene(0.0, np.array([5.5, 3.5]), obstacles, bounds, None, f, mask)

    planner = AStarPlanner(cfg, robot, 0.1, 5.0)
    first = planner.grid(scene(field), np.array([0.5, 0.5]))
    again = planner.grid(scene(field), np.array([2.0, 3.0]))
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    first[3][:] = 7.0  # the caller's copy
    assert np.array_equal(planner.grid(scene(field))[3], again[3])
    first = again
    fresh = AStarPlanner(cfg, robot, 0.1, 5.0).grid(scene(field), np.array([0.5, 0.5]))
    assert all(np.array_equal(a, b) for a, b in zip(first, fresh, strict=True))
    seen = planner.grid(scene(field, [Shape("circle", 4.5, 1.0, radius=0.3)]))
    assert np.isinf(seen[3]).sum() > np.isinf(first[3]).sum()
    other = DistanceField.from_shapes(bounds, static[:1], 0.1)
    anew = planner.grid(scene(other))
    assert anew[3] is not first[3] and np.isinf(anew[3]).sum() < np.isinf(first[3]).sum()
    path, cost, cells = planner.path(np.array([0.5, 0.5]), scene(other))
    assert np.array_equal(cost, anew[3]) and cells > 10 and np.array_equal(path[-1], [5.5, 3.5])
