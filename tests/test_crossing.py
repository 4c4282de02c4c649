"""M12's `crossing-traffic` scenario: three robots that start hidden from the LIDAR and cross
the corridor at different times and speeds; the navigator gets through them."""

from __future__ import annotations

import numpy as np
import pytest

from mjnav.build import build_navigator
from mjnav.config import load_config
from mjnav.loop import run_episode
from mjnav.world import World, path_position


def test_the_crossing_robots_start_hidden_and_cross_at_different_times():
    cfg = load_config("crossing-traffic")
    world = World(cfg.world)
    walls = [s for s in world.static_obstacles() if s.kind == "box"]
    movers = [o for o in cfg.world.obstacles if o.path is not None]
    assert sorted(o.path.speed for o in movers) == [0.3, 0.45, 0.6]
    start = np.array(cfg.world.start[:2])
    crossing_times = []
    for ob in movers:
        p0 = np.array(ob.path.waypoints[0])
        line = start[None] + np.linspace(0.0, 1.0, 400)[:, None] * (p0 - start)[None]
        # the straight sight line from the vehicle's start to the robot passes through a wall
        assert any((w.signed_distance(line[:, 0], line[:, 1]) < 0).any() for w in walls), ob.name
        ts = np.arange(0.0, 40.0, 0.05)
        ys = np.array([path_position(ob.path, t)[1] for t in ts])
        crossing_times.append(float(ts[np.argmax(np.abs(ys) < 0.05)]))  # first on the centre line
    assert len(set(np.round(crossing_times))) == 3  # each crosses at its own time
    assert max(crossing_times) - min(crossing_times) > 2.0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_the_navigator_gets_through_the_traffic_kinematic(seed):
    cfg = load_config("crossing-traffic", ['plant.kind="kinematic"', 'disturbance.model="d1"'])
    ep = run_episode(cfg, build_navigator(cfg, seed))
    assert ep.outcome == "reached"
