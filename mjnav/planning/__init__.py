"""Planners: A* (baseline), RFNN moving horizon (M2), OPTI (M6). One verb: ``plan``."""

from mjnav.planning.astar import AStarPlanner, astar_grid
from mjnav.planning.base import Planner, time_path

__all__ = ["AStarPlanner", "Planner", "astar_grid", "time_path"]
