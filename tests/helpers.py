"""Shared test data (imported by the tests: pytest puts this folder on sys.path)."""

# a small world the whole loop crosses in a few seconds: one circle near the straight line
TINY = """
[scenario]
name = "tiny"
time_limit = 20.0
[world]
bounds = [-1.0, 4.0, -1.0, 2.0]
start = [0.0, 0.0, 0.0]
target = { position = [3.0, 0.5] }
[[world.obstacles]]
shape = "circle"
center = [1.5, 0.1]
radius = 0.3
"""


def with_crossing_circle(cfg):
    """``cfg`` with a circle (radius 0.3 m) crossing the clutter of `barn_like_field` at 0.3
    m/s, from (-5, 8) to (1, 8): the moving obstacle of the RFNN kernel tests."""
    import dataclasses

    from mjnav.config import ObstacleConfig, PathConfig

    crossing = ObstacleConfig(
        shape="circle",
        radius=0.3,
        path=PathConfig(waypoints=((-5.0, 8.0), (1.0, 8.0)), speed=0.3),
    )
    world = dataclasses.replace(cfg.world, obstacles=(*cfg.world.obstacles, crossing))
    return dataclasses.replace(cfg, world=world)
