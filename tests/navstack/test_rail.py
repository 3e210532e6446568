"""The rail's curvilinear frame and the carriage's speed controller, with numbers."""

import math

import numpy as np
import pytest

from navstack.errors import ConfigError
from navstack.geometry import Pose2D, Twist2D
from navstack.rail import RailAxis, RailController, RailControllerConfig, stopping_speed
from navstack.tracking import StraightLine, TrackerConfig, track

# 3-4-5 triangle: a 5 m rail at atan2(4, 3) = 53.13 deg
OBLIQUE = RailAxis((1.0, 2.0), (4.0, 6.0))
DT = 0.01                      # the closed loop's 100 Hz control period


def test_round_trip_between_w_and_the_rail_frame():
    rng = np.random.default_rng(0)
    s, r = rng.uniform(-1.0, 6.0, 200), rng.uniform(-2.0, 2.0, 200)
    points = np.array([OBLIQUE.position_w(a, b) for a, b in zip(s, r, strict=True)])
    back_s, back_r = OBLIQUE.local_coordinates(points)
    assert np.abs(back_s - s).max() < 1e-12 and np.abs(back_r - r).max() < 1e-12
    one = OBLIQUE.local_coordinates(points[7])
    assert isinstance(one[0], float) and one == pytest.approx((s[7], r[7]), abs=1e-12)
    np.testing.assert_allclose(OBLIQUE.position_w(5.0), [4.0, 6.0], atol=1e-12)
    assert OBLIQUE.length_m == pytest.approx(5.0)


def test_a_point_0_3_m_off_the_axis_has_r_of_plus_or_minus_0_3():
    foot = OBLIQUE.position_w(2.0)
    (nx, ny), (ux, uy) = OBLIQUE.normal_w, OBLIQUE.direction_w
    assert (nx, ny) == pytest.approx((-0.8, 0.6))          # to the left of (0.6, 0.8)
    left, right = foot + 0.3 * np.array([nx, ny]), foot - 0.3 * np.array([nx, ny])
    assert OBLIQUE.local_coordinates(left) == pytest.approx((2.0, 0.3), abs=1e-12)
    assert OBLIQUE.local_coordinates(right) == pytest.approx((2.0, -0.3), abs=1e-12)
    assert OBLIQUE.local_coordinates(foot + 0.5 * np.array([ux, uy])) == pytest.approx(
        (2.5, 0.0), abs=1e-12)


def test_contains_point_and_clamp():
    foot = OBLIQUE.position_w(2.0)
    off = foot + 0.3 * np.array(OBLIQUE.normal_w)
    assert OBLIQUE.contains_point(foot, 1e-9)
    assert OBLIQUE.contains_point(off, tolerance_m=0.3 + 1e-9)
    assert not OBLIQUE.contains_point(off, tolerance_m=0.29)
    assert not OBLIQUE.contains_point(OBLIQUE.position_w(5.01), tolerance_m=0.005)
    assert OBLIQUE.contains_point(OBLIQUE.position_w(5.004), tolerance_m=0.005)
    assert not OBLIQUE.contains_point(OBLIQUE.position_w(-0.01), tolerance_m=0.005)
    assert (OBLIQUE.clamp(-0.2), OBLIQUE.clamp(2.5), OBLIQUE.clamp(7.0)) == (0.0, 2.5, 5.0)


def test_the_carriage_pose_keeps_its_heading():
    assert OBLIQUE.carriage_heading_rad == pytest.approx(math.atan2(4.0, 3.0))
    sideways = RailAxis((1.0, 2.0), (4.0, 6.0), heading_rad=3 * math.pi)
    assert sideways.carriage_heading_rad == pytest.approx(math.pi)
    pose = sideways.pose_w(2.5)
    assert (pose.x, pose.y, pose.theta) == pytest.approx((2.5, 4.0, math.pi))
    assert sideways.direction_r == pytest.approx((-0.6, -0.8))     # u seen from R
    twist = sideways.twist_w(0.5)
    assert (twist.vx, twist.vy, twist.omega) == pytest.approx((0.3, 0.4, 0.0))


@pytest.mark.parametrize("kwargs, message", [
    ({"start_w": (1.0, 1.0), "end_w": (1.0, 1.0)}, "length > 0"),
    ({"start_w": (0.0, math.nan), "end_w": (1.0, 1.0)}, "start_w: expected a finite point"),
    ({"start_w": (0.0, 0.0), "end_w": (1.0,)}, "end_w: expected a finite point"),
    ({"start_w": (0.0, 0.0), "end_w": (1.0, 0.0), "heading_rad": math.inf}, "heading_rad"),
])
def test_a_bad_axis_is_refused_naming_the_key(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        RailAxis(**kwargs)


# --------------------------------------------------------------------------- controller


def _controller(axis: RailAxis = OBLIQUE, **config: float) -> RailController:
    return RailController(axis, RailControllerConfig(**config))


def test_a_twist_at_45_deg_to_the_axis_gives_cos_45_of_its_speed():
    controller = _controller()
    heading = OBLIQUE.carriage_heading_rad
    for angle_deg in (45.0, -45.0, 135.0):
        angle = math.radians(angle_deg)
        twist_r = Twist2D(0.8 * math.cos(angle), 0.8 * math.sin(angle), 0.4)  # R = along u
        along, across = controller.projected(twist_r)
        assert along == pytest.approx(0.8 * math.cos(angle), abs=1e-12)
        assert across == pytest.approx(0.8 * math.sin(angle), abs=1e-12)
    # the same twist from the tracker: a velocity in W at 45 deg to the axis, seen from R
    desired = Pose2D(0.0, 0.0, heading)
    v_w = Twist2D(0.8 * math.cos(heading + math.pi / 4), 0.8 * math.sin(heading + math.pi / 4))
    twist_r = track(desired, v_w, desired, TrackerConfig())
    controller.reset()
    commands = [controller.command(2.0, twist_r, DT) for _ in range(200)]
    assert commands[-1].speed_m_s == pytest.approx(0.8 * math.cos(math.pi / 4), abs=1e-12)
    assert commands[-1].dropped_lateral_m_s == pytest.approx(0.8 * math.sin(math.pi / 4))
    assert commands[-1].dropped_yaw_rate_rad_s == 0.0


def test_the_projection_holds_for_a_carriage_turned_against_its_axis():
    axis = RailAxis((0.0, 0.0), (4.0, 0.0), heading_rad=math.pi / 2)   # sideways on its rail
    controller = _controller(axis)
    assert controller.projected(Twist2D(0.0, -0.5, 0.0)) == pytest.approx((0.5, 0.0))
    assert controller.projected(Twist2D(0.5, 0.0, 0.0)) == pytest.approx((0.0, 0.5))


def test_speed_and_acceleration_limits():
    controller = _controller(RailAxis((0.0, 0.0), (20.0, 0.0)))
    speeds = [controller.command_speed(10.0, 5.0, DT).speed_m_s for _ in range(400)]
    steps = np.diff([0.0, *speeds])
    assert max(speeds) == 1.2 and np.abs(steps).max() <= 0.5 * DT + 1e-15
    first_full = speeds.index(1.2)
    assert first_full == pytest.approx(1.2 / (0.5 * DT) - 1, abs=1)    # 2.4 s at 0.5 m/s^2
    down = [controller.command_speed(10.0, -5.0, DT).speed_m_s for _ in range(600)]
    assert min(down) == -1.2 and np.abs(np.diff([1.2, *down])).max() <= 0.5 * DT + 1e-15


def _drive_ideal(controller: RailController, s_m: float, wanted_m_s: float, seconds: float,
                 speed_m_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A plant that follows each command exactly: positions and commands per cycle."""
    controller.reset(speed_m_s)
    positions, commands = [s_m], [speed_m_s]
    for _ in range(round(seconds / DT)):
        commands.append(controller.command_speed(positions[-1], wanted_m_s, DT).speed_m_s)
        positions.append(positions[-1] + commands[-1] * DT)
    return np.array(positions), np.array(commands)


@pytest.mark.parametrize("wanted", [1.2, -1.2, 5.0])
def test_full_speed_into_an_end_stops_within_1_cm_of_it(wanted):
    axis = RailAxis((0.0, 0.0), (5.0, 0.0))
    controller = _controller(axis)
    start = 1.0 if wanted > 0 else 4.0
    positions, commands = _drive_ideal(controller, start, wanted, 12.0)
    end = 5.0 if wanted > 0 else 0.0
    stop = abs(end - positions[-1])
    overshoot = 0.5 * DT**2 / 8                                  # a dt^2 / 8: 6 um
    assert 0.005 - overshoot <= stop < 0.01 and commands[-1] == 0.0
    assert np.abs(positions - end).min() >= 0.005 - overshoot   # never past the stop point
    assert np.abs(commands).max() == 1.2                         # reached full speed first
    assert np.abs(np.diff(commands)).max() <= 0.5 * DT + 1e-12  # and braked at <= 0.5 m/s^2
    last_full = np.flatnonzero(np.abs(commands) == 1.2)[-1]
    stopped = last_full + np.flatnonzero(commands[last_full:] == 0.0)[0]
    assert (stopped - last_full) * DT == pytest.approx(1.2 / 0.5, abs=2 * DT)   # 2.4 s


def test_a_carriage_too_fast_for_the_room_left_brakes_harder_than_the_limit():
    axis = RailAxis((0.0, 0.0), (5.0, 0.0))
    controller = _controller(axis)
    positions, commands = _drive_ideal(controller, 4.7, 1.2, 3.0, speed_m_s=1.2)
    room = 5.0 - 0.005 - 4.7
    assert commands[1] == pytest.approx(stopping_speed(room, 0.5, DT))    # 0.54 m/s at once
    assert positions.max() <= 5.0 - 0.005 + 0.5 * DT**2 / 8


def test_stopping_speed_is_the_staircase_that_covers_the_distance():
    for d in (0.0001, 0.01, 0.3, 1.44):
        v = stopping_speed(d, 0.5, DT)
        staircase = np.arange(v, 0.0, -0.5 * DT)
        assert staircase.sum() * DT == pytest.approx(d, rel=0.02, abs=1e-5)
    assert stopping_speed(0.0, 0.5, DT) == 0.0 and stopping_speed(-1.0, 0.5, DT) == 0.0
    assert stopping_speed(1.44, 0.5, 1e-6) == pytest.approx(math.sqrt(2 * 0.5 * 1.44), rel=1e-4)


def test_the_tracker_s_twist_drives_the_carriage_along_a_reference_on_the_rail():
    axis = RailAxis((0.0, 0.0), (5.0, 0.0))
    controller = _controller(axis)
    line = StraightLine(axis.pose_w(1.0), (4.0, 0.0), speed_m_s=0.8, accel_m_s2=0.5)
    s, pose = 1.0, axis.pose_w(1.0)
    for k in range(round((line.duration_s + 2.0) / DT)):
        desired, feedforward = line.sample(k * DT)
        s += controller.command(s, track(desired, feedforward, pose, TrackerConfig()),
                                DT).speed_m_s * DT
        pose = axis.pose_w(s)
    assert s == pytest.approx(4.0, abs=1e-3)


def test_bad_inputs_are_refused():
    with pytest.raises(ConfigError, match="end_clearance_m: expected less than half the rail"):
        _controller(RailAxis((0.0, 0.0), (0.5, 0.0)), end_clearance_m=0.3)
    controller = _controller()
    with pytest.raises(ValueError, match="dt_s"):
        controller.command_speed(1.0, 0.5, 0.0)
    with pytest.raises(ValueError, match="finite"):
        controller.command(math.nan, Twist2D(0.1, 0.0, 0.0), DT)
