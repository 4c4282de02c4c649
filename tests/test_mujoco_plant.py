"""mjnav.plants.mujoco: the firmware wheel loop, straight lines and circles, braking, collisions
from contacts, the disturbance applied like the kinematic plant's, and paper-static end to end."""

import numpy as np
import pytest
from helpers import TINY

from mjnav.build import build_navigator, build_plant, check_available
from mjnav.cli import main
from mjnav.config import load_config
from mjnav.disturbance import Disturbance
from mjnav.errors import ConfigError
from mjnav.loop import STOPPED_SPEED, run_episode
from mjnav.metrics import run_metrics
from mjnav.plants.kinematic import KinematicPlant, wheel_setpoints
from mjnav.world import World

OPEN = [  # a large empty arena: nothing to hit
    "world.obstacles=[]",
    "world.bounds=[-10.0, 10.0, -10.0, 10.0]",
    "world.target.position=[9.0, 9.0]",
]


def plant_for(overrides=(), scenario="paper-static", seed=0):
    cfg = load_config(scenario, [*OPEN, *overrides] if scenario == "paper-static" else overrides)
    return build_plant(cfg, Disturbance(cfg.disturbance, np.random.default_rng(seed))), cfg


def test_straight_command_drifts_less_than_a_tenth_of_a_degree_over_2_m():
    plant, _ = plant_for()
    plant.reset(np.array([0.0, 0.0, 0.3]))
    st = None
    while plant.pose()[0] ** 2 + plant.pose()[1] ** 2 < 4.0:
        st = plant.step(np.array([0.5, 0.0]))
    assert st.t < 6.0
    assert abs(np.degrees(st.pose[2] - 0.3)) < 0.1
    lateral = -np.sin(0.3) * st.pose[0] + np.cos(0.3) * st.pose[1]
    assert abs(lateral) < 0.005  # [m] it also stays on the line


@pytest.mark.parametrize(("v", "w"), [(0.4, 0.8), (0.3, -0.5), (0.6, 1.5)])
def test_constant_command_traces_a_circle_of_radius_v_over_omega(v, w):
    plant, _ = plant_for(["loop.control_period=0.02"])
    plant.reset(np.zeros(3))
    pts = []
    for _ in range(int(2.2 * np.pi / abs(w) / plant.dt)):  # a bit more than a full turn
        pts.append(plant.step(np.array([v, w])).pose[:2])
    pts = np.array(pts[int(0.5 / plant.dt) :])  # past the start-up transient
    a = np.c_[2 * pts, np.ones(len(pts))]  # least-squares circle fit
    cx, cy, c = np.linalg.lstsq(a, (pts**2).sum(axis=1), rcond=None)[0]
    radius = np.sqrt(c + cx**2 + cy**2)
    assert radius == pytest.approx(v / abs(w), rel=0.02)
    assert np.hypot(*(pts - [cx, cy]).T).std() < 0.01 * radius  # a circle, not a spiral


@pytest.mark.parametrize("command", [(0.3, 0.0), (0.0, 1.5), (0.3, 0.6), (-0.2, 0.0)])
def test_wheel_speeds_reach_the_pi_set_points_within_5_percent_after_0_2_s(command):
    plant, _ = plant_for(["loop.control_period=0.02"])
    plant.reset(np.zeros(3))
    for _ in range(10):  # 0.2 s
        st = plant.step(np.array(command))
    setpoint = np.array(st.info["wheel_setpoint"])
    # eqs. 49-50: the set-points are the body command on the wheels
    v, w = command
    b, r = plant.b, plant.r
    np.testing.assert_allclose(setpoint, [(v - b * w) / r, (v + b * w) / r])
    true_speed = plant.data.qvel[plant._wheel_v]
    scale = np.abs(setpoint).max()
    assert np.abs(true_speed - setpoint).max() <= 0.05 * scale
    assert np.abs(np.array(st.info["wheel_speed"]) - setpoint).max() <= 0.05 * scale
    # and they stay there
    for _ in range(20):
        st = plant.step(np.array(command))
    assert np.abs(plant.data.qvel[plant._wheel_v] - setpoint).max() <= 0.01 * scale


def test_motor_torque_is_limited_and_a_full_speed_step_takes_longer():
    plant, _ = plant_for(["loop.control_period=0.02"])
    plant.reset(np.zeros(3))
    torques = []
    for _ in range(10):
        st = plant.step(np.array([0.8, 0.0]))
        torques.append(st.info["wheel_torque"])
    assert np.abs(torques).max() == pytest.approx(plant.torque_max.max())
    assert np.all(np.abs(torques) <= plant.torque_max + 1e-12)
    assert st.velocity[0] < 0.95 * 0.8  # still accelerating at 0.2 s: the motors limit it


def test_brake_stops_the_body_and_the_loop_keeps_braking_until_stopped(write_toml):
    plant, _ = plant_for()
    plant.reset(np.zeros(3))
    for _ in range(20):
        plant.step(np.array([0.8, 0.0]))
    assert plant.body_velocity()[0] > 0.7
    st = plant.step(np.zeros(2), brake=True)
    assert np.abs(st.velocity).max() > STOPPED_SPEED  # one brake period does not stop it
    for _ in range(10):
        st = plant.step(np.zeros(2), brake=True)
    assert np.abs(st.velocity).max() <= STOPPED_SPEED
    assert st.info["wheel_setpoint"] == [0.0, 0.0]

    cfg = load_config(str(write_toml(TINY)), ['plant.kind="mujoco"'])
    ep = run_episode(cfg, build_navigator(cfg, 0))
    brake_t = next(e["t"] for e in ep.events if e["event"] == "brake")
    assert ep.outcome == "reached" and ep.final_speed <= STOPPED_SPEED
    assert ep.final_t > brake_t + cfg.loop.control_period - 1e-9  # it took more than one step
    assert run_metrics(cfg, ep, 0)["success"] is True


def test_collision_comes_from_contacts_and_agrees_with_the_footprint_check():
    # drive straight at a circle: contact and footprint check must agree to one step
    cfg = load_config(
        "paper-static",
        ["world.start=[0.0, 2.2, 0.0]", "world.target.position=[4.0, 2.2]", 'plant.kind="mujoco"'],
    )
    plant = build_plant(cfg, Disturbance(cfg.disturbance, np.random.default_rng(0)))
    world = World(cfg.world)
    plant.reset(np.asarray(cfg.world.start))
    contact_k = footprint_k = None
    for k in range(100):
        st = plant.step(np.array([0.3, 0.0]))
        if st.info["footprint_collided"] and footprint_k is None:
            footprint_k = k
        if st.collided and contact_k is None:
            contact_k = k
            assert st.info["contacts"] == ["obstacle_0"]
            clearance, idx = world.clearance(st.pose[:2], st.t)
            assert idx == 0 and clearance == pytest.approx(cfg.robot.radius, abs=0.03)
        if contact_k is not None and footprint_k is not None:
            break
    assert contact_k is not None and footprint_k is not None
    assert abs(contact_k - footprint_k) <= 1


def test_collision_with_a_wall_ends_the_run():
    cfg = load_config(
        "paper-static",
        [
            'plant.kind="mujoco"',
            "world.start=[0.0, -0.5, -1.5707963]",
            "tracker.pid.kp_heading=0.0",
            "tracker.pid.kd_heading=0.0",
        ],
    )
    plant = build_plant(cfg, Disturbance(cfg.disturbance, np.random.default_rng(0)))
    plant.reset(np.asarray(cfg.world.start))
    for _ in range(30):
        st = plant.step(np.array([0.5, 0.0]))
        if st.collided:
            break
    assert st.collided and st.info["contacts"] == ["wall_ymin"]
    assert st.pose[1] == pytest.approx(-1.0 + cfg.robot.radius, abs=0.03)


def test_moving_obstacles_and_target_follow_the_world_functions():
    plant, cfg = plant_for(scenario="paper-dynamic")
    world = World(cfg.world)
    plant.reset(np.asarray(cfg.world.start))
    for _ in range(37):
        st = plant.step(np.array([0.0, 0.0]), brake=True)
    m, d = plant.model, plant.data
    for i, sh in enumerate(world.obstacles_at(st.t)):
        np.testing.assert_allclose(d.body(f"obstacle_{i}").xpos[:2], [sh.cx, sh.cy], atol=1e-12)
    np.testing.assert_allclose(
        d.mocap_pos[m.body_mocapid[m.body("target").id], :2], world.target_position(st.t)
    )


def test_disturbance_draws_are_the_kinematic_plants_and_enter_the_set_points():
    over = ['disturbance.model="d1"']
    mj, cfg = plant_for(over, seed=5)
    kin = KinematicPlant(
        cfg.robot,
        World(cfg.world),
        Disturbance(cfg.disturbance, np.random.default_rng(5)),
        cfg.loop.control_period,
    )
    mj.reset(np.zeros(3))
    kin.reset(np.zeros(3))
    u = np.array([0.4, 0.3])
    for _ in range(20):
        a, b = mj.step(u), kin.step(u)
        assert a.info["disturbance"] == b.info["disturbance"]
        np.testing.assert_allclose(a.info["setpoint"], b.velocity)  # command + noise


def test_state_disturbance_moves_the_robot_by_the_draw_times_the_period():
    plant, _ = plant_for(
        [
            'disturbance.model="custom"',
            "disturbance.mean=[0.05, -0.02]",
            'disturbance.enters="state"',
        ]
    )
    plant.reset(np.zeros(3))
    for _ in range(10):
        st = plant.step(np.zeros(2))
    np.testing.assert_allclose(st.pose[:2], [0.05, -0.02], atol=2e-3)  # 10 x 0.1 s x mean


def test_same_seed_gives_the_same_trajectory():
    def run(seed):
        plant, _ = plant_for(['disturbance.model="d1"'], seed=seed)
        plant.reset(np.zeros(3))
        return np.array([plant.step(np.array([0.5, 0.4])).pose for _ in range(30)])

    a, b, c = run(1), run(1), run(2)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        (
            "loop.control_period=0.05",
            "loop.control_period = 0.05: the MuJoCo vehicle needs a whole multiple of its "
            "wheel-loop period plant.mujoco.wheel_loop_period = 0.02 s",
        ),
        (
            "plant.mujoco.wheel_loop_period=0.003",
            "plant.mujoco.wheel_loop_period = 0.003: must be a whole multiple of the physics "
            "timestep 0.002 s",
        ),
        ("robot.half_track=0.25", "robot.half_track = 0.25: the MuJoCo diffbot has 0.2 m"),
        ("robot.radius=0.3", "robot.radius = 0.3: the MuJoCo diffbot has 0.25 m"),
    ],
)
def test_configs_the_vehicle_cannot_run_are_rejected(capsys, tmp_path, override, fragment):
    cfg = load_config("paper-static", ['plant.kind="mujoco"', override])
    with pytest.raises(ConfigError, match=r"^plant\.kind = mujoco: "):
        check_available(cfg)
    code = main(["run", "--plant", "mujoco", "--set", override, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and fragment in err
    assert not (tmp_path / "o").exists()


def test_control_period_of_0_1_s_is_5_wheel_loop_periods():
    plant, _ = plant_for()
    assert (plant.dt, plant.ticks, plant.substeps) == (0.1, 5, 10)
    plant.reset(np.zeros(3))
    assert plant.step(np.zeros(2)).t == pytest.approx(0.1)


@pytest.mark.slow
def test_paper_static_d1_on_the_mujoco_plant_10_seeds():
    cfg = load_config("paper-static", ['plant.kind="mujoco"', 'disturbance.model="d1"'])
    runs = [run_metrics(cfg, run_episode(cfg, build_navigator(cfg, s)), s) for s in range(10)]
    assert [r["success"] for r in runs] == [True] * 10
    assert np.mean([r["tracking_error_m"] for r in runs]) <= 0.06
    assert min(r["min_clearance_m"] for r in runs) > 0


@pytest.mark.parametrize("scenario", ["paper-static", "paper-dynamic"])
def test_firmware_and_contacts_are_their_numpy_forms(scenario):
    """Each wheel period of a drive with starts, stops, reversals and a crash: the firmware's
    torques and state, and the contacts, as the NumPy forms give them."""
    cfg = load_config(scenario)
    plant = build_plant(cfg, Disturbance(cfg.disturbance, np.random.default_rng(0)))
    plant.reset(np.asarray(cfg.world.start, dtype=float))
    rng = np.random.default_rng(1)
    checked = 0
    for k in range(1200):  # then straight on, into whatever is ahead
        u = np.array([0.0, 0.0]) if k % 40 < 5 else rng.uniform([-0.3, -2.0], [0.8, 2.0])
        u = np.array([0.8, 0.0]) if k >= 300 else u
        setpoint = wheel_setpoints(u, plant.b, plant.r)
        state = (list(plant._enc_prev), list(plant._integral), list(plant._out_of_band),
                 list(plant._wheel_meas))  # fmt: skip
        plant.firmware(setpoint)
        got = (plant.data.ctrl.copy(), plant._enc_prev[:], plant._integral[:],
               plant._out_of_band[:], plant._wheel_meas[:])  # fmt: skip
        plant._enc_prev[:], plant._integral[:], plant._out_of_band[:], plant._wheel_meas[:] = state
        plant.firmware_numpy(setpoint)
        ref = (plant.data.ctrl.copy(), plant._enc_prev[:], plant._integral[:],
               plant._out_of_band[:], plant._wheel_meas[:])  # fmt: skip
        assert np.array_equal(got[0], ref[0]) and got[1:] == ref[1:]
        plant.wheel_tick(setpoint)
        assert plant.obstacle_contacts() == plant.obstacle_contacts_numpy()
        checked += bool(plant.obstacle_contacts())
    assert checked > 0  # some periods with the robot against an obstacle or a wall
