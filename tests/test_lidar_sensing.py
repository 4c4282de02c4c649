"""mjnav.sensing.lidar_sensing: `--sensing lidar` localises on paper-indoor, never reads the true
pose, detects the moving robots from the scan, flags a kidnapping, and logs its health."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from mjnav.build import build_lidar_sensing, build_navigator, build_plant, component_rngs
from mjnav.cli import main
from mjnav.config import load_config
from mjnav.disturbance import Disturbance
from mjnav.errors import LocalizationLost
from mjnav.loop import run_episode
from mjnav.metrics import run_metrics
from mjnav.sensing.lidar_sensing import rounded_ranges
from mjnav.sensing.obstacles import cluster, fit_circle
from mjnav.world import World


def sensing_on(scenario="paper-indoor", overrides=(), seed=0):
    cfg = load_config(scenario, ["sensing.kind=lidar", *overrides])
    plant = build_plant(cfg, Disturbance(cfg.disturbance, np.random.default_rng(seed)))
    world = World(cfg.world)
    return (
        cfg,
        plant,
        world,
        build_lidar_sensing(cfg, world, plant, component_rngs(seed)["sensing"]),
    )


def test_paper_indoor_closed_loop_localises_within_5_cm_rms_and_15_cm_max():
    cfg = load_config("paper-indoor", ["sensing.kind=lidar", "plant.kind=mujoco"])
    ep = run_episode(cfg, build_navigator(cfg, 0))
    m = run_metrics(cfg, ep, 0)
    assert m["localization_rmse_m"] <= 0.05
    assert m["localization_max_m"] <= 0.15
    assert m["localization_rmse_m"] > 1e-4  # an estimate, not the truth
    assert m["steps"] > 50


def test_sensing_never_reads_the_true_pose_and_builds_scene_from_map_and_scan():
    cfg, plant, world, sensing = sensing_on()
    state = plant.reset(np.asarray(cfg.world.start, float))
    blind = replace(state, pose=np.full(3, np.nan))  # the true pose is not available
    seen = sensing.sense(blind)
    assert np.all(np.isfinite(seen.pose)) and np.all(np.isfinite(seen.y))
    for _ in range(20):
        state = plant.step(np.array([0.2, 0.1]))
        seen = sensing.sense(replace(state, pose=np.full(3, np.nan)))
    assert np.hypot(*(seen.pose[:2] - state.pose[:2])) < 0.05
    static = world.static_obstacles()
    assert list(seen.scene.obstacles[: len(static)]) == static
    detected = seen.scene.obstacles[len(static) :]
    truth = [sh for i, sh in enumerate(world.obstacles_at(state.t)) if world.is_moving(i)]
    assert len(detected) == len(truth) == 2  # the two crossing robots, from the scan alone
    margin = cfg.sensing.localization.detect_margin
    for sh in truth:
        d, o = min((np.hypot(o.cx - sh.cx, o.cy - sh.cy), o) for o in detected)
        assert d < 0.1
        assert abs(o.radius - margin - sh.radius) < 0.05
    assert seen.scene.velocities is None  # track_velocities = false: unknown
    # y (eq. 53): the beacon's target within its noise of the truth
    target = world.target_position(state.t)
    assert np.hypot(*(seen.scene.target - target)) < 0.2
    assert seen.info["particles"] >= cfg.sensing.localization.particles_min
    assert not seen.info["lost"] and seen.info["ess"] > 0


def test_tracked_velocities_of_the_moving_robots_match_their_paths():
    cfg, plant, world, sensing = sensing_on(
        overrides=["sensing.localization.track_velocities=true"]
    )
    state = plant.reset(np.asarray(cfg.world.start, float))
    sensing.sense(state)
    errs = []
    for _ in range(40):
        state = plant.step(np.array([0.1, 0.0]))
        seen = sensing.sense(state)
        n = len(world.static_obstacles())
        truth = world.obstacles_at(state.t)
        tv = world.obstacle_velocities(state.t)
        for o, v in zip(seen.scene.obstacles[n:], seen.scene.velocities[n:], strict=True):
            j = int(np.argmin([np.hypot(o.cx - sh.cx, o.cy - sh.cy) for sh in truth]))
            errs.append(np.hypot(*(v - tv[j])))
    assert len(errs) >= 60
    assert np.median(errs[-40:]) < 0.03  # [m/s]; the robots drive at 0.12 and 0.15 m/s


def test_circle_fit_and_wraparound_clusters():
    a = np.linspace(-0.8, 0.8, 15)
    pts = np.column_stack([2.0 - 0.35 * np.cos(a), 1.0 + 0.35 * np.sin(a)])
    sh = fit_circle(pts, np.zeros(2))
    assert (sh.cx, sh.cy, sh.radius) == pytest.approx((2.0, 1.0, 0.35), abs=1e-9)
    # a short noisy arc (a robot seen from close by): the geometric refinement keeps the size
    rng = np.random.default_rng(0)
    errs = []
    for _ in range(50):
        a = np.linspace(-0.5, 0.5, 12)
        r = 0.45 + 0.01 * rng.standard_normal(12)
        pts = np.column_stack([1.0 - r * np.cos(a), r * np.sin(a)])
        errs.append(fit_circle(pts, np.zeros(2)).radius - 0.45)
    assert abs(np.median(errs)) < 0.01 and np.percentile(np.abs(errs), 90) < 0.12
    ring = np.array([[1.0, 0.0], [1.0, 0.1], [5.0, 5.0], [1.0, -0.1]])
    runs = cluster(ring, 0.25, wrap=True)
    assert sorted(map(len, runs)) == [1, 3]


@pytest.mark.slow
def test_kidnapped_robot_is_flagged_within_2_s_then_recovers_or_stops_cleanly():
    cfg, plant, _, sensing = sensing_on(overrides=["sensing.localization.particles_max=4000"])
    state = plant.reset(np.asarray(cfg.world.start, float))
    sensing.sense(state)
    u = np.array([0.3, 0.25])
    for _ in range(30):  # 3 s: converged
        seen = sensing.sense(state := plant.step(u))
    assert not seen.info["lost"]
    q = plant._root_q  # the test teleports the vehicle (the sensing must find out)
    plant.data.qpos[q : q + 2] += (1.2, -0.8)
    t_kidnap, lost_at, recovered_at = state.t, None, None
    try:
        for _ in range(200):
            seen = sensing.sense(state := plant.step(u))
            if seen.info["lost"] and lost_at is None:
                lost_at = state.t
            err = np.hypot(*(seen.pose[:2] - state.pose[:2]))
            if lost_at is not None and err < 0.1 and not seen.info["lost"]:
                recovered_at = state.t
                break
    except LocalizationLost as exc:
        assert "lost since" in str(exc)
        assert state.t - lost_at >= cfg.sensing.localization.lost_timeout - 0.2
    assert lost_at is not None and lost_at - t_kidnap <= 2.0
    if recovered_at is not None:
        assert recovered_at - t_kidnap <= 10.0


class _LosesItsWay:
    """Truth sensing that gives up at t = 1 s, as a lost particle filter does."""

    def __init__(self, inner):
        self.inner = inner

    def sense(self, state):
        if state.t >= 1.0:
            raise LocalizationLost("lost since t = 0.00 s")
        return self.inner.sense(state)


def test_loop_stops_cleanly_with_an_event_when_localization_is_lost():
    cfg = load_config("paper-static", ["plant.kind=kinematic", "planner.kind=astar"])
    nav = build_navigator(cfg, 0)
    nav.sensing = _LosesItsWay(nav.sensing)
    ep = run_episode(cfg, nav)
    assert ep.outcome == "lost"
    assert ep.events[-1]["event"] == "localization_lost"
    assert ep.final_t == pytest.approx(1.0)
    assert run_metrics(cfg, ep, 0)["success"] is False


def test_cli_run_with_lidar_logs_filter_health_and_localization_rmse(capsys, tmp_path):
    out = tmp_path / "o"
    code = main(
        ["run", "paper-static", "--sensing", "lidar", "--out", str(out), "--no-plot",
         "--set", "scenario.time_limit=3.0"]
    )  # fmt: skip
    capsys.readouterr()
    assert code == 0
    steps = [json.loads(line) for line in next(out.rglob("steps.jsonl")).read_text().splitlines()]
    assert len(steps) >= 25
    for key in ("sensing_ess", "sensing_likelihood", "sensing_lost", "sensing_particles"):
        assert key in steps[-1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"][0]["localization_rmse_m"] < 0.1


@pytest.mark.parametrize("seed", range(12))
def test_rounded_ranges_are_pythons_round_to_the_bit(seed):
    rng = np.random.default_rng(seed)
    n = 500
    kind = seed % 4
    if kind == 0:
        r = rng.random(n) * 30
    elif kind == 1:  # ties and their neighbours: r 10^4 a half, or an ulp off one
        r = (rng.integers(0, 300000, n) + 0.5) / 1e4
        r = np.nextafter(r, rng.choice([-np.inf, np.inf, 0.0], n)) if seed % 2 else r
    elif kind == 2:
        r = rng.normal(0, 1e-4, n)  # signed zeros
    else:
        r = rng.random(n) * 10 ** rng.uniform(-8, 12, n) * rng.choice([-1, 1], n)
    r[rng.random(n) < 0.05] = np.nan
    r[rng.random(n) < 0.02] = np.inf
    valid = rng.random(n) < 0.9
    ref = [
        round(float(x), 4) if ok and np.isfinite(x) else None
        for x, ok in zip(r, valid, strict=True)
    ]
    got = rounded_ranges(r, valid)
    assert [None if v is None else (v, math.copysign(1, v)) for v in got] == [
        None if v is None else (v, math.copysign(1, v)) for v in ref
    ]
