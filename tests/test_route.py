"""The route layer (mjnav/planning/route.py) and the RFNN changes of M11: the sub-goal, the plan
toward it, the stall between Table 1's d_o centres, and starts that differ."""

from __future__ import annotations

import numpy as np
import pytest

from mjnav.config import AStarConfig, RFNNConfig, RobotConfig
from mjnav.maps import DistanceField
from mjnav.planning import AStarPlanner
from mjnav.planning.rfnn import RFNNPlanner
from mjnav.planning.route import RoutedPlanner, along, segment_clearance, subgoal
from mjnav.types import Scene
from mjnav.world import Shape

BOUNDS = (-1.0, 8.0, -3.0, 3.0)


def _trap() -> tuple[Shape, ...]:
    """A U open toward the start: back wall at x = 3, arms along y = +-1.2 from x = 1.8."""
    return (
        Shape("box", 3.0, 0.0, hx=0.1, hy=1.3),
        Shape("box", 2.4, 1.2, hx=0.6, hy=0.1),
        Shape("box", 2.4, -1.2, hx=0.6, hy=0.1),
    )


def _scene(shapes, target=(6.0, 0.0), res=0.05) -> Scene:
    field = DistanceField.from_shapes(BOUNDS, shapes, res)
    return Scene(
        0.0,
        np.asarray(target, float),
        tuple(shapes),
        BOUNDS,
        np.zeros((len(shapes), 2)),
        field=field,
        static=np.ones(len(shapes), dtype=bool),
    )


def test_along_samples_every_step_and_keeps_the_vertices():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.55]])
    pts, s = along(path, 0.1)
    assert s[-1] == pytest.approx(1.55)
    assert np.allclose(pts[-1], [1.0, 0.55])
    assert any(np.allclose(p, [1.0, 0.0]) for p in pts)  # the corner is a candidate
    assert np.max(np.diff(s)) <= 0.1 + 1e-12


def test_segment_clearance_matches_the_analytic_distance():
    field = DistanceField.from_shapes(BOUNDS, (Shape("circle", 2.0, 1.0, radius=0.5),), 0.05)
    # the segment y = 0 passes 1.0 m from the centre: 0.5 m from the surface (walls 3 m away)
    c = segment_clearance(field, np.array([0.0, 0.0]), np.array([4.0, 0.0]))
    assert c == pytest.approx(0.5, abs=0.026)  # half a cell


def test_subgoal_is_the_farthest_point_in_line_of_sight():
    wall = Shape("box", 2.0, 0.5, hx=0.1, hy=1.5)  # from y = -1 to 2; the way is below it
    field = DistanceField.from_shapes(BOUNDS, (wall,), 0.05)
    path = np.array([[0.0, 0.0], [1.4, -1.6], [2.6, -1.6], [5.0, 0.0]])
    goal, kept, final = subgoal(path, field, lookahead=6.0, floor=0.30)
    assert not final
    assert kept >= 0.30
    # the farthest visible point lies past the first corner, before the wall's far side
    s_goal = along(path, 0.1)[1][np.argmin(np.hypot(*(along(path, 0.1)[0] - goal).T))]
    assert s_goal > np.hypot(1.4, 1.6)
    # and no point farther along the path keeps the sight clearance
    pts, s = along(path, 0.1)
    for p in pts[s > s_goal + 1e-9][::5]:
        assert segment_clearance(field, path[0], p) < 0.30


def test_subgoal_is_the_target_when_it_is_in_sight():
    field = DistanceField.from_shapes(BOUNDS, (), 0.05)
    path = np.array([[0.0, 0.0], [2.0, 0.0]])
    goal, _, final = subgoal(path, field, lookahead=3.0, floor=0.3)
    assert final and np.allclose(goal, [2.0, 0.0])


def _rfnn(**kw) -> RFNNPlanner:
    """The planner, its time budget (eq. 17) roomy: these tests ask what a plan is, not how
    long it takes (a busy machine must not make them a PlannerTimedOut)."""
    kw = {"time_budget": 30.0, **kw}
    return RFNNPlanner(RFNNConfig(**kw), RobotConfig(), 0.2, 10.0, np.random.default_rng(3))


def test_routed_plan_leaves_a_trap_the_single_layer_drives_into():
    scene = _scene(_trap())
    robot = RobotConfig()
    astar = AStarPlanner(AStarConfig(), robot, 0.2, 10.0)
    routed = RoutedPlanner(_rfnn(), astar, RFNNConfig(), robot, 10.0)
    plan = routed.plan(np.zeros(3), 0.0, scene)
    assert plan.planner == "rfnn" and plan.info["route"] == "grid"
    goal = np.array([plan.info["subgoal_x"], plan.info["subgoal_y"]])
    assert abs(goal[1]) > 1.2  # round an arm of the U, not into it
    clear = scene.clearance(plan.states[:, 0], plan.states[:, 1])
    assert clear.min() >= robot.radius + robot.safety_margin * 0.5 - 1e-6
    assert plan.renew_at is not None and plan.times[0] < plan.renew_at <= plan.t_end
    # the predicted y is against the real target, as the sensed one is (Delta of eq. 18)
    d = np.hypot(*(plan.states[:, :2] - scene.target).T)
    assert np.allclose(plan.measurements[:, 0], d)
    # the paper's single layer toward the target heads into the U
    single = _rfnn().plan(np.zeros(3), 0.0, replace_target(scene, scene.target))
    assert single.states[-1, 0] < 3.0 or abs(single.states[:, 1]).max() > 1.2


def replace_target(scene: Scene, target) -> Scene:
    from dataclasses import replace

    return replace(scene, target=np.asarray(target, float))


def _open_plan(d_o: float, **kw):
    """A plan along a row of small circles ``d_o`` [m] to the side (d_o stays ~constant)."""
    obs = tuple(Shape("circle", x, -d_o - 0.1, radius=0.1) for x in np.arange(-1, 12, 0.2))
    sc = Scene(0.0, np.array([10.0, 0.0]), obs, (-2.0, 12.0, -10.0, 10.0), np.zeros((len(obs), 2)))
    planner = _rfnn(start_speeds=(1.0,), **kw)
    return planner, planner.plan(np.zeros(3), 0.0, sc)


@pytest.mark.parametrize("d_o", [1.0, 2.0, 2.5, 3.0, 5.0])
def test_speed_does_not_stall_between_the_centres(d_o):
    planner, plan = _open_plan(d_o)
    assert plan.measurements[10, 2] == pytest.approx(d_o, abs=0.05)
    v = plan.commands[5:-10, 0]  # past the start's acceleration, before the goal's braking
    assert v.mean() >= 0.9 * planner.speed


def test_product_firing_stalls_at_2_5_m():
    """The cause, kept as eq. 7 prints it: both of Table 1's d_o memberships ~0 at 2.5 m."""
    planner, plan = _open_plan(2.5, firing="product")
    assert plan.commands[5:-10, 0].mean() < 0.6 * planner.speed


def test_the_single_layer_plans_as_the_paper_prints():
    """``route = "none"`` reads the paper as printed (``readings = "auto"``): its plan stalls
    beside the 2.5 m row as the product firing does; with mjnav's readings it does not."""
    planner, plan = _open_plan(2.5, route="none")
    assert planner.cfg.readings == "paper" and planner.cfg.firing == "product"
    assert plan.commands[5:-10, 0].mean() < 0.6 * planner.speed
    planner, plan = _open_plan(2.5, route="none", readings="mjnav")
    assert plan.commands[5:-10, 0].mean() >= 0.9 * planner.speed


def test_starts_differ_in_speed_and_the_warm_start_carries_the_weights():
    scene = _scene((Shape("circle", 3.0, 0.05, radius=0.4),))
    planner = _rfnn(start_speeds=(1.0, 0.75), starts=4)
    ro = planner.rollout(np.zeros(3), scene)
    assert ro.reached.all() and not ro.collided.any()
    k = 15  # 3 s in: start 0 at full speed is well ahead of start 1 at 3/4
    gap = np.hypot(*(ro.states[k, 0, :2] - ro.states[k, 1, :2]))
    assert gap > 0.3
    assert ro.steps[1] > 1.15 * ro.steps[0]
    plan = planner.plan(np.zeros(3), 0.0, scene)
    assert plan.info["best_start"] in (0, 2)  # equally short: the quicker (full speed) one
    t = plan.times[8]
    warm = planner.warm_weights(t)
    assert np.array_equal(warm, plan.info["weights"][8])
    again = planner.rollout(plan.states[8], scene, warm=warm)
    assert np.array_equal(again.weights[0, 0], warm)  # start 0 begins from the prior
    assert planner.warm_weights(plan.t_end + 1.0) is None  # outside the previous plan


def test_subgoal_keeps_the_routes_inflation_through_a_door():
    """A*'s shortcut rule: the line to the sub-goal enters no cell costlier than the route does,
    so through a 0.8 m door it stays in the door's middle (clearance of the footprint >= the
    safety margin and more), where the line of sight alone would graze the jamb."""
    from mjnav.planning.grid import inflated_cost

    wall = (Shape("box", 4.0, -1.7, hx=0.1, hy=1.3), Shape("box", 4.0, 1.7, hx=0.1, hy=1.3))
    field = DistanceField.from_shapes(BOUNDS, wall, 0.05)  # the door: y in [-0.4, 0.4]
    cost = inflated_cost(field.clearance_grid(), 0.05, radius=0.25, safety_margin=0.05)
    start = np.array([2.6, -1.0])
    path = np.array([start, [3.6, 0.0], [4.4, 0.0], [6.0, 1.0]])  # through the door's middle
    near, kept, _ = subgoal(path, field, lookahead=6.0, floor=0.30, cost=cost)
    far, kept_los, _ = subgoal(path, field, lookahead=6.0, floor=0.30)
    assert kept >= 0.335 - 1e-6  # no margin-priced cell: r + margin + half a cell diagonal
    assert kept_los < kept  # the line of sight alone passes nearer the jamb ...
    assert np.hypot(*(far - start)) > np.hypot(*(near - start))  # ... toward a farther point


def test_circle_is_not_narrowed_below_the_passage_for_a_robot_drawn_near_a_surface():
    """A robot 0.18 m from a circle's surface (inside A*'s soft inflation, where a disturbance
    or the last plan put it), passing it on the way to the target: the line of sight from the
    pose keeps less than the route ahead does, and the circle is sized on the route (the
    passage is open: no other surface within a metre), not narrowed toward the robot's own
    clearance (before: robot radius + twice the margin, 0.35 m, at every renewal)."""
    from mjnav.planning.route import PATH_STEP, SIGHT_STEP

    shapes = (Shape("circle", 2.0, 0.0, radius=0.5),)
    scene = _scene(shapes, target=(5.0, 1.2))
    robot = RobotConfig()
    astar = AStarPlanner(AStarConfig(), robot, 0.2, 10.0)
    routed = RoutedPlanner(_rfnn(), astar, RFNNConfig(), robot, 10.0)
    pose = np.array([1.22, 0.5, 0.3])  # 0.18 m of footprint clearance from the circle
    assert scene.clearance(pose[:1], pose[1:2])[0] - robot.radius == pytest.approx(0.18, abs=0.01)
    path, _ = routed.route(pose, scene)
    pts, s = along(path, PATH_STEP)
    ahead = pts[(s <= RFNNConfig().lookahead + 1e-9) & (s >= 0.5)]
    passage = float(np.min(scene.field.distance(ahead[:, 0], ahead[:, 1])))
    assert passage > robot.radius + 2 * robot.safety_margin + 0.03  # the route keeps more
    plan = routed.plan(pose, 0.0, scene)
    circle = plan.info["safety_circle_m"]
    assert circle >= passage - 0.5 * SIGHT_STEP - 1e-9
    assert circle > robot.radius + 2 * robot.safety_margin + 0.02
    clear = scene.clearance(plan.states[1:, 0], plan.states[1:, 1]) - robot.radius
    assert clear.min() >= robot.safety_margin


def test_reference_time_matches_the_speed_rule_integrated():
    """`reference_time` against a slow, obvious reference: V = min(speed, turn_rate d / 2)
    stepped at 1 ms until d reaches the end radius, after turning at turn_rate."""
    from mjnav.planning.route import reference_time

    speed, w, end = 0.6, 1.5, 0.2
    for way, turn in [(0.5, 0.0), (0.79, 1.0), (3.0, -2.5), (0.15, 0.3)]:
        d, t, h = way, abs(turn) / w, 1e-4
        while d > end:
            d -= h * min(speed, 0.5 * w * d)
            t += h
        assert reference_time(way, turn, speed, w, end) == pytest.approx(t, abs=2e-3)


class _StubRFNN:
    """A local planner whose n-th plan takes ``durations[n]`` seconds (None: fails); the real
    RFNN's plan, held at its end for that long."""

    def __init__(self, real: RFNNPlanner, durations) -> None:
        self.real, self.durations, self.calls = real, durations, []
        self.R0, self.speed, self.w_max = real.R0, real.speed, real.w_max
        self.previous = None

    def plan(self, pose, t, scene, *, R=None):
        from dataclasses import replace

        from mjnav.planning.rfnn.planner import RFNNPlanFailed

        seconds = self.durations[len(self.calls)]
        self.calls.append(R)
        if seconds is None:
            raise RFNNPlanFailed("no RFNN rollout of 8 reached the target clear: stub")
        plan = self.real.plan(pose, t, scene, R=R)
        n = round(seconds / 0.2)
        states = np.repeat(plan.states[-1:], n + 1, axis=0)
        self.previous = replace(
            plan, times=t + 0.2 * np.arange(n + 1), states=states, commands=np.zeros((n, 2))
        )
        return self.previous


def _routed_with(durations):
    shapes = (Shape("circle", 2.0, 0.0, radius=0.5),)
    scene = _scene(shapes, target=(5.0, 1.2))
    robot = RobotConfig()
    astar = AStarPlanner(AStarConfig(), robot, 0.2, 10.0)
    local = _StubRFNN(_rfnn(), durations)
    routed = RoutedPlanner(local, astar, RFNNConfig(), robot, 10.0)
    return routed, local, scene, np.array([1.22, 0.5, 0.3])


def test_a_wandering_plan_is_planned_again_with_the_narrow_circle_and_the_quicker_taken():
    routed, local, scene, pose = _routed_with([60.0, 2.0])  # the wide circle's wanders
    plan = routed.plan(pose, 0.0, scene)
    assert len(local.calls) == 2 and local.calls[1] < local.calls[0]
    assert plan.info["safety_circle_narrowed"] is True
    assert plan.info["safety_circle_m"] == pytest.approx(local.calls[1])
    assert plan.times[-1] == pytest.approx(2.0)
    assert local.previous.times[-1] == pytest.approx(2.0)  # the warm start is the plan taken


def test_a_plan_that_does_not_wander_is_taken_with_its_circle():
    routed, local, scene, pose = _routed_with([2.0, 1.0])
    plan = routed.plan(pose, 0.0, scene)
    assert len(local.calls) == 1 and plan.info["safety_circle_narrowed"] is False


def test_when_both_circles_wander_the_rfnn_fails_and_says_why():
    from mjnav.planning.rfnn.planner import RFNNPlanFailed

    routed, local, scene, pose = _routed_with([60.0, 50.0])
    with pytest.raises(RFNNPlanFailed, match=r"the RFNN's plan wanders: 50\.0 s to a sub-goal"):
        routed.plan(pose, 0.0, scene)
    assert len(local.calls) == 2


def test_when_the_wide_circle_fails_the_narrow_one_plans():
    routed, local, scene, pose = _routed_with([None, 2.0])
    plan = routed.plan(pose, 0.0, scene)
    assert len(local.calls) == 2 and plan.info["safety_circle_narrowed"] is True


def test_among_moving_obstacles_a_slow_plan_is_taken_as_it_is():
    """A plan may be slow because it waits for a crossing obstacle to pass: with an obstacle
    moving at 0.5 m/s in the scene the wide circle's 60 s plan is neither planned again nor
    refused."""
    from dataclasses import replace

    routed, local, scene, pose = _routed_with([60.0, 2.0])
    mover = Shape("circle", 4.0, -2.0, radius=0.3)
    scene = replace(
        scene,
        obstacles=(*scene.obstacles, mover),
        velocities=np.array([[0.0, 0.0], [0.0, 0.5]]),
        static=np.array([True, False]),
    )
    plan = routed.plan(pose, 0.0, scene)
    assert len(local.calls) == 1 and plan.times[-1] == pytest.approx(60.0)
    assert plan.info["safety_circle_narrowed"] is False


def _clutter(rng: np.random.Generator, n: int) -> tuple[Shape, ...]:
    """``n`` seeded circles and boxes in the arena."""
    out = []
    for _ in range(n):
        cx, cy = rng.uniform([0.5, -2.5], [7.0, 2.5])
        if rng.random() < 0.6:
            out.append(Shape("circle", cx, cy, radius=float(rng.uniform(0.1, 0.4))))
        else:
            hx, hy, yaw = rng.uniform([0.1, 0.1, -1.0], [0.5, 0.5, 1.0])
            out.append(Shape("box", cx, cy, hx=float(hx), hy=float(hy), yaw=float(yaw)))
    return tuple(out)


@pytest.mark.parametrize("seed", range(6))
def test_subgoal_kernel_is_the_numpy_search_to_the_bit(seed):
    """`subgoal`'s compiled candidate loop against `subgoal_reference` on A* routes through
    seeded clutter (circles and boxes), from starts near and far from surfaces, with and
    without the cost grid, at two floors: the same point, clearance (and its sign) and end
    flag."""
    from mjnav.errors import NoValidPath
    from mjnav.planning.route import subgoal_reference

    rng = np.random.default_rng(seed)
    scene = _scene(_clutter(rng, 12), target=(7.5, float(rng.uniform(-2, 2))))
    astar = AStarPlanner(AStarConfig(), RobotConfig(), 0.1, 5.0)
    cases = 0
    for _ in range(16):
        pose = np.array([*rng.uniform([-0.8, -2.8], [5.0, 2.8]), 0.0])
        if scene.field.distance(pose[:1], pose[1:2])[0] < 0.32:
            continue
        try:
            path, cost, _ = astar.path(pose, scene)
        except NoValidPath:
            continue
        for grid in (cost, None):
            for floor, reach in ((0.30, 3.0), (0.45, 3.0), (0.30, 9.0)):
                args = (path, scene.field, reach, floor, 0.5, grid, AStarConfig().resolution)
                (p, c, end), (q, d, end_ref) = subgoal(*args), subgoal_reference(*args)
                assert np.array_equal(p, q) and c == d and end == end_ref
                assert np.signbit(c) == np.signbit(d)
                cases += 1
    assert cases >= 16
