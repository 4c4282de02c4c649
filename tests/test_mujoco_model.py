"""models/diffbot and the worlds built from scenarios: Menagerie conventions, every model compiles
and steps 10 s of random commands with no MuJoCo warning, and the package ships the models."""

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from mjnav.config import RobotConfig, load_config
from mjnav.disturbance import Disturbance
from mjnav.plants.mujoco import MujocoPlant
from mjnav.sim import model_path, mujoco
from mjnav.sim.world_model import BIT_OBSTACLE, build_world, robot_name

REPO = Path(__file__).resolve().parents[1]
DIFFBOT = REPO / "models" / "diffbot"
SCENARIOS = ("paper-static", "paper-dynamic", "paper-indoor")


def _warnings(data: mujoco.MjData) -> dict[str, int]:
    return {
        mujoco.mjtWarning(i).name: int(data.warning[i].number)
        for i in range(len(data.warning))
        if data.warning[i].number
    }


MODEL_FILES = ("diffbot.xml", "scene.xml", "README.md", "CHANGELOG.md", "LICENSE")


def test_shipped_models_are_the_repository_files():
    for name in MODEL_FILES:
        assert model_path("diffbot", name).read_bytes() == (DIFFBOT / name).read_bytes()
    pyproject = (REPO / "pyproject.toml").read_text()
    assert (
        '"mjnav.sim" = ["models/diffbot/*.xml", "models/diffbot/*.md", "models/diffbot/LICENSE"]'
        in pyproject
    )


@pytest.mark.parametrize("model", sorted(p.name for p in (REPO / "models").iterdir()))
def test_every_model_directory_has_what_menagerie_asks(model):
    """Menagerie's model-directory convention: the robot file named after the directory, a
    scene that includes it, and a README, a CHANGELOG and a LICENSE beside them."""
    here = REPO / "models" / model
    assert sorted(p.name for p in here.iterdir() if p.is_file()) == sorted(
        [f"{model}.xml", "scene.xml", "README.md", "CHANGELOG.md", "LICENSE"]
    )
    include = ET.parse(here / "scene.xml").getroot().find("include")
    assert include is not None and include.get("file") == f"{model}.xml"
    assert (here / "LICENSE").read_text().startswith("MIT License\n\nCopyright (c) ")
    assert "\n## " in (here / "CHANGELOG.md").read_text()  # at least one dated entry


def test_robot_file_holds_only_the_robot_and_everything_is_named():
    root = ET.parse(DIFFBOT / "diffbot.xml").getroot()
    assert root.find("worldbody/light") is None
    assert not [g for g in root.iter("geom") if g.get("type") == "plane"]
    sections = [root.find(s) for s in ("worldbody", "actuator", "sensor", "keyframe", "asset")]
    unnamed = [
        el.tag
        for sec in sections
        for el in sec.iter()
        if el is not sec and el.tag != "inertial" and not el.get("name")
    ]
    assert {el.tag for sec in sections for el in sec.iter()} >= {
        "body",
        "geom",
        "joint",
        "freejoint",
        "site",
        "camera",
        "motor",
        "jointpos",
        "gyro",
        "key",
    }
    assert unnamed == []
    classes = {d.get("class") for d in root.iter("default")}
    assert {"diffbot", "visual", "collision", "wheel", "caster", "footprint"} <= classes
    scene = ET.parse(DIFFBOT / "scene.xml").getroot()
    assert scene.find("include").get("file") == "diffbot.xml"
    assert scene.find("worldbody/light") is not None
    assert scene.find("worldbody/geom").get("type") == "plane"


def test_model_geometry_matches_the_robot_config():
    model = mujoco.MjModel.from_xml_path(str(DIFFBOT / "scene.xml"))
    robot = RobotConfig()
    left, right = model.body("left_wheel").pos, model.body("right_wheel").pos
    assert np.linalg.norm(left - right) / 2 == pytest.approx(robot.half_track)
    assert model.geom("footprint").size[0] == pytest.approx(robot.radius)
    for w in ("left_wheel", "right_wheel"):  # sphere collision wheels (no yaw drift)
        g = model.geom(w)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE and g.group[0] == 3
        assert model.joint(w).type[0] == mujoco.mjtJoint.mjJNT_HINGE
    for tyre in ("left_tyre", "right_tyre"):  # cylinders for looks only
        g = model.geom(tyre)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
        assert (g.contype[0], g.conaffinity[0], g.group[0]) == (0, 0, 2)
    caster = model.geom("caster")
    assert (caster.condim[0], caster.priority[0]) == (1, 1)
    assert np.all(caster.friction == 0)
    assert (
        model.site("lidar").id >= 0 and model.sensor("gyro").type[0] == mujoco.mjtSensor.mjSENS_GYRO
    )
    for s in ("left_encoder", "right_encoder"):
        assert model.sensor(s).type[0] == mujoco.mjtSensor.mjSENS_JOINTPOS
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.timestep == pytest.approx(0.002)
    # the home keyframe rests on the floor: after 1 s it has barely moved and stands level
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_step(model, data, 500)
    assert np.abs(data.body("base").xpos - [0, 0, 0.075]).max() < 1e-3
    assert abs(data.body("base").xquat[0]) > 0.99999


@pytest.mark.parametrize("name", ["diffbot.xml", "scene.xml"])
def test_model_file_steps_10_s_of_random_torques_without_warnings(name):
    model = mujoco.MjModel.from_xml_path(str(DIFFBOT / name))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    for _ in range(500):  # a new command every 20 ms for 10 s
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data, 10)
    assert data.time == pytest.approx(10.0)
    assert _warnings(data) == {}
    assert np.all(np.isfinite(data.qpos))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_world_compiles_and_steps_10_s_of_random_commands_without_warnings(scenario):
    cfg = load_config(scenario)
    wm = build_world(cfg)
    m = wm.model
    names = {m.geom(i).name for i in range(m.ngeom)}
    assert {"floor", "wall_xmin", "wall_xmax", "wall_ymin", "wall_ymax"} <= names
    assert {f"obstacle_{i}" for i in range(len(cfg.world.obstacles))} <= names
    assert m.nmocap == 1 + sum(ob.path is not None for ob in cfg.world.obstacles)
    for g in wm.obstacle_geoms:  # obstacles meet the robot's footprint only
        assert m.geom_group[g] == 0 and m.geom_conaffinity[g] == BIT_OBSTACLE
    assert all(m.geom_group[g] == 3 for g in wm.robot_collision_geoms)
    assert m.geom(robot_name("footprint")).id in wm.robot_collision_geoms
    dist = Disturbance(cfg.disturbance, np.random.default_rng(1))
    plant = MujocoPlant(wm, cfg.robot, cfg.plant.mujoco, cfg.loop.control_period, dist)
    plant.reset(np.asarray(cfg.world.start))
    rng = np.random.default_rng(0)
    for _ in range(100):  # random (v, omega) for 10 s, through the firmware
        plant.step(rng.uniform([-0.8, -2.0], [0.8, 2.0]), brake=bool(rng.random() < 0.1))
    assert plant.t == pytest.approx(10.0)
    assert _warnings(plant.data) == {}


def test_importing_mjnav_sim_sets_mujoco_gl_and_nothing_else_imports_mujoco():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = (
        "import sys, os\n"
        "import mjnav.study.batch, mjnav.cli, mjnav.record, mjnav.build, mjnav.metrics\n"
        "from mjnav.record import versions\n"
        "v = versions()\n"
        "print('mujoco' in sys.modules, v['mujoco'])\n"
        "import mjnav.sim\n"
        "print(os.environ['MUJOCO_GL'], mjnav.sim.mujoco.__version__)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.split("\n")
    assert lines[0] == f"False {mujoco.__version__}"
    assert lines[1] == f"egl {mujoco.__version__}"
