"""Shared by the benchmark scripts: median wall time and the table + JSON report."""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable


def median_s(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time (s) of ``repeats`` calls of ``fn``."""
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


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
