"""Build a `Navigator` from a `Config`: the one place that maps a ``kind`` to a class.

Swapping a planner, tracker, plant or sensing source is one config field (or CLI flag); the
kinds are those of `mjnav.config.kinds`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mjnav.config import Config
from mjnav.config.kinds import PlannerKind, PlantKind, SensingKind, TrackerKind
from mjnav.control import NMPCTracker, PIDTracker, Tracker
from mjnav.disturbance import Disturbance
from mjnav.errors import NotAvailableError, interrupt_mark, watch_interrupts
from mjnav.loop import Navigator
from mjnav.maps import DistanceField, static_field
from mjnav.maps.online import LiveField, OnlineMap
from mjnav.planning import AStarPlanner, Planner
from mjnav.planning.rfnn import RFNNPlanner
from mjnav.planning.route import RoutedPlanner
from mjnav.plants import KinematicPlant, Plant
from mjnav.sensing import Sensing, TruthSensing
from mjnav.world import World


def check_available(cfg: Config, source: str | None = None) -> None:
    """Reject, before anything is built, a combination that cannot run (one line, exit 2);
    ``source`` names the scenario in the message (`mjnav.config.scenario_source`)."""
    if cfg.sensing.kind == SensingKind.LIDAR and cfg.plant.kind == PlantKind.KINEMATIC:
        raise NotAvailableError(
            "--sensing lidar: needs --plant mujoco or serial (rays and wheel encoders); got "
            "--plant kinematic"
        )
    if cfg.plant.kind in (PlantKind.MUJOCO, PlantKind.SERIAL):  # control period, geometry
        from mjnav.plants.mujoco import check_config

        check_config(cfg, source=source)


def component_rngs(seed: int) -> dict[str, np.random.Generator]:
    """Independent streams per component from one seed, so adding noise in one place does not
    shift the draws of another (SeedSequence.spawn)."""
    # appending a name keeps the others' streams (child i of spawn(n) does not depend on n)
    names = ("disturbance", "sensing", "planner", "tracker", "vehicle")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {n: np.random.default_rng(c) for n, c in zip(names, children, strict=True)}


def build_plant(
    cfg: Config, disturbance: Disturbance, *, seed: int = 0, port: str | None = None
) -> Plant:
    """The plant of ``cfg.plant.kind``. ``seed``: of the draws of the emulator the serial plant
    starts when it has no port (``port`` overrides ``plant.serial.port``)."""
    if cfg.plant.kind == PlantKind.MUJOCO:
        from mjnav.plants.mujoco import MujocoPlant, check_config  # imports MuJoCo when asked

        return MujocoPlant(
            check_config(cfg), cfg.robot, cfg.plant.mujoco, cfg.loop.control_period, disturbance
        )
    if cfg.plant.kind == PlantKind.SERIAL:
        from mjnav.plants.mujoco import check_config
        from mjnav.plants.serial import Emulator, SerialPlant, diffbot_geometry

        sc = cfg.plant.serial
        geometry = diffbot_geometry(check_config(cfg))  # the wheels of models/diffbot
        url = port if port is not None else sc.port
        emulator = None
        if not url:  # a vehicle emulator on a pty, stopped with the plant
            extra = ("--seed", str(seed))
            if sc.emulator_corrupt:
                extra += ("--corrupt", f"{sc.emulator_corrupt}")
            emulator = Emulator(cfg, extra=extra)
            url = emulator.port
        return SerialPlant(
            sc,
            cfg.robot,
            cfg.loop.control_period,
            disturbance,
            url=url,
            geometry=geometry,
            emulator=emulator,
            needs_truth=cfg.sensing.kind == SensingKind.TRUTH,
        )
    return KinematicPlant(cfg.robot, World(cfg.world), disturbance, cfg.loop.control_period)


@dataclass
class Surroundings:
    """The side of a run that is not the navigator's decision: the plant, the sensing, the
    static world's field the tracker keeps off, and the tracker's circle obstacles (a function
    of time). `build_navigator` puts the navigator's parts on top of it; the Gymnasium
    environment (`mjnav.gym`) steps it with an agent's commands."""

    world: World
    plant: Plant
    sensing: Sensing
    field: Any
    obstacles: Any


def build_surroundings(cfg: Config, rngs: dict[str, np.random.Generator]) -> Surroundings:
    """Plant and sensing from the run's streams (`component_rngs`)."""
    check_available(cfg)
    world = World(cfg.world)
    disturbance = Disturbance(cfg.disturbance, rngs["disturbance"])
    # the emulator's own draws (its LIDAR's noise) come from the run's seed too
    vehicle_seed = int(rngs["vehicle"].integers(2**31)) if cfg.plant.kind == "serial" else 0
    plant = build_plant(cfg, disturbance, seed=vehicle_seed)
    field = static_field(world, cfg.world.field_resolution)  # the static world, once
    sensing: Sensing = TruthSensing(cfg.sensing, world, rngs["sensing"], field)
    # the tracker's circle constraints: what the static field does not cover, or everything
    with_field = cfg.tracker.nmpc.static == "field"
    # with truth sensing the world is what the robot senses
    obstacles = world.moving_obstacles_at if with_field else world.obstacles_at
    if cfg.sensing.kind == SensingKind.LIDAR:  # M5: nothing downstream reads ground truth
        online = None
        if cfg.sensing.map == "online":  # M11: the static world is what the scans have shown
            online = OnlineMap(world.bounds, cfg.world.field_resolution)
            field = LiveField(online)  # the tracker's half-planes follow the map
        lidar = build_lidar_sensing(cfg, world, plant, rngs["sensing"], field, online)
        sensing = lidar
        obstacles = lidar.detected_at if with_field else lidar.obstacles_at
    return Surroundings(world, plant, sensing, field, obstacles)


def build_deciders(
    cfg: Config, rngs: dict[str, np.random.Generator], around: Surroundings
) -> tuple[Planner, Tracker, Planner | None]:
    """(planner, tracker, fallback) of ``cfg``, the tracker seeing ``around``'s obstacles."""
    dt = cfg.loop.control_period
    astar = AStarPlanner(cfg.planner.astar, cfg.robot, cfg.planner.dt, cfg.sensing.max_range)
    planner: Planner = astar
    fallback: Planner | None = None
    if cfg.planner.kind == PlannerKind.RFNN:  # a failed RFNN plan falls back to A* (issue M2)
        planner = RFNNPlanner(
            cfg.planner.rfnn, cfg.robot, cfg.planner.dt, cfg.sensing.max_range, rngs["planner"]
        )
        if cfg.planner.rfnn.route == "grid":  # the global layer; "none": the paper's alone
            planner = RoutedPlanner(
                planner, astar, cfg.planner.rfnn, cfg.robot, cfg.sensing.max_range
            )
        fallback = astar if cfg.loop.fallback == "astar" else None
    elif cfg.planner.kind == PlannerKind.OPTI:  # a failed OPTI plan falls back to A*, like rfnn
        from mjnav.planning.opti import OptiPlanner  # imports CasADi only when asked for

        planner = OptiPlanner(
            cfg.planner.opti, cfg.robot, cfg.planner.dt, cfg.sensing.max_range, astar
        )
        fallback = astar if cfg.loop.fallback == "astar" else None
    tracker: Tracker
    if cfg.tracker.kind == TrackerKind.NMPC:
        tracker = NMPCTracker(
            cfg.tracker.nmpc,
            cfg.tracker.learning,
            cfg.robot,
            dt,
            obstacles=around.obstacles,
            field=around.field,
        )
    else:
        tracker = PIDTracker(cfg.tracker.pid, cfg.robot, dt)
    return planner, tracker, fallback


def build_navigator(cfg: Config, seed: int) -> Navigator:
    watch_interrupts()  # CasADi can swallow a Ctrl-C while it builds a solver: the run sees it
    interrupts = interrupt_mark()
    rngs = component_rngs(seed)
    around = build_surroundings(cfg, rngs)
    planner, tracker, fallback = build_deciders(cfg, rngs, around)
    return Navigator(
        plant=around.plant,
        sensing=around.sensing,
        planner=planner,
        tracker=tracker,
        fallback=fallback,
        interrupts=interrupts,
    )


def build_lidar_sensing(
    cfg: Config,
    world: World,
    plant: Plant,
    rng: np.random.Generator,
    field: DistanceField | None = None,
    online: OnlineMap | None = None,
):
    """`LidarSensing` on the plant's sensors (`Plant.sensors`: LIDAR, target, wheels); the
    LIDAR and the beacon share the sensing Generator; ``field``: the map's distance field;
    ``online``: the map built from the scans instead."""
    from mjnav.sensing.lidar_sensing import LidarSensing

    loc = cfg.sensing.localization
    sensors = plant.sensors(cfg.sensing.lidar, loc.beacon_noise, rng)
    return LidarSensing(
        cfg.sensing,
        world,
        sensors,
        rng,
        robot_radius=cfg.robot.radius,
        start=cfg.world.start,
        field=None if online is not None else field,
        online=online,
    )
