"""Acceptance of the crossing experiment (paper Fig. 4): numbers, not pictures."""

import pytest

from tests.hrc.cached_runs import crossing

HEADINGS = (0.0, 30.0, 45.0, 90.0, 135.0, 180.0)
APPROACHES = (90.0, 60.0)
PAPER_MAX_DEVIATION_M = 0.04
OUR_MAX_DEVIATION_M = 0.01


@pytest.mark.parametrize("approach", APPROACHES)
@pytest.mark.parametrize("heading", HEADINGS)
def test_algorithm1_crossing_stays_on_path(heading, approach):
    """With the robot's own belt sensing and EKF localization: the paper's bound."""
    m = crossing(heading_deg=heading, approach_deg=approach)
    assert m["crossed"]
    assert m["localization"] == "ekf"
    assert m["max_deviation_m"] < PAPER_MAX_DEVIATION_M


@pytest.mark.parametrize("approach", APPROACHES)
@pytest.mark.parametrize("heading", HEADINGS)
def test_algorithm1_with_exact_belt_and_pose_meets_our_target(heading, approach):
    m = crossing(heading_deg=heading, approach_deg=approach, sensing="ideal",
                 localization="truth")
    assert m["max_deviation_m"] < OUR_MAX_DEVIATION_M


@pytest.mark.parametrize("approach", APPROACHES)
@pytest.mark.parametrize("heading", HEADINGS)
def test_nominal_crossing_deviates_and_loads_the_wheels(heading, approach):
    nominal = crossing(heading_deg=heading, approach_deg=approach, compensation=False)
    # the moving-floor issue's setting: the belt and the pose known exactly
    compensated = crossing(heading_deg=heading, approach_deg=approach, sensing="ideal",
                           localization="truth")
    assert nominal["final_deviation_m"] > 0.2
    assert (compensated["transition_peak_wheel_force_n"]
            <= nominal["transition_peak_wheel_force_n"] / 5)


def test_nominal_deviation_grows_continuously_while_on_the_belt():
    m = crossing(compensation=False)
    # about belt speed times the time the wheels spend on the belt
    assert m["final_deviation_m"] > 0.1 * (2.0 / 0.3) * 0.5
    assert m["final_deviation_m"] == pytest.approx(m["max_deviation_m"], rel=0.05)


@pytest.mark.parametrize("variant", [
    {"belt_speed_m_s": 0.2},
    {"belt_speed_m_s": 0.15, "reverse_belt": True},
    {"reverse_belt": True, "heading_deg": 90.0},
    {"belt_stop_at_s": 5.0, "belt_restart_at_s": 8.0},
    {"belt_stop_at_s": 8.0, "belt_restart_at_s": 9.0, "belt_start_ramp_s": 1.0,
     "approach_deg": 60.0},
])
def test_algorithm1_handles_fast_reversed_and_stopping_belts(variant):
    m = crossing(**variant)
    assert m["crossed"]
    assert m["max_deviation_m"] < PAPER_MAX_DEVIATION_M


def test_ground_truth_feedback_without_compensation_is_not_enough():
    """Pose feedback alone corrects, but the belt still drags it by v_b / k_p."""
    m = crossing(compensation=False, localization="truth")
    assert 0.01 < m["max_deviation_m"] < 0.1
    assert m["final_deviation_m"] < 0.01


@pytest.mark.parametrize("speed_m_s, approach_deg, fragment", [
    (1e-6, 90.0, "would take 4e\\+06 s of simulated time; expected at most 3600 s"),
    (1e-3, 10.0, "crossing of 23 m"),
])
def test_a_crossing_too_slow_to_finish_is_refused_before_it_runs(speed_m_s, approach_deg,
                                                                 fragment):
    from hrc.experiments.crossing import CrossingSpec, run_crossing
    from navstack.errors import ConfigError

    with pytest.raises(ConfigError, match=fragment):
        run_crossing(CrossingSpec(speed_m_s=speed_m_s, approach_deg=approach_deg))
