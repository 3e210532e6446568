"""Shared, cached experiment runs: each run is simulated once per test session."""

from functools import cache

from hrc.experiments.crossing import CrossingSpec, run_crossing
from hrc.experiments.hold import HoldSpec, run_hold


@cache
def crossing(**kwargs) -> dict:
    return run_crossing(CrossingSpec(**kwargs))["metrics"]


@cache
def hold(**kwargs) -> dict:
    return run_hold(HoldSpec(**kwargs))["metrics"]
