"""Nearest frontier (Yamauchi 1997): go to the reachable frontier with the
shortest path from the robot.

"Nearest" is the Dijkstra path over known free cells (8-connected, sqrt(2)
diagonals, weighted by the wall-comfort cost of :mod:`.base`) to the
frontier's nearest reachable cell; the robot then drives to the reachable
cell nearest the frontier's centroid (Yamauchi's target). Unlike Yamauchi it
does not commit until arrival: it re-ranks at every replan, as all the
planners here do, and there is no 360 deg sweep on arrival (the LiDAR already
sees all around).
"""

from __future__ import annotations

from dataclasses import dataclass

from curiosity_mapper.actors.planners.base import FrontierPlanner, PlannerConfig


@dataclass
class NearestConfig(PlannerConfig):
    pass


class Nearest(FrontierPlanner):
    """The frontier with the shortest path, whatever its size."""

    Config = NearestConfig

    def costs(self, frontiers, view, pose):
        return [f.distance for f in frontiers]
