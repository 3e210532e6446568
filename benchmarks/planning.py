"""Planning times on the default workstation, as the factory run uses them (not a test).

The navigator's costmap: walls, columns and fixtures (static layer) plus the cars at p_b = 0,
inflated exactly by the padded footprint at the robot's heading. Measures the global costmap
build, A* and OMPL's RRT-Connect (with simplification) from Start to Goal-A, the rolling local
window build, and one Elastic Band update on that plan. Prints a table and one JSON object.

    .venv/bin/python benchmarks/planning.py [--repeats N]
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from timing import median_s, parse_repeats, report

from hrc.experiments.factory import FactoryConfig, static_costmap
from hrc.layout import default_layout_path, load_layout
from navstack.planning.astar import AStarConfig, plan_cells
from navstack.planning.navigator import Navigator, Obstacles
from navstack.robot import ROB_AT_WORK_3


def main() -> None:
    repeats = parse_repeats(__doc__.splitlines()[0], 20)
    layout = load_layout(default_layout_path())
    factory = FactoryConfig()
    static = static_costmap(layout, factory)
    cars = [layout.car_corners_w(i, 0.0) for i in layout.cars_on_belt(0.0)]
    obstacles = Obstacles(np.array(cars), layout.obstacle_segments_w(0.0)[:, 0])
    start, goal = layout.start_w.position, layout.goal_a_w(0.0).position
    u = layout.belt.velocity_w(0.0)

    def navigator(planner: str) -> Navigator:
        config = replace(factory.navigator, planner=replace(factory.navigator.planner,
                                                            global_planner=planner))
        return Navigator(static, ROB_AT_WORK_3.footprint_r, config, layout.start_w.theta)

    astar, ompl = navigator("astar"), navigator("ompl")
    astar.plan(start, goal, u, obstacles, layout.start_w.theta)
    costmap = astar.global_map
    assert costmap is not None
    plan = plan_cells(costmap, costmap.cell_of(start),
                      costmap.cell_of(astar.aim_point(start, goal, u)), AStarConfig())
    band_ms = 1000 * median_s(lambda: astar.step(start, goal, u, None), repeats * 10)
    report({
        "global_cells": costmap.shape[0] * costmap.shape[1],
        "global_costmap_build_ms": 1000 * median_s(lambda: astar.build_global(obstacles, start),
                                                   repeats),
        "local_window_build_ms": 1000 * median_s(lambda: astar.build_local(obstacles, start),
                                                 repeats),
        "astar_plan_ms": 1000 * median_s(lambda: astar.plan(start, goal, u, obstacles,
                                                            layout.start_w.theta), repeats),
        "astar_expansions": plan.expansions,
        "ompl_rrtconnect_plan_ms": 1000 * median_s(lambda: ompl.plan(
            start, goal, u, obstacles, layout.start_w.theta), repeats),
        "elastic_band_update_ms": band_ms,
        "elastic_band_bubbles": len(astar.band.bubbles_m),
    })


if __name__ == "__main__":
    main()
