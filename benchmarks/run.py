"""Performance of the moving-floor simulation, measured on demand (not a test).

Prints a table and one JSON object: median wall time of one world step (with its tyre
substeps), of one controller cycle, and the real-time factor (simulated s per wall s, one
core) of a full crossing run.

    .venv/bin/python benchmarks/run.py [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.crossing import CrossingSpec, run_crossing
from hrc.world.physics import MovingFloorWorld
from navstack.controller import SwerveController
from navstack.geometry import Pose2D, Twist2D
from navstack.surface import Belt, SpeedSchedule, Surface


def _median_s(fn, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000, help="samples per micro-benchmark")
    args = parser.parse_args()
    config = SimulationConfig()
    surface = Surface((Belt(Pose2D(), 2.0, SpeedSchedule.constant(0.1)),))
    world = MovingFloorWorld(config.world, config.geometry, surface, Pose2D(0.0, 0.0, 0.3),
                             np.random.default_rng(0))
    controller = SwerveController(config.geometry, config.controller, surface)
    wheels = world.measure_wheels()
    controller.reset(wheels)
    commands = np.full(4, 0.1), np.full(4, 1.0)
    step_s = _median_s(lambda: world.step(*commands), args.repeats)
    control_s = _median_s(lambda: controller.command(0.0, world.pose_w, Twist2D(0.3, 0.0, 0.0),
                                                     wheels, 0.01), args.repeats)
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
    width = max(map(len, result))
    for key, value in result.items():
        print(f"{key:<{width}}  {value:.4g}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
