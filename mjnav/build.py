"""Build a `Navigator` from a `Config`: the one place that maps a ``kind`` to a class.

Swapping a planner, tracker, plant or sensing source is one config field (or CLI flag); the
kinds are those of `mjnav.config.kinds`.
"""

from __future__ import annotations

import numpy as np

from mjnav.config import Config
from mjnav.config.kinds import PlannerKind, PlantKind, SensingKind, TrackerKind
from mjnav.control import NMPCTracker, PIDTracker
from mjnav.disturbance import Disturbance
from mjnav.errors import NotAvailableError
from mjnav.loop import Navigator
from mjnav.planning import AStarPlanner
from mjnav.planning.rfnn import RFNNPlanner
from mjnav.plants import KinematicPlant
from mjnav.sensing import TruthSensing
from mjnav.world import World


def check_available(cfg: Config) -> None:
    """Reject, before anything is built, a combination that cannot run (one line, exit 2)."""
    if cfg.sensing.kind == SensingKind.LIDAR and cfg.plant.kind == PlantKind.KINEMATIC:
        raise NotAvailableError(
            "--sensing lidar: needs --plant mujoco or serial (rays and wheel encoders); got "
            "--plant kinematic"
        )
    if cfg.plant.kind in (PlantKind.MUJOCO, PlantKind.SERIAL):  # control period, geometry
        from mjnav.plants.mujoco import check_config

        check_config(cfg)


def component_rngs(seed: int) -> dict[str, np.random.Generator]:
    """Independent streams per component from one seed, so adding noise in one place does not
    shift the draws of another (SeedSequence.spawn)."""
    # appending a name keeps the others' streams (child i of spawn(n) does not depend on n)
    names = ("disturbance", "sensing", "planner", "tracker", "vehicle")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {n: np.random.default_rng(c) for n, c in zip(names, children, strict=True)}


def build_navigator(cfg: Config, seed: int) -> Navigator:
    check_available(cfg)
    rngs = component_rngs(seed)
    world = World(cfg.world)
    dt = cfg.loop.control_period
    disturbance = Disturbance(cfg.disturbance, rngs["disturbance"])
    if cfg.plant.kind == PlantKind.MUJOCO:
        from mjnav.plants.mujoco import MujocoPlant  # imports MuJoCo only when asked for

        plant = MujocoPlant(cfg, disturbance)
    elif cfg.plant.kind == PlantKind.SERIAL:
        from mjnav.plants.serial import SerialPlant  # imports pyserial only when asked for

        # the emulator's own draws (its LIDAR's noise) come from the run's seed too
        plant = SerialPlant(cfg, disturbance, seed=int(rngs["vehicle"].integers(2**31)))
    else:
        plant = KinematicPlant(cfg.robot, world, disturbance, dt)
    sensing = TruthSensing(cfg.sensing, world, rngs["sensing"])
    obstacles = world.obstacles_at  # with truth sensing the world is what the robot senses
    if cfg.sensing.kind == SensingKind.LIDAR:  # M5: nothing downstream reads ground truth
        sensing = build_lidar_sensing(cfg, world, plant, rngs["sensing"])
        obstacles = sensing.obstacles_at
    astar = AStarPlanner(cfg.planner.astar, cfg.robot, cfg.planner.dt, cfg.sensing.max_range)
    planner, fallback = astar, None
    if cfg.planner.kind == PlannerKind.RFNN:  # a failed RFNN plan falls back to A* (issue M2)
        planner = RFNNPlanner(
            cfg.planner.rfnn, cfg.robot, cfg.planner.dt, cfg.sensing.max_range, rngs["planner"]
        )
        fallback = astar
    elif (
        cfg.planner.kind == PlannerKind.OPTI
    ):  # a failed OPTI plan falls back to A*, like rfnn (M6)
        from mjnav.planning.opti import OptiPlanner  # imports CasADi only when asked for

        planner = OptiPlanner(
            cfg.planner.opti, cfg.robot, cfg.planner.dt, cfg.sensing.max_range, astar
        )
        fallback = astar
    if cfg.tracker.kind == TrackerKind.NMPC:
        tracker = NMPCTracker(
            cfg.tracker.nmpc, cfg.tracker.learning, cfg.robot, dt, obstacles=obstacles
        )
    else:
        tracker = PIDTracker(cfg.tracker.pid, cfg.robot, dt)
    return Navigator(
        plant=plant, sensing=sensing, planner=planner, tracker=tracker, fallback=fallback
    )


def build_lidar_sensing(cfg: Config, world: World, plant, rng: np.random.Generator):
    """`LidarSensing` on a `MujocoPlant` (LIDAR and beacon share the sensing Generator), or on
    a `SerialPlant`: the vehicle's scans over the link and the target from the map."""
    from mjnav.sensing.lidar import Beacon, Lidar
    from mjnav.sensing.lidar_sensing import LidarSensing

    if cfg.plant.kind == PlantKind.SERIAL:
        from mjnav.sensing.remote import MapGoal

        return LidarSensing(
            cfg,
            world,
            plant.link_lidar(cfg.sensing.lidar),
            MapGoal(world),
            rng,
            wheel_radius=plant.r,
            half_track=plant.b,
        )
    lidar = Lidar(plant.model, plant.data, cfg.sensing.lidar, rng)
    beacon = Beacon(plant.model, plant.data, cfg.sensing.localization.beacon_noise, rng)
    return LidarSensing(
        cfg,
        world,
        lidar,
        beacon,
        rng,
        wheel_radius=plant.wm.wheel_radius,
        half_track=plant.wm.half_track,
    )
