"""Acceptance of the hold experiment (paper Figs. 6b, 7)."""

import math

import pytest

from hrc.experiments.hold import overlap_fraction, pose_with_overlap
from navstack.robot import ROB_AT_WORK_3
from tests.hrc.cached_runs import hold

WHEEL_RATE_AT_BELT_SPEED = 0.0789 / ROB_AT_WORK_3.wheel_radius_m


def test_algorithm1_holds_half_on_the_belt():
    m = hold()
    assert m["wheels_on_belt_at_start"] == 2
    assert m["mean_deviation_m"] < 0.02        # paper
    assert m["mean_deviation_m"] < 0.005       # ours
    assert m["max_heading_error_rad"] < math.radians(1.0)


def test_wheels_on_the_belt_roll_against_it_while_the_robot_stands_still():
    m = hold()
    # after the 3 s ramp the on-belt wheels turn at belt speed; the average includes the ramp
    assert m["mean_abs_drive_cmd_on_belt_rad_s"] == pytest.approx(
        WHEEL_RATE_AT_BELT_SPEED * (60.0 - 1.5) / 60.0, rel=0.02)
    # off the belt only the EKF's small pose corrections move the wheels
    assert m["mean_abs_drive_cmd_off_belt_rad_s"] < 0.02 * m["mean_abs_drive_cmd_on_belt_rad_s"]


def test_with_exact_belt_and_pose_the_wheels_off_the_belt_stand_still():
    m = hold(sensing="ideal", localization="truth", duration_s=20.0)
    assert m["mean_abs_drive_cmd_off_belt_rad_s"] < 0.001
    assert m["mean_abs_drive_cmd_on_belt_rad_s"] > 0.9


def test_nominal_hold_is_dragged_and_loads_the_wheels():
    nominal, compensated = hold(compensation=False), hold()
    assert nominal["mean_deviation_m"] > 0.5
    assert nominal["mean_wheel_force_n"] > 20 * compensated["mean_wheel_force_n"]


@pytest.mark.parametrize("overlap", [0.0, 0.25, 0.75, 1.0])
def test_algorithm1_holds_at_any_overlap(overlap):
    m = hold(overlap=overlap, duration_s=20.0)
    assert m["mean_deviation_m"] < 0.005


def test_hold_on_an_already_running_belt_at_an_angle():
    m = hold(heading_deg=60.0, belt_start_ramp_s=0.0, duration_s=20.0)
    assert m["mean_deviation_m"] < 0.005


@pytest.mark.parametrize("overlap", [0.1, 0.5, 0.9])
@pytest.mark.parametrize("heading_deg", [0.0, 45.0, 90.0])
def test_pose_with_overlap_puts_that_fraction_on_the_belt(overlap, heading_deg):
    pose = pose_with_overlap(ROB_AT_WORK_3, overlap, math.radians(heading_deg))
    assert overlap_fraction(ROB_AT_WORK_3, pose) == pytest.approx(overlap, abs=1e-6)


@pytest.mark.parametrize("duration_s", [1e-9, 0.004])
def test_a_hold_shorter_than_one_world_step_is_refused(duration_s):
    from hrc.experiments.hold import HoldSpec, run_hold
    from navstack.errors import ConfigError

    with pytest.raises(ConfigError, match=r"duration_s: expected at least one world step of "
                                          r"0\.005 s"):
        run_hold(HoldSpec(duration_s=duration_s))
