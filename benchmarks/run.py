"""Performance of the moving-floor simulation, measured on demand (not a test).

Prints a table and one JSON object: median wall time of one world step (with its tyre
substeps), of one controller cycle, and the real-time factor (simulated s per wall s, one
core) of a full crossing run.

    .venv/bin/python benchmarks/run.py [--repeats N]
"""

from __future__ import annotations

import time

import numpy as np
from timing import median_s, parse_repeats, report

from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.crossing import CrossingSpec, run_crossing
from hrc.world.physics import MovingFloorWorld
from navstack.controller import SwerveController
from navstack.geometry import Pose2D, Twist2D
from navstack.surface import Belt, SpeedSchedule, Surface


def main() -> None:
    repeats = parse_repeats(__doc__.splitlines()[0], 2000)
    config = SimulationConfig()
    surface = Surface((Belt(Pose2D(), 2.0, SpeedSchedule.constant(0.1)),))
    world = MovingFloorWorld(config.world, config.geometry, surface, Pose2D(0.0, 0.0, 0.3),
                             np.random.default_rng(0))
    controller = SwerveController(config.geometry, config.controller, surface)
    wheels = world.measure_wheels()
    controller.reset(wheels)
    commands = np.full(4, 0.1), np.full(4, 1.0)
    step_s = median_s(lambda: world.step(*commands), repeats)
    control_s = median_s(lambda: controller.command(0.0, world.pose_w, Twist2D(0.3, 0.0, 0.0),
                                                     wheels, 0.01), repeats)
    start = time.perf_counter()
    run = run_crossing(CrossingSpec())
    crossing_wall_s = time.perf_counter() - start
    result = {
        "world_step_ms": 1000 * step_s,
        "world_substeps": config.world.substeps,
        "controller_cycle_ms": 1000 * control_s,
        "crossing_sim_s": run["metrics"]["duration_s"],
        "crossing_wall_s": crossing_wall_s,
        "crossing_real_time_factor": run["metrics"]["duration_s"] / crossing_wall_s,
    }
    report(result)


if __name__ == "__main__":
    main()
