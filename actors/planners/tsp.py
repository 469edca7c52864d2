"""A frontier tour (the idea behind TARE's global planner and Kulich et al.'s
TSP distance utility): nodes = the robot + one goal per frontier cluster,
costs = all-pairs Dijkstra path metres (:mod:`.base`), an *open* path from the
robot (returning to it is free) solved by OR-Tools' routing solver; the robot
drives to the tour's first node, and the tour is solved again at every replan.

The solver runs its first-solution heuristic (cheapest arc) and then its
default local search to a local optimum: deterministic, no time limit; only
the ``max_nodes`` frontiers nearest by path enter the tour (the others are
left for later tours), which bounds the Dijkstra searches and the solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from curiosity_mapper.actors.planners.base import FrontierPlanner, PlannerConfig
from curiosity_mapper.common.config import param
from curiosity_mapper.common.planning import cost_to_go

COST_UNIT = 0.01  # the solver's integer costs are centimetres


@dataclass
class TspConfig(PlannerConfig):
    max_nodes: int = param(12, "only the n frontiers nearest by path enter the tour")


def open_tour(metres: np.ndarray) -> list[int]:
    """The order of nodes 1..n-1 on a short open path from node 0, costs
    ``metres[i, j]`` from i to j (OR-Tools routing; coming back to 0 is free)."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(metres)
    if n <= 2:
        return list(range(1, n))
    units = np.rint(np.asarray(metres) / COST_UNIT).astype(np.int64)
    units[:, 0] = 0  # open: the path ends wherever it ends
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)

    def arc(i: int, j: int) -> int:
        return int(units[manager.IndexToNode(i), manager.IndexToNode(j)])

    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitCallback(arc))
    search = pywrapcp.DefaultRoutingSearchParameters()
    search.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    solution = routing.SolveWithParameters(search)
    order, index = [], routing.Start(0)
    while True:
        index = solution.Value(routing.NextVar(index))
        if routing.IsEnd(index):
            return order
        order.append(manager.IndexToNode(index))


class Tsp(FrontierPlanner):
    """The first frontier on an open tour over the nearest ``max_nodes``."""

    Config = TspConfig

    def costs(self, frontiers, view, pose):
        res = view.resolution
        nearest = sorted(range(len(frontiers)), key=lambda i: frontiers[i].distance)
        nodes = nearest[: self.cfg.max_nodes]
        goals = [frontiers[i].goal for i in nodes]
        n = len(nodes) + 1
        metres = np.zeros((n, n))
        metres[0, 1:] = [view.dist[g] * res for g in goals]
        for a, goal in enumerate(goals, 1):
            field = cost_to_go(view.cost, *goal)
            metres[a, 1:] = [field[g] * res for g in goals]
        metres[~np.isfinite(metres)] = 1e6  # cannot happen on one component; kept finite
        out = [np.inf] * len(frontiers)
        for rank, node in enumerate(open_tour(metres)):
            out[nodes[node - 1]] = float(rank)
        return out
