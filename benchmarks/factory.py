"""Real-time factor of a factory cycle, measured on demand (not a test).

Runs the factory evaluation for ``--iterations`` cars (default 1: one cycle, Start -> Goal-A
-> task -> Start, with the worker and the robot's full sensing, EKF and navigation) in this
process, on one core, and reports simulated seconds per wall second, overall and per phase of
the cycle. Target (issue 5): RTF >= 50. Prints a table and one JSON object.

    .venv/bin/python benchmarks/factory.py [--iterations N] [--goal-b-every K]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from timing import report

from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.factory import FactoryConfig, FactoryRun, FactorySpec
from navstack.executive import PHASES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=1, help="cars to serve (default 1)")
    parser.add_argument("--goal-b-every", type=int, default=0,
                        help="every K-th iteration also goes to Goal-B (default 0: never)")
    args = parser.parse_args()
    run = FactoryRun(FactorySpec(iterations=args.iterations, goal_b_every=args.goal_b_every),
                     SimulationConfig(), FactoryConfig())
    started = time.perf_counter()
    run.run()
    total_wall = time.perf_counter() - started
    log = run.log
    t, phase = np.asarray(log.t_s), np.asarray(log.phase)
    per_cycle = np.diff(np.asarray(log.wall_s), append=time.perf_counter())
    result = {"simulated_s": float(t[-1]), "wall_s": total_wall,
              "real_time_factor": float(t[-1]) / total_wall}
    period = float(np.median(np.diff(t)))
    for k, name in enumerate(PHASES):
        mine = phase == k
        if mine.sum() * period >= 1.0:          # phases with at least 1 s of samples
            result[f"rtf_{name}"] = mine.sum() * period / per_cycle[mine].sum()
    report(result)


if __name__ == "__main__":
    main()
