"""Shared by the benchmark scripts: median wall time and the table + JSON report."""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from collections.abc import Callable

import numpy as np


def median_s(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time (s) of ``repeats`` calls of ``fn``."""
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def machine_reference_ms(repeats: int = 5) -> float:
    """Median time (ms) of a fixed workload like the simulation's: plain-float arithmetic in
    Python loops and operations on small numpy arrays. Benchmarks report it beside their
    figures, so that runs on machines of different speed can be compared."""
    def workload() -> float:
        total = 0.0
        for i in range(100_000):
            x = i * 1e-5
            total += math.sqrt(x * x + 1.0) - x
        small = np.ones(4)
        for _ in range(5_000):
            small = np.sqrt(small * small + 1e-3)
        return total + float(small.sum())

    return 1000.0 * median_s(workload, repeats)


def parse_repeats(description: str, default: int) -> int:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--repeats", type=int, default=default,
                        help=f"samples per micro-benchmark (default {default})")
    return parser.parse_args().repeats


def report(result: dict[str, float]) -> None:
    """Print a table, then exactly one JSON object on its own line."""
    width = max(map(len, result))
    for key, value in result.items():
        print(f"{key:<{width}}  {value:.4g}")
    print(json.dumps(result))
