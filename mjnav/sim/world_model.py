"""Build the MuJoCo world of a scenario with `mujoco.MjSpec`: floor, light, arena walls,
obstacles, the target and the diffbot (models/diffbot/diffbot.xml, attached as ``robot/``).

Static obstacles are world geoms (cylinders for circles, boxes with yaw); moving obstacles and
the target are mocap bodies whose positions `WorldModel.set_mocap` takes from
`mjnav.world.World.obstacles_at` / `target_position`, the functions the kinematic plant, the
sensing and the plots use, so every plant sees the same motion.

Names (look them up with ``model.body(name)``, ``model.geom(name)``):
  floor, sun, top                       floor geom, light, top camera
  wall_xmin, wall_xmax, wall_ymin, wall_ymax     arena walls (the bounds' edge)
  obstacle_<i>                          geom of ``world.obstacles[i]`` (and its mocap body if
                                        it moves)
  target                                mocap body and marker geom of the target
  robot/<name>                          every element of diffbot.xml (robot/base, ...)
Geom groups: 0 obstacles and walls (what a LIDAR sees), 1 floor and target marker,
2 robot visual, 3 robot collision.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mjnav.config import Config
from mjnav.sim.assets import model_path
from mjnav.world import World, path_position

ROBOT_PREFIX = "robot/"
OBSTACLE_HEIGHT = 0.5  # [m] obstacles are prisms this tall (the LIDAR plane is at 0.235 m)
WALL_THICKNESS = 0.1  # [m] walls stand outside the bounds, inner face on the edge
WALL_HEIGHT = 0.3  # [m]
GROUP_OBSTACLE, GROUP_WORLD = 0, 1
# contype/conaffinity bits: 1 touches the floor (wheels, caster), 2 obstacle vs robot footprint
BIT_FLOOR, BIT_OBSTACLE = 1, 2

RGBA_STATIC = (0.55, 0.55, 0.58, 1.0)
RGBA_MOVING = (0.95, 0.55, 0.15, 1.0)
RGBA_WALL = (0.35, 0.35, 0.4, 1.0)
RGBA_TARGET = (0.2, 0.8, 0.3, 0.8)


def robot_name(name: str) -> str:
    """The world's name of a diffbot element: ``robot_name("base") == "robot/base"``."""
    return ROBOT_PREFIX + name


def _yaw_quat(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


def _add_obstacle_geom(parent, name: str, sh, rgba, z: float) -> None:
    if sh.kind == "circle":
        parent.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[sh.radius, OBSTACLE_HEIGHT / 2, 0.0],
            pos=[0.0, 0.0, z],
            rgba=rgba,
            group=GROUP_OBSTACLE,
            contype=0,
            conaffinity=BIT_OBSTACLE,
        )
    else:
        parent.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[sh.hx, sh.hy, OBSTACLE_HEIGHT / 2],
            pos=[0.0, 0.0, z],
            quat=_yaw_quat(sh.yaw),
            rgba=rgba,
            group=GROUP_OBSTACLE,
            contype=0,
            conaffinity=BIT_OBSTACLE,
        )


def build_world_spec(cfg: Config, *, offscreen: tuple[int, int] = (640, 480)) -> mujoco.MjSpec:
    """The scenario's world as an `mujoco.MjSpec` (not compiled): see the module docstring.

    ``offscreen`` is the (width, height) [px] of the off-screen framebuffer for video.
    """
    world = World(cfg.world)
    robot = mujoco.MjSpec.from_file(str(model_path("diffbot", "diffbot.xml")))
    spec = mujoco.MjSpec()
    spec.modelname = f"mjnav {cfg.scenario.name}"
    # the robot file carries the physics options it was tuned with; the world adopts them
    # (attach keeps the parent's options and warns on a conflict)
    for key in ("timestep", "integrator", "cone", "impratio"):
        setattr(spec.option, key, getattr(robot.option, key))
    spec.visual.global_.offwidth = max(offscreen[0], 640)
    spec.visual.global_.offheight = max(offscreen[1], 480)
    spec.visual.quality.offsamples = 0  # no multisampling: software rendering 2x faster
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]

    xmin, xmax, ymin, ymax = world.bounds
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    span_x, span_y = xmax - xmin, ymax - ymin
    tex = spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.82, 0.82, 0.8],
        rgb2=[0.74, 0.74, 0.72],
        width=64,
        height=64,
    )
    mat = spec.add_material(name="grid", texrepeat=[1.0, 1.0], texuniform=True)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    spec.worldbody.add_light(
        name="sun",
        pos=[cx, cy, 10.0],
        dir=[0.0, 0.0, -1.0],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.45, 0.45, 0.45],
    )
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[span_x / 2 + 1.0, span_y / 2 + 1.0, 0.05],
        pos=[cx, cy, 0.0],
        material="grid",
        group=GROUP_WORLD,
        contype=BIT_FLOOR,
        conaffinity=BIT_FLOOR,
        friction=[1.0, 0.005, 0.0001],
    )
    t = WALL_THICKNESS
    walls = {
        "wall_xmin": ([xmin - t / 2, cy], [t / 2, span_y / 2 + t]),
        "wall_xmax": ([xmax + t / 2, cy], [t / 2, span_y / 2 + t]),
        "wall_ymin": ([cx, ymin - t / 2], [span_x / 2 + t, t / 2]),
        "wall_ymax": ([cx, ymax + t / 2], [span_x / 2 + t, t / 2]),
    }
    for name, (pos, half) in walls.items():
        spec.worldbody.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half[0], half[1], WALL_HEIGHT / 2],
            pos=[pos[0], pos[1], WALL_HEIGHT / 2],
            rgba=RGBA_WALL,
            group=GROUP_OBSTACLE,
            contype=0,
            conaffinity=BIT_OBSTACLE,
        )
    for i, sh in enumerate(world.obstacles_at(0.0)):
        name = f"obstacle_{i}"
        if world.is_moving(i):
            body = spec.worldbody.add_body(name=name, mocap=True, pos=[sh.cx, sh.cy, 0.0])
            _add_obstacle_geom(body, name, sh, RGBA_MOVING, OBSTACLE_HEIGHT / 2)
        else:
            frame = spec.worldbody.add_frame(pos=[sh.cx, sh.cy, 0.0])
            _add_obstacle_geom(frame, name, sh, RGBA_STATIC, OBSTACLE_HEIGHT / 2)
    tx, ty = world.target_position(0.0)
    target = spec.worldbody.add_body(name="target", mocap=True, pos=[tx, ty, 0.0])
    target.add_geom(
        name="target",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.12, 0.2, 0.0],
        pos=[0.0, 0.0, 0.2],
        rgba=RGBA_TARGET,
        group=GROUP_WORLD,
        contype=0,
        conaffinity=0,
    )
    # orthographic top view: fovy is the visible height [m]; frame the arena with a margin
    aspect = offscreen[0] / offscreen[1]
    extent = 1.08 * max(span_y + 2 * t, (span_x + 2 * t) / aspect)
    spec.worldbody.add_camera(
        name="top",
        pos=[cx, cy, 20.0],
        quat=[1.0, 0.0, 0.0, 0.0],
        fovy=extent,
        proj=mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC,
    )
    mount = spec.worldbody.add_frame(name="robot_mount")
    spec.attach(robot, frame=mount, prefix=ROBOT_PREFIX)
    return spec


@dataclass(frozen=True)
class WorldModel:
    """A compiled scenario world and the named ids the plant and the video need."""

    model: mujoco.MjModel
    world: World
    obstacle_mocap: tuple[int, ...]  # mocap id per obstacle index, -1 when it is static
    target_mocap: int
    robot_collision_geoms: np.ndarray  # geom ids of the robot in the collision group
    obstacle_geoms: np.ndarray  # geom ids of obstacles and walls
    footprint_radius: float  # [m] of the robot's footprint geom
    half_track: float  # [m] b, from the wheel bodies' positions
    wheel_radius: float  # [m] from the wheel collision spheres

    def mocap_xy(self, t: float) -> np.ndarray:
        """[m] (nmocap, 2) places of the moving obstacles and the target at time ``t`` [s]."""
        out = np.zeros((self.model.nmocap, 2))
        for i, mid in enumerate(self.obstacle_mocap):
            if mid >= 0:
                out[mid] = path_position(self.world.cfg.obstacles[i].path, t)
        out[self.target_mocap] = self.world.target_position(t)
        return out

    def set_mocap(self, data: mujoco.MjData, t: float) -> None:
        """Moving obstacles and target to their places at time ``t`` [s]."""
        data.mocap_pos[:, :2] = self.mocap_xy(t)

    def geom_label(self, gid: int) -> str:
        return self.model.geom(int(gid)).name


def compile_world(spec: mujoco.MjSpec, world: World) -> WorldModel:
    """Compile a spec from `build_world_spec` and resolve its names once."""
    model = spec.compile()
    obstacle_mocap = tuple(
        int(model.body_mocapid[model.body(f"obstacle_{i}").id]) if world.is_moving(i) else -1
        for i in range(world.n_obstacles)
    )
    target_mocap = int(model.body_mocapid[model.body("target").id])
    base = model.body(robot_name("base")).id
    robot_bodies = {b for b in range(model.nbody) if _is_descendant(model, b, base)}
    robot_collision = np.array(
        [
            g
            for g in range(model.ngeom)
            if model.geom_bodyid[g] in robot_bodies and model.geom_group[g] == 3
        ],
        dtype=int,
    )
    names = [f"wall_{s}" for s in ("xmin", "xmax", "ymin", "ymax")]
    names += [f"obstacle_{i}" for i in range(world.n_obstacles)]
    obstacle_geoms = np.array([model.geom(n).id for n in names], dtype=int)
    left = model.body(robot_name("left_wheel")).pos
    right = model.body(robot_name("right_wheel")).pos
    return WorldModel(
        model=model,
        world=world,
        obstacle_mocap=obstacle_mocap,
        target_mocap=target_mocap,
        robot_collision_geoms=robot_collision,
        obstacle_geoms=obstacle_geoms,
        footprint_radius=float(model.geom(robot_name("footprint")).size[0]),
        half_track=float(np.linalg.norm(left - right) / 2),
        wheel_radius=float(model.geom(robot_name("left_wheel")).size[0]),
    )


def _is_descendant(model: mujoco.MjModel, body: int, root: int) -> bool:
    while body > 0:
        if body == root:
            return True
        body = int(model.body_parentid[body])
    return body == root


def build_world(cfg: Config, *, offscreen: tuple[int, int] | None = None) -> WorldModel:
    """Build and compile the scenario's world (see `build_world_spec`)."""
    mj = cfg.plant.mujoco
    size = offscreen or (mj.video_width, mj.video_height)
    return compile_world(build_world_spec(cfg, offscreen=size), World(cfg.world))
