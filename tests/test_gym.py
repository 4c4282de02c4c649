"""M15's Gymnasium environment (`mjnav.gym`): the checker, seeding, the exact beams, the ends
of an episode, and the paper's navigator as a policy on it."""

from __future__ import annotations

import math

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import mjnav.gym  # noqa: E402
from mjnav.build import build_navigator  # noqa: E402
from mjnav.config import load_config  # noqa: E402
from mjnav.gym.env import ARRIVAL_REWARD, COLLISION_COST, NavigateEnv  # noqa: E402
from mjnav.loop import run_episode  # noqa: E402
from mjnav.types import Outcome  # noqa: E402

BOX_WORLD = """
[world]
bounds = [-2.0, 4.0, -1.0, 2.0]
start = [0.0, 0.0, 0.0]
target = {{ position = [3.0, 1.5] }}
[[world.obstacles]]
shape = "circle"
radius = 0.5
center = [{cx}, {cy}]
"""


@pytest.mark.parametrize("plant", ["kinematic", "mujoco"])
def test_the_environment_passes_gymnasiums_checker(plant):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(mjnav.gym.ENV_ID, scenario="paper-static", plant=plant,
                         disturbance="d1", render_mode="rgb_array")  # fmt: skip
    check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    env.close()


def test_reset_with_a_seed_replays_mjnavs_own_streams():
    env = NavigateEnv("paper-static", disturbance="d1")
    runs = []
    for seed in (4, 4, 5):
        _, info = env.reset(seed=seed)
        assert info["mjnav_seed"] == seed
        poses = [env.step(np.array([0.4, 0.2], np.float32))[4]["pose"] for _ in range(20)]
        runs.append(np.array(poses))
    np.testing.assert_array_equal(runs[0], runs[1])  # the same seed: the same disturbance draws
    assert np.abs(runs[0] - runs[2]).max() > 1e-3  # another seed: other draws
    env.close()


def _analytic_ranges(pose, angles, cx, cy, r, bounds, max_range):
    """Ray against one circle and the arena's edges, in closed form."""
    xmin, xmax, ymin, ymax = bounds
    out = []
    for a in pose[2] + angles:
        ux, uy = math.cos(a), math.sin(a)
        ts = []
        for lim, p, u in ((xmin, pose[0], ux), (xmax, pose[0], ux), (ymin, pose[1], uy),
                          (ymax, pose[1], uy)):  # fmt: skip
            if abs(u) > 1e-12 and (t := (lim - p) / u) > 0:
                ts.append(t)
        fx, fy = pose[0] - cx, pose[1] - cy
        b = fx * ux + fy * uy
        disc = b * b - (fx * fx + fy * fy - r * r)
        if disc >= 0 and (t := -b - math.sqrt(disc)) > 0:
            ts.append(t)
        out.append(min(min(ts), max_range))
    return np.array(out)


def test_exact_beams_are_the_closed_form_ranges(tmp_path):
    """Sphere tracing against the world's signed distance gives each beam's range to 1e-4 m
    wherever the beam meets the surface at least 10 degrees from grazing."""
    scen = tmp_path / "circle.toml"
    scen.write_text(BOX_WORLD.format(cx=1.5, cy=0.3))
    env = NavigateEnv(str(scen))
    env.reset(seed=0)
    pose = np.array([0.2, -0.1, 0.4])
    got = env.exact_beams(pose, 0.0)
    want = _analytic_ranges(pose, env._angles, 1.5, 0.3, 0.5, (-2.0, 4.0, -1.0, 2.0),
                            env.cfg.sensing.lidar.max_range)  # fmt: skip
    # incidence: compare with the ranges of the neighbouring beams (a grazing beam's range
    # changes fast with its angle)
    slope = np.abs(np.gradient(want, env._angles))
    clean = slope < want / math.tan(math.radians(10))
    assert clean.sum() > 0.8 * len(want)
    np.testing.assert_allclose(got[clean], want[clean], atol=1e-4, rtol=0)
    env.close()


def test_driving_into_an_obstacle_ends_in_a_collision_with_its_cost(tmp_path):
    scen = tmp_path / "ahead.toml"
    scen.write_text(BOX_WORLD.format(cx=1.2, cy=0.0))
    env = NavigateEnv(str(scen))
    env.reset(seed=0)
    for _ in range(200):
        _, reward, terminated, truncated, info = env.step(np.array([0.6, 0.0], np.float32))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["outcome"] == "collided"
    assert reward < -COLLISION_COST + 0.1
    # the robot stopped at the obstacle: its centre within a footprint of the surface
    assert 1.2 - 0.5 - env.cfg.robot.radius - 0.1 <= info["pose"][0] <= 1.2
    env.close()


def test_a_bad_render_mode_is_refused():
    with pytest.raises(ValueError, match="render_mode = 'human': allowed None or 'rgb_array'"):
        NavigateEnv(render_mode="human")


def _policy_run(plant, seed):
    env = NavigateEnv("paper-static", plant=plant, disturbance="d1")
    obs, info = env.reset(seed=seed)
    policy = mjnav.gym.PaperPolicy(env)
    policy.reset(info)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        total, steps = total + reward, steps + 1
        if terminated or truncated:
            break
    env.close()
    return info, total, steps, policy


def _loop_outcome(plant, seed):
    cfg = load_config("paper-static", [f'plant.kind="{plant}"', 'disturbance.model="d1"'])
    nav = build_navigator(cfg, seed)
    ep = run_episode(cfg, nav)
    nav.plant.close()
    return ep


@pytest.mark.parametrize("plant", ["kinematic", pytest.param("mujoco", marks=pytest.mark.slow)])
def test_the_papers_navigator_as_a_policy_reaches_as_mjnav_run_does(plant):
    info, total, steps, policy = _policy_run(plant, 0)
    ep = _loop_outcome(plant, 0)
    assert ep.outcome == Outcome.REACHED
    assert info["outcome"] == "reached"
    # the same decisions up to the brake radius: the loop's run is the policy's plus braking
    assert steps <= len(ep.times) <= steps + 15
    assert all(p.planner in ("rfnn", "astar") for p in policy.episode.plans)
    assert sum(p.planner == "rfnn" for p in policy.episode.plans) == sum(
        p.planner == "rfnn" for p in ep.plans
    )
    # the reward: the distance made good, less the time, plus the arrival
    target = np.array(load_config("paper-static").world.target.position)
    d0, d1 = (float(np.hypot(*(target - p))) for p in (np.zeros(2), info["pose"][:2]))
    assert total == pytest.approx(d0 - d1 - 0.01 * steps + ARRIVAL_REWARD, abs=1e-6)
