"""Seeded random clutter fields: the planner benchmark of issue M2.

A field is a 10 m x 10 m arena with 5 to 12 circular obstacles of radius 0.2 to 0.6 m, and a
start and target at least 8 m apart, both clear of every obstacle by the robot radius plus a
margin. `solvable_fields` keeps the fields that A* (8-connected, 5 cm grid, smoothed) solves.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjnav.config import Config, ObstacleConfig, TargetConfig, config_from_dict
from mjnav.errors import PlanningFailure


def random_field(
    rng: np.random.Generator,
    *,
    size: float = 10.0,
    n_range: tuple[int, int] = (5, 12),
    r_range: tuple[float, float] = (0.2, 0.6),
    min_separation: float = 8.0,
    margin: float = 0.3,
    base: Config | None = None,
    name: str = "clutter",
) -> Config:
    """One random field as a `Config` (``base`` gives every other component's settings)."""
    base = base or config_from_dict(
        {
            "world": {
                "bounds": [0.0, size, 0.0, size],
                "start": [1.0, 1.0, 0.0],
                "target": {"position": [size - 1.0, size - 1.0]},
            }
        }
    )
    robot_r = base.robot.radius
    while True:
        n = int(rng.integers(n_range[0], n_range[1] + 1))
        centers = rng.uniform(0.5, size - 0.5, size=(n, 2))
        radii = rng.uniform(r_range[0], r_range[1], size=n)
        start = rng.uniform(0.6, size - 0.6, size=2)
        target = rng.uniform(0.6, size - 0.6, size=2)
        if np.hypot(*(target - start)) < min_separation:
            continue
        clear = robot_r + margin
        gaps_s = np.hypot(*(centers - start).T) - radii
        gaps_t = np.hypot(*(centers - target).T) - radii
        if gaps_s.min() < clear or gaps_t.min() < clear:
            continue
        heading = float(rng.uniform(-np.pi, np.pi))
        obstacles = tuple(
            ObstacleConfig(shape="circle", center=(float(c[0]), float(c[1])), radius=float(r))
            for c, r in zip(centers, radii, strict=True)
        )
        world = dataclasses.replace(
            base.world,
            bounds=(0.0, size, 0.0, size),
            start=(float(start[0]), float(start[1]), heading),
            target=TargetConfig(position=(float(target[0]), float(target[1]))),
            obstacles=obstacles,
        )
        scenario = dataclasses.replace(
            base.scenario, name=name, description="seeded random clutter field"
        )
        return dataclasses.replace(base, world=world, scenario=scenario)


def solvable_fields(seed: int, count: int, base: Config | None = None) -> list[Config]:
    """``count`` fields from ``seed`` that A* solves (fields it cannot solve are skipped)."""
    from mjnav.planning.astar import AStarPlanner
    from mjnav.sensing.truth import scene_at
    from mjnav.world import World

    rng = np.random.default_rng(seed)
    out: list[Config] = []
    while len(out) < count:
        cfg = random_field(rng, base=base, name=f"clutter-{seed}-{len(out)}")
        astar = AStarPlanner(cfg.planner.astar, cfg.robot, cfg.planner.dt, cfg.sensing.max_range)
        try:
            astar.plan(np.asarray(cfg.world.start), 0.0, scene_at(World(cfg.world), 0.0))
        except PlanningFailure:
            continue
        out.append(cfg)
    return out


def barn_like_field(
    rng: np.random.Generator, *, density: float = 0.33, lane: bool = True, name: str = "barn-like"
) -> Config:
    """A world in the manner of BARN's (Perille et al. 2020): a 30 x 30 grid of 0.15 m cells
    from (-4.5, 5.0), each occupied with probability ``density`` by a cylinder of radius
    0.075 m, the start 2 m below the field facing it and the target 3.5 m above, in an 8 m x
    14 m arena. ``lane`` keeps six columns in the middle free, so that a path exists."""
    cells = rng.random((30, 30)) < density
    if lane:
        cells[:, 12:18] = False
    obstacles = tuple(
        ObstacleConfig(shape="circle", radius=0.075, center=(-4.5 + 0.15 * j, 5.0 + 0.15 * i))
        for i, j in zip(*np.nonzero(cells), strict=True)
    )
    cfg = config_from_dict(
        {
            "scenario": {"name": name, "description": "a BARN-like field of cylinders"},
            "world": {
                "bounds": [-6.0, 2.0, 1.0, 15.0],
                "start": [-2.0, 3.0, 1.5707963],
                "target": {"position": [-2.0, 13.0]},
            },
        }
    )
    return dataclasses.replace(cfg, world=dataclasses.replace(cfg.world, obstacles=obstacles))
