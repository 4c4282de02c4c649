"""The navigation loop: reproducible, and the A* + PID baseline crosses paper-static."""

import dataclasses

import numpy as np
import pytest

from mjnav.build import build_navigator
from mjnav.config import load_config
from mjnav.loop import run_episode
from mjnav.metrics import run_metrics
from mjnav.record import read_jsonl
from mjnav.study.batch import run_seeds

# the paper's baseline on the kinematic plant: what these loop tests are about
BASELINE = ['plant.kind="kinematic"', 'planner.kind="astar"', 'tracker.kind="pid"']


def test_same_seed_gives_identical_step_records(tmp_path):
    cfg = load_config(
        "paper-dynamic", [*BASELINE, 'disturbance.model="d1"', "sensing.noise_distance=0.02"]
    )
    a = run_seeds(cfg, [3], tmp_path / "a", plot=False)
    b = run_seeds(cfg, [3], tmp_path / "b", plot=False)
    c = run_seeds(cfg, [4], tmp_path / "c", plot=False)

    def strip(rows):  # wall-clock timings differ between runs by nature
        return [{k: v for k, v in r.items() if k != "control_ms"} for r in rows]

    sa = strip(read_jsonl(tmp_path / "a" / "seed-3" / "steps.jsonl"))
    sb = strip(read_jsonl(tmp_path / "b" / "seed-3" / "steps.jsonl"))
    sc = strip(read_jsonl(tmp_path / "c" / "seed-4" / "steps.jsonl"))
    assert len(sa) > 50
    assert sa == sb
    assert sa != sc
    assert a["runs"][0]["path_length_m"] == b["runs"][0]["path_length_m"]
    assert c["runs"][0]["path_length_m"] != a["runs"][0]["path_length_m"]


def _batch(scenario, disturbance, seeds):
    cfg = load_config(scenario, [*BASELINE, f'disturbance.model="{disturbance}"'])
    out = []
    for seed in seeds:
        ep = run_episode(cfg, build_navigator(cfg, seed))
        out.append(run_metrics(cfg, ep, seed))
    return out


def test_astar_pid_paper_static_no_disturbance_5_of_5():
    runs = _batch("paper-static", "none", range(5))
    assert [r["success"] for r in runs] == [True] * 5
    assert not any(r["collided"] for r in runs)
    assert min(r["min_clearance_m"] for r in runs) > 0
    assert all(r["terminal_error_m"] <= 0.5 for r in runs)


def test_astar_pid_paper_static_d1_success_at_least_90_percent():
    runs = _batch("paper-static", "d1", range(20))
    assert np.mean([r["success"] for r in runs]) >= 0.9
    # the disturbance is real: tracking is worse than without it
    clean = _batch("paper-static", "none", [0])[0]["tracking_error_m"]
    assert np.mean([r["tracking_error_m"] for r in runs]) > 1.5 * clean


def test_episode_stops_at_time_limit():
    cfg = load_config("paper-static", [*BASELINE, "scenario.time_limit=3.0"])
    ep = run_episode(cfg, build_navigator(cfg, 0))
    assert ep.outcome == "timeout"
    assert ep.final_t == pytest.approx(3.0)
    assert run_metrics(cfg, ep, 0)["success"] is False


def test_collision_ends_the_run():
    # a tracker with no heading loop drives straight into the first obstacle
    cfg = load_config(
        "paper-static",
        [
            *BASELINE,
            "world.start=[0.0, 2.2, 0.0]",
            "tracker.pid.kp_heading=0.0",
            "tracker.pid.kd_heading=0.0",
            "world.target.position=[4.0, 2.2]",
        ],
    )
    ep = run_episode(cfg, build_navigator(cfg, 0))
    m = run_metrics(cfg, ep, 0)
    assert ep.outcome == "collided" and m["collided"] is True and m["success"] is False
    assert m["min_clearance_m"] < 0
    assert ep.events[-1]["event"] == "collision"


def test_a_plant_without_sensors_is_refused_when_built_not_mid_run():
    """The Plant protocol's default sensors() refuses LIDAR sensing, naming the plant: a new
    plant that has none fails when the navigator is built, never with a KeyError mid-run."""
    import numpy as np

    from mjnav.build import build_lidar_sensing
    from mjnav.config import load_config
    from mjnav.disturbance import Disturbance
    from mjnav.errors import NotAvailableError
    from mjnav.plants import KinematicPlant
    from mjnav.world import World

    cfg = load_config("paper-static", ['plant.kind="kinematic"'])
    world = World(cfg.world)
    dist = Disturbance(cfg.disturbance, np.random.default_rng(0))
    plant = KinematicPlant(cfg.robot, world, dist, 0.1)
    with pytest.raises(NotAvailableError) as info:
        build_lidar_sensing(cfg, world, plant, np.random.default_rng(0))
    assert str(info.value) == (
        "--sensing lidar: the kinematic plant has no LIDAR or wheel encoders; use --plant "
        "mujoco or serial"
    )
    assert plant.link_summary() == {}


def test_without_a_plan_the_robot_is_held_out_of_a_crossing_obstacles_way(monkeypatch):
    """Every plan fails while a circle drives at the robot: the loop does not brake in its
    path (the old way: hit standing) but holds through the NMPC, which gets out of the way."""
    from mjnav.errors import NoValidPath
    from mjnav.planning import AStarPlanner

    def no_plan(self, pose, t, scene):
        raise NoValidPath("scripted: no plan")

    monkeypatch.setattr(AStarPlanner, "plan", no_plan)
    cfg = load_config(
        "paper-static",
        [
            'plant.kind="kinematic"',
            'planner.kind="astar"',
            'tracker.kind="nmpc"',
            "world.obstacles=[{shape='circle', radius=0.35, path={waypoints=[[0.0, -2.0], "
            "[0.0, 4.0]], speed=0.5, mode='stop'}}]",
            "scenario.time_limit=8.0",
            "loop.max_plan_failures=100",
        ],
    )
    ep = run_episode(cfg, build_navigator(cfg, 0))
    assert ep.outcome == "timeout"  # never hit, never planned
    assert np.hypot(*ep.final_pose[:2]) > 0.3  # it left the crossing's line (x = 0)
    assert any(e["event"] == "plan_failure" for e in ep.events)
    # a tracker that does not look at obstacles holds by braking, and is hit where it stands
    pid = dataclasses.replace(cfg, tracker=dataclasses.replace(cfg.tracker, kind="pid"))
    assert run_episode(pid, build_navigator(pid, 0)).outcome == "collided"


@pytest.mark.parametrize("seed", range(40))
def test_field_along_plan_is_states_at_and_the_fields_distance(seed):
    """`blocked_ahead`'s kernel: the plan's positions and the field there, to the bit."""
    from mjnav.maps import static_field
    from mjnav.maps.field import field_along_plan
    from mjnav.types import Plan
    from mjnav.world import World

    f = static_field(World(load_config("paper-static").world), 0.05)
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 40))
    times = np.cumsum(rng.uniform(0.0 if seed % 3 == 0 else 0.05, 0.2, n)) + rng.uniform(0, 5)
    if seed % 7 == 0:
        times = rng.permutation(times)  # out of order: NumPy's search all the same
    states = np.column_stack([rng.uniform(-2, 14, (n, 2)), rng.uniform(-3, 3, n)])
    plan = Plan(times, states, np.zeros((n - 1, 2)), np.zeros((n, 4)), "test", 0.0)
    t = float(rng.uniform(times.min() - 1, times.max() + 1))
    ts = np.arange(t, t + 3.0, 0.1)
    x, y, d, ok = field_along_plan(times, states, ts, f.values, f.x0, f.y0, f.res)
    pts = plan.states_at(ts)[:, :2]
    assert ok
    assert np.array_equal(x, pts[:, 0]) and np.array_equal(y, pts[:, 1])
    assert np.array_equal(d, f.obstacle_distance(pts[:, 0], pts[:, 1]))
