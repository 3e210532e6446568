"""Every registered scenario follows the seam and is reproducible from its seed (as
dm_control's suite checks every task)."""

import math

import pytest

from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.factory import FactoryConfig, FactorySpec
from hrc.experiments.shared_workspace import SharedWorkspaceConfig, TrialSpec
from hrc.scenarios import Scenario, make_scenario, run_episode, scenario_class, scenario_names
from navstack.config import load_toml

BATCH = load_toml(SimulationConfig, "data/robots/rob_at_work_3_batch.toml")

# a short episode of every scenario: (positional arguments of its constructor)
SHORT = {
    "factory": lambda seed: (FactorySpec(iterations=1, goal_b_every=0, seed=seed), BATCH,
                             FactoryConfig()),
    # a minute of the trial, her walks seen exactly
    "shared_workspace": lambda seed: (TrialSpec(seed=seed, person_tracking="truth"), BATCH,
                                      SharedWorkspaceConfig(max_duration_s=60.0)),
}
SEAM = ("initialize_episode", "before_step", "observe", "act", "after_step", "done",
        "end_episode", "metrics")


def test_every_registered_scenario_has_a_short_episode_here():
    assert set(SHORT) == set(scenario_names())


@pytest.mark.parametrize("name", sorted(SHORT))
def test_a_scenario_has_the_seam(name):
    cls = scenario_class(name)
    assert all(callable(getattr(cls, method, None)) for method in SEAM)


def _figures(scenario: Scenario) -> dict:
    return {k: v for k, v in scenario.metrics().items()
            if k not in ("wall_s", "real_time_factor", "plan_time_ms")}   # wall clock


@pytest.mark.parametrize("name", sorted(SHORT))
def test_a_scenario_is_reproducible_from_its_seed_and_ends(name):
    runs = [make_scenario(name, *SHORT[name](seed)) for seed in (3, 3, 4)]
    for scenario in runs:
        run_episode(scenario)
        assert scenario.done() or scenario.loop.world.t_s >= scenario.horizon_s - 1e-6
    first, again, other = (_figures(s) for s in runs)
    assert first == again
    assert first != other
    assert math.isfinite(runs[0].loop.world.t_s)


def test_an_unknown_scenario_names_the_known_ones():
    with pytest.raises(KeyError, match="expected one of factory"):
        scenario_class("nope")
