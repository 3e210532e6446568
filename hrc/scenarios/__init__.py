"""Scenarios: the kinds of trial in the simulated workstation, by name (see :mod:`.base`)."""

from hrc.scenarios.base import (
    Scenario,
    control_cycle,
    make_scenario,
    run_episode,
    scenario_class,
    scenario_names,
)

__all__ = ["Scenario", "control_cycle", "make_scenario", "run_episode", "scenario_class",
           "scenario_names"]
