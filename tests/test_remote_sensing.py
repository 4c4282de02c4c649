"""Sensors over the serial link (mjnav/sensing/remote.py): scans in millimetres, the map goal."""

from __future__ import annotations

import numpy as np
import pytest

from mjnav.config import LidarConfig, load_config
from mjnav.link import protocol as p
from mjnav.sensing.lidar import Scan, beam_angles
from mjnav.sensing.remote import LinkLidar, MapGoal, message_from_scan, scan_from_message
from mjnav.world import World


def _scan(cfg: LidarConfig, rng: np.random.Generator) -> Scan:
    angles = beam_angles(cfg)
    ranges = rng.uniform(cfg.min_range, cfg.max_range, angles.size)
    valid = rng.random(angles.size) > 0.2
    return Scan(0.3, angles, np.where(valid, ranges, cfg.max_range), valid, cfg.max_range)


@pytest.mark.parametrize("fov", [2 * np.pi, 3.0])
def test_scan_survives_the_wire_to_a_millimetre(fov):
    cfg = LidarConfig(beams=360, fov=fov)
    scan = _scan(cfg, np.random.default_rng(3))
    wire = p.encode(message_from_scan(scan, 17, 12.5))
    msg = p.decode_frame(wire[:-1])
    enc = np.array([1.5, -2.0])
    back = scan_from_message(msg, 4.2, cfg, (0.05, 0.0), enc)
    np.testing.assert_array_equal(back.valid, scan.valid)  # no return stays no return
    assert np.max(np.abs(back.ranges - scan.ranges)[scan.valid]) <= 0.0005 + 1e-12
    np.testing.assert_allclose(back.angles, scan.angles, atol=2e-6)  # float32 angle_min, inc
    assert np.all(back.ranges[~back.valid] == cfg.max_range)
    assert (back.t, back.offset, msg.seq, msg.t_vehicle) == (4.2, (0.05, 0.0), 17, 12.5)
    np.testing.assert_array_equal(back.wheel_angle, enc)


def test_link_lidar_holds_the_latest_scan_and_is_empty_before_the_first():
    cfg = LidarConfig(beams=8)
    latest: list = [None]
    lidar = LinkLidar(cfg, lambda: latest[0], (0.0, 0.0))
    none = lidar.scan(0.1)
    assert none.t == -np.inf and not none.valid.any() and none.ranges.size == 8
    msg = p.Scan(5, 1.0, -np.pi, np.pi / 4, (1000, 0, 2500, 1, 65535, 10000, 9999, 50))
    latest[0] = (0.4, msg, np.zeros(2))
    a = lidar.scan(0.5)
    assert a.t == 0.4 and lidar.scan(0.6) is a and lidar.received == 1
    # 0 is no return, 1 mm is below min_range 0.05 m, 10 m and 65.5 m are not below max_range
    np.testing.assert_array_equal(a.valid, [True, False, True, False, False, False, True, True])
    np.testing.assert_allclose(a.ranges[a.valid], [1.0, 2.5, 9.999, 0.05])


def test_map_goal_is_range_and_bearing_from_the_estimate():
    cfg = load_config("paper-static")
    world = World(cfg.world)
    goal = MapGoal(world)
    target = np.asarray(world.target_position(0.0))
    pose = np.array([1.0, 2.0, np.pi / 2])
    xy, dg, thg = goal.locate(pose, 0.0)
    np.testing.assert_allclose(xy, target)
    rel = target - pose[:2]
    assert dg == pytest.approx(np.hypot(*rel))
    # bearing relative to the heading, wrapped to (-pi, pi]
    expected = np.arctan2(rel[1], rel[0]) - np.pi / 2
    assert thg == pytest.approx((expected + np.pi) % (2 * np.pi) - np.pi)
    heading = pose[2] + thg
    np.testing.assert_allclose(pose[:2] + dg * np.array([np.cos(heading), np.sin(heading)]), target)


def test_no_scans_stop_the_run_after_the_scan_timeout():
    """A LIDAR that stops sending (dead sensor, scans lost on the link) is a LocalizationLost
    after sensing.localization.scan_timeout, not a robot driving on odometry alone."""
    from mjnav.errors import LocalizationLost
    from mjnav.sensing.base import Sensors
    from mjnav.sensing.lidar_sensing import LidarSensing
    from mjnav.types import PlantState

    cfg = load_config("paper-indoor", ['plant.kind="serial"', 'sensing.kind="lidar"'])
    world = World(cfg.world)
    lidar = LinkLidar(cfg.sensing.lidar, lambda: None, (0.0, 0.0))
    sensors = Sensors(lidar, MapGoal(world), wheel_radius=0.05, half_track=0.2)
    sensing = LidarSensing(
        cfg.sensing, world, sensors, np.random.default_rng(0),
        robot_radius=cfg.robot.radius, start=cfg.world.start,
    )  # fmt: skip
    enc = np.zeros(2)
    for k in range(11):  # 0 .. 1.0 s: within the timeout
        sensing.sense(PlantState(0.1 * k, np.full(3, np.nan), np.zeros(2), wheel_angle=enc))
    with pytest.raises(LocalizationLost, match=r"^no new LIDAR scan for 1\.10 s \(sensing\.loc"):
        sensing.sense(PlantState(1.1, np.full(3, np.nan), np.zeros(2), wheel_angle=enc))
