"""Belt stops in the factory: scripted ones checked against each other and the horizon, and
counted in every window they overlap (a stop that lasts the whole run is one stop)."""

import math

import numpy as np
import pytest

from hrc.experiments.factory import (
    FactoryConfig,
    FactorySpec,
    _stops_between,
    belt_stop_spans,
    factory_schedule,
)
from navstack.errors import ConfigError
from navstack.surface import SpeedSchedule

NO_RANDOM_STOPS = FactoryConfig(stops_per_hour=0.0)


def test_a_stop_spans_from_its_onset_to_its_restart():
    schedule = SpeedSchedule.stop_and_restart(0.08, 10.0, 25.0)
    assert belt_stop_spans(schedule) == [(10.0, 25.0)]
    assert belt_stop_spans(SpeedSchedule.stop(0.08, 10.0)) == [(10.0, math.inf)]
    assert belt_stop_spans(SpeedSchedule.constant(0.0)) == [(0.0, math.inf)]
    assert belt_stop_spans(SpeedSchedule.constant(0.08)) == []


@pytest.mark.parametrize("window, stops", [((0, 5), 0), ((5, 12), 1), ((12, 20), 1),
                                           ((20, 30), 1), ((26, 40), 0), ((0, 100), 1)])
def test_a_stop_counts_in_every_window_it_overlaps(window, stops):
    schedule = SpeedSchedule.stop_and_restart(0.08, 10.0, 25.0)
    assert _stops_between(schedule, *window) == stops


def test_a_stop_that_lasts_the_whole_run_is_one_stop():
    spec = FactorySpec(iterations=1, scripted_stops=((0.0, 3600.0),))
    schedule = factory_schedule(NO_RANDOM_STOPS, spec, 300.0, np.random.default_rng(0))
    assert _stops_between(schedule, 0.0, 300.0) == 1
    assert _stops_between(schedule, 100.0, 200.0) == 1


@pytest.mark.parametrize("stops, fragment", [
    (((10.0, 5.0), (12.0, 5.0)), "--belt-stop 12:5: expected it to start at 19 s or later"),
    (((400.0, 5.0),), "--belt-stop 400:5: expected a stop before the run's horizon of 300 s"),
])
def test_impossible_scripted_stops_name_the_option(stops, fragment):
    spec = FactorySpec(iterations=1, scripted_stops=stops)
    with pytest.raises(ConfigError, match=fragment):
        factory_schedule(NO_RANDOM_STOPS, spec, 300.0, np.random.default_rng(0))
