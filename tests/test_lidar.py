"""mjnav.sensing.lidar: exact ranges to box walls and a cylinder, multiRay equals mj_ray beam by
beam, the robot never sees itself, noise, dropout, no-return flag, fov, max range, rate."""

import numpy as np
import pytest

from mjnav.build import build_plant
from mjnav.config import config_from_dict
from mjnav.disturbance import Disturbance
from mjnav.sensing.lidar import Beacon, Lidar, beam_angles
from mjnav.sim import mujoco

BOUNDS = (-1.0, 4.0, -2.0, 2.0)
CIRCLE = (2.0, -0.5, 0.3)  # cx, cy, r [m]
POSE = np.array([0.3, 0.2, 0.4])


def setup(lidar=None, obstacles=True, pose=POSE):
    raw = {
        "world": {
            "bounds": list(BOUNDS),
            "start": [0.0, 0.0, 0.0],
            "target": {"position": [3.0, 1.5]},
            "obstacles": [{"shape": "circle", "center": list(CIRCLE[:2]), "radius": CIRCLE[2]}]
            if obstacles
            else [],
        },
        "sensing": {"lidar": {"noise": 0.0, "dropout": 0.0, **(lidar or {})}},
    }
    cfg = config_from_dict(raw)
    plant = build_plant(cfg, Disturbance(cfg.disturbance, np.random.default_rng(0)))
    plant.reset(np.asarray(pose, float))
    lid = Lidar(plant.model, plant.data, cfg.sensing.lidar, np.random.default_rng(1))
    return plant, lid, cfg


def analytic_ranges(p, angles, circle=CIRCLE, bounds=BOUNDS):
    """Distance along each unit direction to the arena's inner wall faces and the circle."""
    xmin, xmax, ymin, ymax = bounds
    out = []
    for a in angles:
        u = np.array([np.cos(a), np.sin(a)])
        ts = []
        for i, (lo, hi) in enumerate(((xmin, xmax), (ymin, ymax))):
            if u[i] > 0:
                ts.append((hi - p[i]) / u[i])
            elif u[i] < 0:
                ts.append((lo - p[i]) / u[i])
        best = min(ts)
        if circle is not None:
            c, r = np.array(circle[:2]), circle[2]
            w = p - c
            b, cc = w @ u, w @ w - r * r
            disc = b * b - cc
            if disc >= 0 and -b - np.sqrt(disc) > 0:
                best = min(best, -b - np.sqrt(disc))
        out.append(best)
    return np.array(out)


def test_ranges_to_box_walls_and_cylinder_match_analytic_within_1e6():
    plant, lid, _ = setup()
    scan = lid.scan(0.0)
    p = plant.data.site_xpos[lid.site][:2]
    expected = analytic_ranges(p, POSE[2] + scan.angles)
    assert scan.valid.all()
    assert np.max(np.abs(scan.ranges - expected)) < 1e-6
    # some beams really hit the cylinder (not only the walls)
    _, geoms = lid.cast()
    assert np.sum(geoms == plant.model.geom("obstacle_0").id) >= 10
    wall = plant.model.geom("wall_xmax").id
    assert np.sum(geoms == wall) >= 10


def test_each_beam_of_multiray_equals_a_single_mj_ray():
    plant, lid, _ = setup()
    dist, geoms = lid.cast()
    m, d = plant.model, plant.data
    pnt = d.site_xpos[lid.site].copy()
    gid = np.zeros(1, dtype=np.int32)
    for i, vec in enumerate(lid.directions()):
        one = mujoco.mj_ray(m, d, pnt, vec.copy(), lid.mask, 1, -1, gid)
        assert one == pytest.approx(dist[i], abs=1e-12)
        assert gid[0] == geoms[i]


def test_robot_never_sees_itself_even_with_its_groups_unmasked_elsewhere():
    plant, lid, _ = setup(obstacles=False)
    _, geoms = lid.cast()
    robot_body = plant.model.body("robot/base").id
    hit_bodies = {int(plant.model.geom_bodyid[g]) for g in geoms if g >= 0}
    root = {int(plant.model.body_rootid[b]) for b in hit_bodies}
    assert robot_body not in root
    assert np.all(plant.model.geom_group[geoms] == 0)
    assert list(lid.mask) == [1, 0, 0, 0, 0, 0]  # floor (1), robot visual (2), collision (3) out
    # a ray from inside the robot's footprint along -x would hit the chassis if unmasked
    pnt = plant.data.xpos[robot_body] + np.array([0.0, 0.0, 0.05])
    gid = np.zeros(1, dtype=np.int32)
    all_groups = np.ones(6, dtype=np.uint8)
    mujoco.mj_ray(plant.model, plant.data, pnt, np.array([-1.0, 0, 0]), all_groups, 1, -1, gid)
    assert int(plant.model.body_rootid[plant.model.geom_bodyid[gid[0]]]) == robot_body
    masked = mujoco.mj_ray(
        plant.model, plant.data, pnt, np.array([-1.0, 0, 0]), lid.mask, 1, -1, gid
    )
    assert masked == pytest.approx(pnt[0] - BOUNDS[0], abs=1e-9)  # the wall behind


def test_max_range_gives_no_return_flag_and_reads_max_range():
    plant, lid, _ = setup(lidar={"max_range": 1.5})
    scan = lid.scan(0.0)
    p = plant.data.site_xpos[lid.site][:2]
    exact = analytic_ranges(p, POSE[2] + scan.angles)
    assert np.array_equal(scan.valid, exact < 1.5)
    assert np.all(scan.ranges[~scan.valid] == 1.5)
    assert 0 < scan.valid.sum() < len(exact)


def test_noise_dropout_fov_beams_and_rate():
    plant, lid, _ = setup(lidar={"noise": 0.02, "dropout": 0.1, "beams": 2000})
    p = plant.data.site_xpos[lid.site][:2]
    scan = lid.scan(0.0)
    exact = analytic_ranges(p, POSE[2] + scan.angles)
    err = (scan.ranges - exact)[scan.valid]
    assert abs(err.std() - 0.02) < 0.002 and abs(err.mean()) < 0.002
    assert abs((~scan.valid).mean() - 0.1) < 0.02
    # rate 10 Hz: the same scan until 0.1 s later
    assert lid.scan(0.05) is scan
    assert lid.scan(0.1) is not scan
    a = beam_angles(
        config_from_dict({"sensing": {"lidar": {"beams": 5, "fov": 1.0}}}).sensing.lidar
    )
    assert np.allclose(a, [-0.5, -0.25, 0.0, 0.25, 0.5])
    full = beam_angles(config_from_dict({}).sensing.lidar)
    assert len(full) == 360 and full[1] - full[0] == pytest.approx(np.pi / 180)


def test_scan_points_land_on_the_surfaces_and_beacon_is_unbiased():
    plant, lid, _ = setup()
    scan = lid.scan(0.0)
    pts = scan.points(POSE)
    xmin, xmax, ymin, ymax = BOUNDS
    cx, cy, r = CIRCLE
    wall = np.minimum.reduce(
        [pts[:, 0] - xmin, xmax - pts[:, 0], pts[:, 1] - ymin, ymax - pts[:, 1]]
    )
    d = np.minimum(np.abs(wall), np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r))
    assert d.max() < 1e-6
    beacon = Beacon(plant.model, plant.data, (0.0, 0.0), np.random.default_rng(0))
    rng_m, bearing = beacon.measure()
    tx, ty = 3.0, 1.5
    assert rng_m == pytest.approx(np.hypot(tx - POSE[0], ty - POSE[1]), abs=1e-6)
    assert bearing == pytest.approx(np.arctan2(ty - POSE[1], tx - POSE[0]) - POSE[2], abs=1e-6)
