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
