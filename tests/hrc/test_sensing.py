"""Acceptance of the sensing experiment: belt speed, staleness, belt-line updates."""

from functools import cache

import pytest

from hrc.experiments.sensing import SensingSpec, run_sensing
from tests.hrc.cached_runs import crossing, hold


@cache
def sensing(**kwargs) -> dict:
    return run_sensing(SensingSpec(**kwargs))["metrics"]


LOSSY = {"packet_loss": 0.2, "outage_s": 2.0, "map_error_m": 0.05}


def test_steady_belt_speed_error_and_stop_start_detection():
    m = sensing()
    assert m["speed_rms_error_mm_s"] <= 2.0
    assert 0.0 <= m["stop_detection_delay_s"] <= 0.3
    assert 0.0 <= m["start_detection_delay_s"] <= 0.3


def test_lossy_link_with_an_outage_never_reports_stale_data_as_fresh():
    m = sensing(**LOSSY)
    assert m["stale_ticks"] >= 150           # the 2 s outage was really there (100 Hz ticks)
    assert m["stale_fresh_reports"] == 0
    assert m["speed_rms_error_mm_s"] <= 2.0
    assert m["start_detection_delay_s"] <= 0.3


def test_hold_with_sensed_compensation_over_a_lossy_link():
    m = hold(packet_loss=0.2, outage_s=2.0, outage_start_s=20.0)
    assert m["mean_deviation_m"] < 0.02


def test_every_transition_gets_a_line_update_and_corrects_the_map():
    m = sensing(**LOSSY)
    assert m["transitions"] == 6
    assert m["transitions_without_line_update"] == 0
    assert m["line_updates_per_transition_median"] >= 1
    assert m["line_location_error_initial_m"] == pytest.approx(0.05)
    assert m["line_location_error_after_update_m"] < 0.01


def test_optic_flow_measures_the_belt_under_a_still_robot():
    """The flow subtracts the robot's *estimated* velocity (rectified odometry, which itself
    leans on the belt-speed estimate), so its error includes that estimate's: measured
    7.5 mm/s RMS with the EKF, 0.9 mm/s with the true velocity."""
    m = sensing()
    assert m["flow_speed_rms_error_robot_still_mm_s"] < 10.0
    assert m["flow_moving_decision_accuracy"] > 0.85


def test_a_wrong_belt_map_is_corrected_before_the_wheels_reach_the_edge():
    m = crossing(map_error_m=0.05, heading_deg=90.0)
    assert m["max_deviation_m"] < 0.01
