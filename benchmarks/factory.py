"""Real-time factor of a factory cycle, measured on demand (not a test).

Runs the factory evaluation for ``--iterations`` cars (default 1: one cycle, Start -> Goal-A
-> task -> Start, with the worker and the robot's full sensing, EKF and navigation) in this
process, on one core, and reports simulated seconds per wall second (and per CPU second of
this process, which other jobs on the machine disturb less), overall and per phase of the
cycle, for each fidelity profile: ``full`` (data/robots/rob_at_work_3.toml, the built-in
configuration) and ``batch`` (data/robots/rob_at_work_3_batch.toml). Target (issue 5):
RTF >= 50. The numba kernels are compiled (or loaded from their cache) by a warm-up run of
the batch profile first, whose wall time is reported as ``warmup_s`` and left out of the
factors: a study pays it once per process. ``machine_reference_ms`` times a fixed workload,
so that figures from different machines can be compared. One core means one: BLAS and OpenCV
are held to one thread (their pools would otherwise add a second core's work to the wall
time's credit). Each profile is measured ``--repeats`` times back to back; every figure is
the median over the repeats, and ``*_real_time_factor_min`` / ``_max`` give their spread.
Prints a table and one JSON object.

    .venv/bin/python benchmarks/factory.py [--profile full|batch|both] [--iterations N]
                                           [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

os.environ.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")   # before numpy loads BLAS

import cv2
import numpy as np
from timing import machine_reference_ms, report

from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.factory import FactoryConfig, FactoryRun, FactorySpec
from navstack.config import load_toml
from navstack.executive import PHASES

PROFILES = {"full": None,
            "batch": Path(__file__).parents[1] / "data" / "robots" / "rob_at_work_3_batch.toml"}


def factory_run(profile: str, iterations: int, goal_b_every: int) -> FactoryRun:
    path = PROFILES[profile]
    config = SimulationConfig() if path is None else load_toml(SimulationConfig, path)
    return FactoryRun(FactorySpec(iterations=iterations, goal_b_every=goal_b_every),
                      config, FactoryConfig())


def warm_up() -> dict[str, float]:
    """One batch cycle, untimed in the factors: compiles or loads the numba kernels."""
    started = time.perf_counter()
    factory_run("batch", 1, 1).run()
    return {"warmup_s": time.perf_counter() - started}


def measure(profile: str, iterations: int, goal_b_every: int) -> dict[str, float]:
    run = factory_run(profile, iterations, goal_b_every)
    started, started_cpu = time.perf_counter(), time.process_time()
    run.run()
    wall, cpu = time.perf_counter() - started, time.process_time() - started_cpu
    t, phase = np.asarray(run.log.t_s), np.asarray(run.log.phase)
    simulated = float(t[-1])
    result = {f"{profile}_simulated_s": simulated, f"{profile}_wall_s": wall,
              f"{profile}_real_time_factor": simulated / wall,
              f"{profile}_real_time_factor_cpu": simulated / cpu}
    per_cycle = np.diff(np.asarray(run.log.wall_s), append=run.wall_elapsed_s())
    period = float(np.median(np.diff(t)))
    for k, name in enumerate(PHASES):
        mine = phase == k
        if mine.sum() * period >= 1.0:          # phases with at least 1 s of samples
            result[f"{profile}_rtf_{name}"] = mine.sum() * period / per_cycle[mine].sum()
    return result


def measure_repeated(profile: str, iterations: int, goal_b_every: int, repeats: int
                     ) -> dict[str, float]:
    """:func:`measure` ``repeats`` times: the median of each figure, and the factor's range."""
    runs = [measure(profile, iterations, goal_b_every) for _ in range(repeats)]
    result = {key: statistics.median(run[key] for run in runs) for key in runs[0]}
    factors = [run[f"{profile}_real_time_factor"] for run in runs]
    return result | {f"{profile}_real_time_factor_min": min(factors),
                     f"{profile}_real_time_factor_max": max(factors)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", choices=(*PROFILES, "both"), default="both",
                        help="fidelity profile(s) to measure, back to back (default both)")
    parser.add_argument("--iterations", type=int, default=1, help="cars to serve (default 1)")
    parser.add_argument("--goal-b-every", type=int, default=0,
                        help="every K-th iteration also goes to Goal-B (default 0: never)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="measurements of each profile; figures are their median (default 3)")
    args = parser.parse_args()
    if args.repeats < 1 or args.iterations < 1:
        parser.error("--repeats and --iterations: expected integers >= 1")
    cv2.setNumThreads(1)
    result = {"machine_reference_ms": machine_reference_ms()} | warm_up()
    for profile in PROFILES if args.profile == "both" else (args.profile,):
        result |= measure_repeated(profile, args.iterations, args.goal_b_every, args.repeats)
    report(result)


if __name__ == "__main__":
    main()
