"""mjnav.plants.kinematic: eq. 52 Euler step, wheel limits, disturbance, brake, collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjnav.config import DisturbanceConfig, ObstacleConfig, PathConfig, RobotConfig, WorldConfig
from mjnav.disturbance import Disturbance
from mjnav.plants import KinematicPlant, wheel_limited
from mjnav.world import World

ROBOT = RobotConfig()  # b = 0.2, wheel 1.0 m/s, v 0.8 m/s, omega 2.0 rad/s
OPEN = WorldConfig(bounds=(-50.0, 50.0, -50.0, 50.0))


def _plant(
    model: str = "none",
    seed: int = 0,
    world: WorldConfig = OPEN,
    dt: float = 0.1,
    robot: RobotConfig = ROBOT,
    **dist,
) -> KinematicPlant:
    disturbance = Disturbance(DisturbanceConfig(model=model, **dist), np.random.default_rng(seed))
    return KinematicPlant(robot, World(world), disturbance, dt)


# --------------------------------------------------------------------------- eq. 52


def test_one_euler_step_by_hand():
    plant = _plant()
    first = plant.reset(np.array([1.0, 2.0, 0.3]))
    assert first.t == 0.0
    np.testing.assert_array_equal(first.pose, (1.0, 2.0, 0.3))
    st = plant.step(np.array([0.5, 0.4]))
    expected = (1.0 + 0.1 * 0.5 * math.cos(0.3), 2.0 + 0.1 * 0.5 * math.sin(0.3), 0.3 + 0.04)
    np.testing.assert_allclose(st.pose, expected, atol=1e-15)
    np.testing.assert_array_equal(st.velocity, (0.5, 0.4))
    assert st.t == pytest.approx(0.1, abs=1e-12)
    assert not st.collided


def test_two_steps_use_the_heading_at_the_start_of_each_step():
    plant = _plant(dt=0.5)
    plant.reset(np.array([0.0, 0.0, 0.0]))
    plant.step(np.array([0.4, 1.0]))  # x = 0.2, theta = 0.5
    st = plant.step(np.array([0.4, 1.0]))
    np.testing.assert_allclose(
        st.pose, (0.2 + 0.2 * math.cos(0.5), 0.2 * math.sin(0.5), 1.0), atol=1e-15
    )
    assert st.t == 1.0


def test_heading_wraps_to_minus_pi_plus_pi():
    plant = _plant()
    plant.reset(np.array([0.0, 0.0, math.pi - 0.01]))
    st = plant.step(np.array([0.0, 1.0]))
    assert st.pose[2] == pytest.approx(-math.pi + 0.09, abs=1e-12)


def test_step_applies_wheel_limits():
    plant = _plant()
    plant.reset(np.array([0.0, 0.0, 0.0]))
    st = plant.step(np.array([0.8, 2.0]))
    np.testing.assert_allclose(st.velocity, (2.0 / 3.0, 5.0 / 3.0), atol=1e-12)
    np.testing.assert_allclose(st.pose, (0.1 * 2.0 / 3.0, 0.0, 0.1 * 5.0 / 3.0), atol=1e-12)


def test_time_does_not_drift():
    plant = _plant(dt=0.1)
    plant.reset(np.zeros(3))
    for _ in range(1000):
        st = plant.step(np.zeros(2))
    assert st.t == 100.0


# --------------------------------------------------------------------------- wheel limits


@pytest.mark.parametrize(
    ("u", "expected"),
    [
        ((0.5, 0.4), (0.5, 0.4)),  # within every limit: unchanged
        ((0.8, 2.0), (2.0 / 3.0, 5.0 / 3.0)),  # right wheel 1.2 m/s: both scaled by 1/1.2
        ((-0.8, -2.0), (-2.0 / 3.0, -5.0 / 3.0)),
        ((0.8, -2.0), (2.0 / 3.0, -5.0 / 3.0)),
        ((2.0, 0.0), (0.8, 0.0)),  # v_max
        ((-3.0, 0.0), (-0.8, 0.0)),
        ((0.0, 5.0), (0.0, 2.0)),  # omega_max (wheels at 0.4 m/s)
        ((0.0, -5.0), (0.0, -2.0)),
    ],
)
def test_wheel_limited_hand_computed(u, expected):
    np.testing.assert_allclose(wheel_limited(np.array(u), ROBOT), expected, atol=1e-12)


def test_wheel_limited_keeps_turning_radius_when_scaling():
    robot = RobotConfig(half_track=0.25, wheel_speed_max=0.5, v_max=0.8, omega_max=2.0)
    rng = np.random.default_rng(11)
    scaled = 0
    for _ in range(500):
        u = rng.uniform([-0.8, -2.0], [0.8, 2.0])  # within the body limits
        v, w = wheel_limited(u, robot)
        peak_in = max(abs(u[0] + 0.25 * u[1]), abs(u[0] - 0.25 * u[1]))
        if peak_in > 0.5:
            scaled += 1
            # same direction, same ratio: v / omega (the turning radius of eq. 51) is kept
            assert v * u[1] == pytest.approx(w * u[0], abs=1e-12)
            assert np.sign(v) == np.sign(u[0]) and np.sign(w) == np.sign(u[1])
            assert v / u[0] == pytest.approx(0.5 / peak_in, rel=1e-12)
            # the faster wheel lands exactly on the limit
            assert max(abs(v + 0.25 * w), abs(v - 0.25 * w)) == pytest.approx(0.5, abs=1e-12)
        else:
            np.testing.assert_array_equal((v, w), u)
    assert scaled > 100


def test_wheel_limited_respects_all_limits():
    robot = RobotConfig(half_track=0.3, wheel_speed_max=0.6, v_max=0.5, omega_max=1.5)
    rng = np.random.default_rng(12)
    for u in rng.uniform(-5.0, 5.0, (500, 2)):
        v, w = wheel_limited(u, robot)
        assert abs(v) <= 0.5 + 1e-12
        assert abs(w) <= 1.5 + 1e-12
        assert abs(v + 0.3 * w) <= 0.6 + 1e-12
        assert abs(v - 0.3 * w) <= 0.6 + 1e-12


# --------------------------------------------------------------------------- disturbance

N_DRAWS = 20000


def _mean_var_within(samples: np.ndarray, mean: float, var: float, sigmas: float = 5.0) -> None:
    n = len(samples)
    se_mean = math.sqrt(var / n)
    se_var = var * math.sqrt(2.0 / (n - 1))  # Gaussian sample variance
    for k in range(2):
        assert abs(samples[:, k].mean() - mean) < sigmas * se_mean
        assert abs(samples[:, k].var(ddof=1) - var) < sigmas * se_var


@pytest.mark.parametrize(("model", "mean", "var"), [("d1", 0.0, 0.03), ("d2", 0.1, 0.03)])
def test_disturbance_moments(model, mean, var):
    d = Disturbance(DisturbanceConfig(model=model), np.random.default_rng(5))
    assert d.active
    draws = np.array([d.sample() for _ in range(N_DRAWS)])
    _mean_var_within(draws, mean, var)


def test_disturbance_none_is_zero_but_consumes_the_generator():
    rng = np.random.default_rng(8)
    d = Disturbance(DisturbanceConfig(model="none"), rng)
    assert not d.active
    np.testing.assert_array_equal(d.sample(), (0.0, 0.0))
    reference = np.random.default_rng(8)
    reference.standard_normal(2)
    assert rng.standard_normal() == reference.standard_normal()


def test_custom_disturbance_moments():
    d = Disturbance(
        DisturbanceConfig(model="custom", mean=(-0.2, 0.05), variance=(0.01, 0.04)),
        np.random.default_rng(9),
    )
    draws = np.array([d.sample() for _ in range(N_DRAWS)])
    assert abs(draws[:, 0].mean() + 0.2) < 5 * math.sqrt(0.01 / N_DRAWS)
    assert abs(draws[:, 1].mean() - 0.05) < 5 * math.sqrt(0.04 / N_DRAWS)
    assert abs(draws[:, 0].var(ddof=1) - 0.01) < 5 * 0.01 * math.sqrt(2 / (N_DRAWS - 1))
    assert abs(draws[:, 1].var(ddof=1) - 0.04) < 5 * 0.04 * math.sqrt(2 / (N_DRAWS - 1))


def test_d2_enters_the_applied_velocity():
    plant = _plant("d2", seed=21)
    plant.reset(np.zeros(3))
    vel = []
    for _ in range(N_DRAWS):
        st = plant.step(np.zeros(2))
        np.testing.assert_array_equal(st.velocity, st.info["disturbance"])
        vel.append(st.velocity)
    _mean_var_within(np.array(vel), 0.1, 0.03)


def test_state_disturbance_is_scaled_by_dt():
    plant = _plant("custom", seed=3, dt=0.5, mean=(0.2, -0.4), variance=(0.0, 0.0), enters="state")
    plant.reset(np.array([1.0, 1.0, 0.0]))
    st = plant.step(np.array([0.2, 0.0]))
    np.testing.assert_allclose(st.pose, (1.0 + 0.1 + 0.1, 1.0 - 0.2, 0.0), atol=1e-12)
    np.testing.assert_array_equal(st.velocity, (0.2, 0.0))


def test_brake_gives_zero_velocity():
    plant = _plant("d2", seed=4)
    plant.reset(np.array([1.0, -2.0, 0.7]))
    for _ in range(20):
        st = plant.step(np.array([0.5, 1.0]), brake=True)
        np.testing.assert_array_equal(st.velocity, (0.0, 0.0))
        np.testing.assert_allclose(st.pose, (1.0, -2.0, 0.7), rtol=0, atol=1e-12)
    assert st.t == pytest.approx(2.0, abs=1e-12)


def _trajectory(seed: int) -> np.ndarray:
    plant = _plant("d2", seed=seed)
    plant.reset(np.array([0.0, 0.0, 0.1]))
    out = []
    for k in range(200):
        out.append(plant.step(np.array([0.5, math.sin(0.05 * k)]), brake=k % 50 == 49).pose)
    return np.array(out)


def test_same_seed_same_trajectory():
    a, b = _trajectory(17), _trajectory(17)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - _trajectory(18))) > 1e-3  # and the seed does matter


# --------------------------------------------------------------------------- collisions

WORLD_WITH_POST = WorldConfig(
    bounds=(-5.0, 5.0, -5.0, 5.0),
    obstacles=(ObstacleConfig(shape="circle", center=(2.0, 0.0), radius=0.5),),
)


@pytest.mark.parametrize(
    ("pose", "collided"),
    [
        ((1.2, 0.0, 0.0), False),  # 0.30 m from the surface, radius 0.25
        ((1.3, 0.0, 0.0), True),  # 0.20 m: the footprint overlaps
        ((2.0, 0.6, 0.0), True),  # the centre over the post
        ((0.0, 4.8, 0.0), True),  # 0.2 m from the north wall
        ((0.0, 4.7, 0.0), False),
    ],
)
def test_collision_flag_on_reset(pose, collided):
    plant = _plant(world=WORLD_WITH_POST)
    assert plant.reset(np.array(pose)).collided is collided


def test_collision_flag_when_driving_into_an_obstacle():
    plant = _plant(world=WORLD_WITH_POST, dt=0.2)
    assert not plant.reset(np.array([1.1, 0.0, 0.0])).collided
    assert not plant.step(np.array([0.25, 0.0])).collided  # x = 1.15: 0.35 m
    st = plant.step(np.array([0.75, 0.0]))  # x = 1.30: 0.20 m
    assert st.pose[0] == pytest.approx(1.3, abs=1e-12)
    assert st.collided


def test_collision_with_a_moving_obstacle_uses_the_plant_time():
    world = WorldConfig(
        bounds=(-5.0, 5.0, -5.0, 5.0),
        obstacles=(
            ObstacleConfig(
                radius=0.5,
                path=PathConfig(waypoints=((3.0, 0.0), (0.0, 0.0)), speed=1.0, mode="stop"),
            ),
        ),
    )
    plant = _plant(world=world, dt=0.1)
    assert not plant.reset(np.array([0.0, 0.0, 0.0])).collided
    flags = [plant.step(np.zeros(2), brake=True).collided for _ in range(40)]
    # the surface comes within 0.25 m when the centre passes x = 0.75, at t = 2.25 s
    assert flags.index(True) == 22  # the step ending at t = 2.3 s
    assert all(flags[22:])
