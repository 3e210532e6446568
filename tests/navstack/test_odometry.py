"""Wheel odometry: mid-point integration of the twist measured by the wheels."""

import math

import numpy as np
import pytest

from navstack.geometry import Pose2D, Twist2D, wrap_angle
from navstack.kinematics import WheelStates, select_setpoints, wheel_velocities
from navstack.odometry import WheelOdometry, integrate_twist
from navstack.robot import ROB_AT_WORK_3

G = ROB_AT_WORK_3


def _arc(pose: Pose2D, twist: Twist2D, t: float) -> Pose2D:
    """Closed form: a constant body twist (in R) held for t from ``pose``."""
    th0, th1 = pose.theta, pose.theta + twist.omega * t
    if abs(twist.omega) < 1e-12:
        s, c = t * math.cos(th0), t * math.sin(th0)
        return Pose2D(pose.x + twist.vx * s - twist.vy * c, pose.y + twist.vx * c + twist.vy * s,
                      th0)
    S = (math.sin(th1) - math.sin(th0)) / twist.omega   # integral of cos(theta)
    C = (math.cos(th0) - math.cos(th1)) / twist.omega   # integral of sin(theta)
    return Pose2D(pose.x + twist.vx * S - twist.vy * C, pose.y + twist.vx * C + twist.vy * S,
                  wrap_angle(th1))


def _assert_pose_close(a: Pose2D, b: Pose2D, tol_m: float, tol_rad: float) -> None:
    assert a.distance_to(b) < tol_m, (a, b)
    assert abs(wrap_angle(a.theta - b.theta)) < tol_rad, (a, b)


@pytest.mark.parametrize("twist", [Twist2D(0.5, 0.0, 0.3), Twist2D(0.2, -0.4, -0.8),
                                   Twist2D(0.0, 0.0, 1.0), Twist2D(0.3, 0.1, 0.0)])
def test_integrate_constant_twist_matches_the_arc(twist):
    start = Pose2D(1.0, -2.0, 2.8)  # heading near pi: the angle wraps on the way
    dt, steps = 0.002, 5000         # 10 s
    pose = start
    for _ in range(steps):
        pose = integrate_twist(pose, twist, dt)
    _assert_pose_close(pose, _arc(start, twist, dt * steps), 1e-6, 1e-9)
    assert -math.pi < pose.theta <= math.pi


def test_single_step_of_pure_rotation_and_translation():
    pose = integrate_twist(Pose2D(0.0, 0.0, math.pi / 2), Twist2D(1.0, 0.0, 0.0), 0.5)
    assert (pose.x, pose.y, pose.theta) == pytest.approx((0.0, 0.5, math.pi / 2), abs=1e-15)
    pose = integrate_twist(Pose2D(1.0, 1.0, 3.0), Twist2D(0.0, 0.0, 1.0), 0.5)
    assert (pose.x, pose.y) == (1.0, 1.0)
    assert pose.theta == pytest.approx(3.5 - 2 * math.pi)


def _states_of(twist: Twist2D, rng: np.random.Generator) -> WheelStates:
    """Wheel states a perfect base would measure for ``twist`` (random flip choices)."""
    sp = select_setpoints(wheel_velocities(twist, G.wheel_xy_m), rng.uniform(-3, 3, 4),
                          rng.uniform(-3, 3, 4), G.wheel_radius_m)
    return WheelStates(sp.steer_rad, sp.drive_rate_rad_s)


def test_wheel_odometry_of_a_known_twist_follows_the_arc():
    rng = np.random.default_rng(30)
    twist = Twist2D(0.4, 0.15, -0.5)
    start = Pose2D(2.0, 1.0, -0.7)
    odometry = WheelOdometry(G, start)
    dt = 0.005
    assert odometry.update(0.0, _states_of(twist, rng)) == start  # first call only starts
    for k in range(1, 1201):  # 6 s
        pose = odometry.update(k * dt, _states_of(twist, rng))
    assert pose is odometry.pose_w
    _assert_pose_close(pose, _arc(start, twist, 1200 * dt), 1e-6, 1e-9)


def test_wheel_odometry_uses_the_measured_time_step():
    rng = np.random.default_rng(31)
    twist = Twist2D(0.3, 0.0, 0.0)
    odometry = WheelOdometry(G, Pose2D())
    odometry.update(1.0, _states_of(twist, rng))
    odometry.update(1.1, _states_of(twist, rng))
    pose = odometry.update(1.6, _states_of(twist, rng))
    assert (pose.x, pose.y, pose.theta) == pytest.approx((0.18, 0.0, 0.0), abs=1e-12)


def test_wheel_odometry_standing_still_stays_put():
    odometry = WheelOdometry(G, Pose2D(1.0, 2.0, 0.5))
    still = WheelStates(np.array([0.3, -0.2, 1.0, 0.0]), np.zeros(4))
    for k in range(10):
        pose = odometry.update(0.1 * k, still)
    assert (pose.x, pose.y, pose.theta) == (1.0, 2.0, 0.5)
