"""The online map (mjnav/maps/online.py) against the known world, with an independent ray caster."""

from __future__ import annotations

import numpy as np
import pytest

from mjnav.maps import DistanceField
from mjnav.maps.field import grid_nodes
from mjnav.maps.online import LiveField, OnlineMap
from mjnav.world import Shape

BOUNDS = (0.0, 6.0, 0.0, 4.0)
SHAPES = (
    Shape("circle", 1.5, 1.0, radius=0.3),
    Shape("circle", 4.2, 2.9, radius=0.25),
    Shape("box", 3.0, 1.4, hx=0.4, hy=0.15, yaw=0.5),
    Shape("box", 1.2, 3.0, hx=0.2, hy=0.3),
)


def _cast(x, y, angles, max_range):
    """Ranges by sphere tracing on the exact signed distance of the shapes and walls (the slow,
    obvious reference, all beams at once; independent of MuJoCo's raycasts)."""
    c, s = np.cos(angles), np.sin(angles)
    d = np.zeros(len(angles))
    done = np.zeros(len(angles), dtype=bool)
    for _ in range(400):
        px, py = x + d * c, y + d * s
        walls = np.minimum.reduce([px - BOUNDS[0], BOUNDS[1] - px, py - BOUNDS[2], BOUNDS[3] - py])
        step = np.minimum(walls, np.min([sh.signed_distance(px, py) for sh in SHAPES], axis=0))
        done |= (step < 1e-4) | (d >= max_range)
        if done.all():
            break
        d = np.where(done, d, d + step)
    return np.minimum(d, max_range)


def _truth(res):
    xs, ys = grid_nodes(BOUNDS, res)
    gx, gy = np.meshgrid(xs, ys)
    return np.min([sh.signed_distance(gx, gy) for sh in SHAPES], axis=0) <= 0


@pytest.mark.slow
def test_full_sweep_matches_the_known_map():
    res, max_range = 0.05, 8.0
    m = OnlineMap(BOUNDS, res)
    field = DistanceField.from_shapes(BOUNDS, SHAPES, res)
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    for x in np.linspace(0.35, 5.65, 12):  # a lawnmower sweep of the free space
        for y in np.linspace(0.35, 3.65, 8):
            if field.distance(x, y) < 0.3:
                continue
            ranges = _cast(x, y, angles, max_range)
            m.integrate(np.array([x, y]), angles, ranges, np.ones(360, bool), max_range)
    truth = _truth(res)
    # the arena's edge is a wall the scans hit, in the outermost cells; the known map has it
    # as the field's exact wall distance instead: those cells are left out of the count
    inner = np.zeros(truth.shape, dtype=bool)
    inner[1:-1, 1:-1] = True
    # the obstacles' interiors are never seen and stay unknown (free for the planners): they
    # count as disagreements here
    assert m.agreement(truth, inner) >= 0.95
    d = field.obstacle_distance(*np.meshgrid(*grid_nodes(BOUNDS, res)))
    assert m.agreement(truth, inner & (d > 0)) >= 0.99  # free space is seen free
    assert m.occupied[0].mean() > 0.9  # the wall along y = 0 is on the map
    # every obstacle's surface is on the map: an occupied cell next to each surface point
    for sh in SHAPES:
        ring = [(sh.cx + 2 * np.cos(a), sh.cy + 2 * np.sin(a)) for a in np.linspace(0, 6.28, 60)]
        for px, py in (sh.closest_point(x, y) for x, y in ring):
            i, j = int(py / res), int(px / res)
            assert m.occupied[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2].any(), (sh, px, py)
    # and the map's field keeps the robot off them: where the map says 0.5 m clear, the truth
    # is at least 0.5 m less one and a half cells
    xs, ys = np.meshgrid(*grid_nodes(BOUNDS, res))
    clear = m.field.distance(xs, ys) >= 0.5
    assert field.distance(xs[clear], ys[clear]).min() >= 0.5 - 1.5 * res


def test_beams_clear_what_they_cross_and_mark_what_they_hit():
    m = OnlineMap((0.0, 4.0, 0.0, 2.0), 0.1)
    angles = np.array([0.0, 0.0, np.pi / 2])
    ranges = np.array([2.0, 3.5, 10.0])
    valid = np.array([True, True, False])  # the third a dropout: no news
    changed = m.integrate(np.array([0.55, 1.05]), angles, ranges, valid, max_range=3.5)
    assert changed == 1  # one hit cell turned occupied; free cells stay below zero
    assert m.occupied[10, 25]  # the hit at x = 2.55 lies in column 25
    assert m.occupied.sum() == 1
    assert (m.logodds[10, 5:25] < 0).all()  # crossed: free
    assert (m.logodds[10, 26:] < 0).all()  # the beam at max range: free to there
    assert (m.logodds[11:, 5] == 0).all()  # the dropout marked nothing
    f = m.field
    assert m.rebuilds == 1 and f.distance(1.55, 1.05) == pytest.approx(0.95, abs=0.051)
    live = LiveField(m)
    m.integrate(np.array([0.55, 1.05]), np.array([0.0]), np.array([1.0]), np.ones(1, bool), 3.5)
    assert live.distance(1.25, 1.05) == pytest.approx(m.field.distance(1.25, 1.05))
    assert live.distance(1.25, 1.05) < 0.5  # the live field is the new map's
