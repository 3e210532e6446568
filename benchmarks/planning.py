"""Global planning time on the default workstation layout, measured on demand (not a test).

Builds the costmap (walls, columns, fixtures and the cars at p_b = 0, inflated for the robot)
and plans from Start to Goal-A with A* and with OMPL's RRT-Connect (plus simplification).
Prints a table and one JSON object.

    .venv/bin/python benchmarks/planning.py [--repeats N]
"""

from __future__ import annotations

from timing import median_s, parse_repeats, report

from hrc.layout import default_layout_path, load_layout
from navstack.planning.astar import AStarConfig, AStarPlanner, plan_cells
from navstack.planning.costmap import Costmap, CostmapConfig
from navstack.planning.ompl_planner import OmplConfig, OmplPlanner


def main() -> None:
    repeats = parse_repeats(__doc__.splitlines()[0], 20)
    layout = load_layout(default_layout_path())
    config = CostmapConfig(resolution_m=0.05)

    def build() -> Costmap:
        costmap = Costmap.covering((-4.0, -5.5), (4.0, 5.5), config)
        costmap.mark_segments(layout.obstacle_segments_w(0.0))
        costmap.inflate()
        return costmap

    costmap = build()
    start, goal = layout.start_w.position, layout.goal_a_w(0.0).position
    planner = AStarPlanner(AStarConfig())
    ompl = OmplPlanner(OmplConfig())
    plan = plan_cells(costmap, costmap.cell_of(start), costmap.cell_of(goal), AStarConfig())
    report({
        "cells": costmap.shape[0] * costmap.shape[1],
        "costmap_build_ms": 1000 * median_s(build, repeats),
        "astar_plan_ms": 1000 * median_s(lambda: planner.plan(costmap, start, goal), repeats),
        "astar_expansions": plan.expansions,
        "path_cost_m": plan.cost_m,
        "ompl_rrtconnect_plan_ms": 1000 * median_s(lambda: ompl.plan(costmap, start, goal),
                                                   repeats),
    })


if __name__ == "__main__":
    main()
