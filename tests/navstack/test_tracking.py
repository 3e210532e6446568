"""References (hold, straight line with a trapezoidal profile) and the pose tracker."""

import math

import numpy as np
import pytest

from navstack.errors import ConfigError
from navstack.geometry import Pose2D, Twist2D, rotate
from navstack.tracking import HoldPose, PoseTracker, StraightLine, TrackerConfig


def _long_line() -> StraightLine:
    # 3-4-5 triangle: 5 m at 0.5 m/s, 0.5 m/s^2: ramps 1 s each (0.25 m each), cruise 9 s
    return StraightLine(Pose2D(1.0, 2.0, 0.4), (4.0, 6.0), speed_m_s=0.5, accel_m_s2=0.5,
                        t_start_s=2.0)


def test_long_line_duration_is_length_over_speed_plus_speed_over_accel():
    line = _long_line()
    assert line.length_m == pytest.approx(5.0)
    np.testing.assert_allclose(line.direction_w, [0.6, 0.8])
    assert line.duration_s == pytest.approx(2.0 + 5.0 / 0.5 + 0.5 / 0.5)


def test_line_holds_before_the_start_and_after_the_end():
    line = _long_line()
    for t in (-5.0, 0.0, 2.0):
        pose, twist = line.sample(t)
        assert (pose.x, pose.y, pose.theta) == pytest.approx((1.0, 2.0, 0.4))
        assert (twist.vx, twist.vy, twist.omega) == (0.0, 0.0, 0.0)
    for t in (line.duration_s, line.duration_s + 10.0):
        pose, twist = line.sample(t)
        assert (pose.x, pose.y, pose.theta) == pytest.approx((4.0, 6.0, 0.4))
        assert (twist.vx, twist.vy) == (0.0, 0.0)


def test_trapezoid_known_values():
    line = _long_line()
    direction = np.array([0.6, 0.8])
    # (time after start, distance, speed)
    for tau, s, v in [(0.5, 0.0625, 0.25), (1.0, 0.25, 0.5), (5.0, 2.25, 0.5),
                      (10.0, 4.75, 0.5), (10.5, 4.9375, 0.25)]:
        pose, twist = line.sample(2.0 + tau)
        np.testing.assert_allclose(pose.position, [1.0, 2.0] + s * direction, atol=1e-12)
        np.testing.assert_allclose(twist.linear, v * direction, atol=1e-12)


def _check_continuous(line: StraightLine) -> float:
    """Position and speed continuous, speed = derivative of position; returns peak speed."""
    dt = 1e-3
    times = np.arange(line.t_start_s - 0.5, line.duration_s + 0.5, dt)
    samples = [line.sample(t) for t in times]
    pos = np.array([p.position for p, _ in samples])
    vel = np.array([v.linear for _, v in samples])
    speed = np.linalg.norm(vel, axis=1)
    # no jumps: position moves at most peak speed * dt, speed at most accel * dt per step
    assert np.max(np.linalg.norm(np.diff(pos, axis=0), axis=1)) <= line.speed_m_s * dt + 1e-12
    assert np.max(np.abs(np.diff(speed))) <= line.accel_m_s2 * dt + 1e-12
    # the velocity is the derivative of the position
    finite = np.diff(pos, axis=0) / dt
    np.testing.assert_allclose(finite, 0.5 * (vel[1:] + vel[:-1]), atol=line.accel_m_s2 * dt)
    assert speed.max() <= line.speed_m_s + 1e-12
    return float(speed.max())


def test_trapezoid_is_continuous():
    line = _long_line()
    assert _check_continuous(line) == pytest.approx(0.5)


def test_short_line_is_a_triangle():
    # 0.2 m at up to 0.5 m/s with 0.5 m/s^2 never cruises: peak sqrt(a L) = sqrt(0.1)
    line = StraightLine(Pose2D(0.0, 0.0, 0.0), (0.0, -0.2), speed_m_s=0.5, accel_m_s2=0.5)
    peak = math.sqrt(0.5 * 0.2)
    t_half = peak / 0.5
    assert line.duration_s == pytest.approx(2 * t_half)
    pose, twist = line.sample(t_half)
    assert pose.y == pytest.approx(-0.1, abs=1e-12)
    assert twist.vy == pytest.approx(-peak, abs=1e-12)
    assert line.sample(line.duration_s)[0].y == pytest.approx(-0.2, abs=1e-12)
    assert _check_continuous(line) == pytest.approx(peak, abs=0.5 * 1e-3)


def test_hold_pose():
    hold = HoldPose(Pose2D(1.0, 2.0, 3.0))
    assert hold.duration_s == math.inf
    pose, twist = hold.sample(123.0)
    assert pose == Pose2D(1.0, 2.0, 3.0)
    assert twist == Twist2D()


class _Fixed:
    """A reference that always gives the same pose and velocity."""

    duration_s = math.inf

    def __init__(self, pose: Pose2D, twist: Twist2D) -> None:
        self.pose, self.twist = pose, twist

    def sample(self, t_s: float) -> tuple[Pose2D, Twist2D]:
        return self.pose, self.twist


def test_tracker_feedforward_plus_gain_times_error_in_r():
    config = TrackerConfig(position_gain_1_s=2.0, heading_gain_1_s=1.5)
    desired = Pose2D(1.0, 1.0, 0.3)
    feedforward = Twist2D(0.2, -0.1, 0.05)
    tracker = PoseTracker(_Fixed(desired, feedforward), config)
    for theta in (0.0, math.pi / 2, -2.5):
        pose = Pose2D(0.9, 1.05, theta)
        cmd = tracker.twist_command(0.0, pose)
        v_w = np.array([0.2 + 2.0 * 0.1, -0.1 + 2.0 * -0.05])
        np.testing.assert_allclose(cmd.linear, rotate(v_w, -theta), atol=1e-12)
        omega = 0.05 + 1.5 * math.remainder(0.3 - theta, 2 * math.pi)
        assert cmd.omega == pytest.approx(float(np.clip(omega, -1.0, 1.0)), abs=1e-12)
    # robot at +90 deg, error along +x_W only: the correction is along -y_R
    cmd = PoseTracker(_Fixed(Pose2D(1.0, 0.0, math.pi / 2), Twist2D()), config).twist_command(
        0.0, Pose2D(0.9, 0.0, math.pi / 2))
    assert (cmd.vx, cmd.vy, cmd.omega) == pytest.approx((0.0, -0.2, 0.0), abs=1e-12)


def test_tracker_saturates_speed_and_yaw_rate():
    config = TrackerConfig(max_speed_m_s=1.2, max_yaw_rate_rad_s=1.0)
    tracker = PoseTracker(_Fixed(Pose2D(10.0, 0.0, 3.0), Twist2D()), config)
    cmd = tracker.twist_command(0.0, Pose2D(0.0, 0.0, 0.0))
    assert math.hypot(cmd.vx, cmd.vy) == pytest.approx(1.2)
    assert cmd.vx == pytest.approx(1.2)  # direction kept
    assert cmd.omega == pytest.approx(1.0)


def test_tracker_converges_on_a_line_with_perfect_execution():
    line = _long_line()
    tracker = PoseTracker(line, TrackerConfig())
    pose = Pose2D(1.05, 1.95, 0.35)  # starts 7 cm and 0.05 rad off
    dt = 0.01
    for t in np.arange(0.0, line.duration_s + 3.0, dt):
        cmd = tracker.twist_command(t, pose)
        vx, vy = rotate(cmd.linear, pose.theta)
        pose = Pose2D(pose.x + vx * dt, pose.y + vy * dt, pose.theta + cmd.omega * dt)
    assert pose.distance_to(Pose2D(4.0, 6.0)) < 1e-3
    assert pose.theta == pytest.approx(0.4, abs=1e-3)


def test_tracker_config_rejects_bad_gains():
    with pytest.raises(ConfigError, match="position_gain_1_s"):
        TrackerConfig(position_gain_1_s=0.0)
    with pytest.raises(ConfigError, match="heading_gain_1_s"):
        TrackerConfig(heading_gain_1_s=100.0)


def test_zero_length_line_holds_the_start():
    start = Pose2D(1.0, 2.0, 0.3)
    line = StraightLine(start, (1.0, 2.0), speed_m_s=0.5, t_start_s=1.0)
    duration = line.duration_s
    pose, twist = line.sample(1.5)
    assert duration == pytest.approx(1.0)
    assert (pose.x, pose.y, pose.theta) == (1.0, 2.0, 0.3)
    assert (twist.vx, twist.vy, twist.omega) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("kwargs", [{"speed_m_s": 0.0}, {"speed_m_s": float("nan")},
                                    {"speed_m_s": 0.3, "accel_m_s2": -1.0}])
def test_straight_line_rejects_non_positive_speed_and_accel(kwargs):
    kwargs = {"speed_m_s": 0.3, **kwargs}
    with pytest.raises(ConfigError):
        StraightLine(Pose2D(), (1.0, 0.0), **kwargs)


def test_waypoint_path_is_continuous_and_dwells_at_each_waypoint():
    from navstack.tracking import WaypointPath

    path = WaypointPath(Pose2D(0.0, -1.0, 0.2), ((0.0, 1.0), (0.0, -1.0)), speed_m_s=0.3,
                        accel_m_s2=0.5, dwell_s=2.0, t_start_s=0.5)
    leg = 2.0 / 0.3 + 0.3 / 0.5
    assert path.duration_s == pytest.approx(0.5 + 2 * leg + 2.0)
    t = np.arange(0.0, path.duration_s + 1.0, 0.001)
    y = np.array([path.sample(x)[0].y for x in t])
    assert np.max(np.abs(np.diff(y))) < 0.3 * 0.001 + 1e-9       # no jumps
    dwell = (t > 0.5 + leg + 0.01) & (t < 0.5 + leg + 1.99)
    assert np.allclose(y[dwell], 1.0)
    assert path.sample(100.0)[0].y == pytest.approx(-1.0)
    assert all(path.sample(x)[0].theta == 0.2 for x in (0.0, 3.0, 9.0))
