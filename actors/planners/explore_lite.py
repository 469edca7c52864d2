"""explore_lite's rule (J. Hörner, m-explore): cost = potential_scale x
distance - gain_scale x frontier size, lowest wins.

Where it differs from explore_lite as coded: the distance is the Dijkstra path
metres from the robot to the frontier's nearest reachable cell (weighted by
the wall-comfort cost, :mod:`.base`), where explore_lite itself uses the
straight-line distance to the frontier's closest cell; both terms are in
metres once (explore_lite multiplies its metres by the resolution again); the
goal is the reachable cell nearest the centroid, with no (n-1)/n shrink.
Like explore_lite, and unlike the other planners here, it measures progress
to a goal in a straight line (``progress = "straight"``).
This is the project's original ``frontier`` baseline (``frontier`` stays an
alias), kept bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

from curiosity_mapper.actors.planners.base import FrontierPlanner, PlannerConfig
from curiosity_mapper.common.config import param


@dataclass
class ExploreLiteConfig(PlannerConfig):
    potential_scale: float = param(3.0, "cost per metre of path to the frontier")
    gain_scale: float = param(1.0, "gain per metre of frontier")
    progress: str = param(
        "straight",
        "closer to the goal: in a straight line (explore_lite) or along the planned path",
        choices=["straight", "path"],
    )


class ExploreLite(FrontierPlanner):
    """Cheapest frontier by 3 x path metres - 1 x frontier metres (the defaults)."""

    Config = ExploreLiteConfig

    def costs(self, frontiers, view, pose):
        c, res = self.cfg, view.resolution
        return [c.potential_scale * f.distance - c.gain_scale * f.size * res for f in frontiers]
