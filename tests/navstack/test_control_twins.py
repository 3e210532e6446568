"""The controller's and odometry's compiled kernels against plain numpy / Python formulas: bit
for bit, or (where the kernel rotates or sums in another order) to 1e-12."""

import math

import numpy as np
import pytest

from navstack.compensation import CompensationConfig, surface_velocity_at_wheels_r
from navstack.geometry import Pose2D, Twist2D, norm_xy, rotate, wrap_angle
from navstack.kinematics import (
    TwistFromWheels,
    WheelStates,
    limit_wheel_speeds,
    wheel_velocities,
    wheel_velocities_from_states,
)
from navstack.odometry import RectifiedOdometry
from navstack.robot import ROB_AT_WORK_3
from navstack.steering import PDConfig, PDSteering, SpringDamperConfig, SpringDamperSteering
from navstack.surface import Belt, SpeedSchedule, Surface
from navstack.tracking import TrackerConfig, track

G = ROB_AT_WORK_3


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def test_limit_wheel_speeds_equals_the_former_formula():
    rng = np.random.default_rng(4)
    for _ in range(300):
        v = rng.normal(0.0, 1.0, (4, 2))
        fastest = max([0.0] + [math.sqrt(x * x + y * y) for x, y in v.tolist()])
        former = v if fastest <= 0.9 else v * (0.9 / fastest)
        assert _same(limit_wheel_speeds(v, 0.9), former)


def test_pd_steering_equals_the_former_numpy_loop():
    rng = np.random.default_rng(5)
    loop = PDSteering(PDConfig(kp=25.0, kd=0.3))
    last = None
    for _ in range(300):
        target, measured = rng.uniform(-9.0, 9.0, 4), rng.uniform(-4.0, 4.0, 4)
        error = wrap_angle(target - measured)
        d_error = np.zeros_like(error) if last is None else wrap_angle(error - last) / 0.04
        last = error
        assert _same(loop.rate_command(target, measured, 0.04), 25.0 * error + 0.3 * d_error)


def test_spring_damper_equals_the_former_numpy_loop():
    rng = np.random.default_rng(6)
    c = SpringDamperConfig()
    loop, rate = SpringDamperSteering(c), np.zeros(4)
    for _ in range(300):
        target, measured = rng.uniform(-9.0, 9.0, 4), rng.uniform(-4.0, 4.0, 4)
        error = wrap_angle(target - measured)
        rate = rate + (c.spring * error - c.damping * rate) / c.virtual_mass * 0.01
        assert _same(loop.rate_command(target, measured, 0.01), rate)


def _edge_surface() -> Surface:
    return Surface((Belt(Pose2D(-5.0, -1.5, 0.3), width_m=2.0,   # edge near (0, 0)
                         speed=SpeedSchedule.constant(0.1)),))


def test_surface_velocity_at_wheels_matches_the_array_formula():
    rng = np.random.default_rng(7)
    surface, config = _edge_surface(), CompensationConfig()
    xy = G.wheel_xy_m
    for _ in range(200):
        pose = Pose2D(*rng.uniform([-1.0, -1.0, -4.0], [1.0, 1.0, 4.0]))
        velocities, steer = rng.normal(0.0, 0.5, (4, 2)), rng.uniform(-3.0, 3.0, 4)
        centers_w = pose.transform(xy + velocities * config.lookahead_s)
        dirs = [(math.cos(h), math.sin(h)) for h in (steer + pose.theta).tolist()]
        v_w = surface.mean_velocities_along(centers_w.tolist(), dirs,
                                            config.contact_patch_length_m,
                                            1.0 + config.lookahead_s)
        former = rotate(np.array(v_w).reshape(-1, 2), -pose.theta)
        assert np.allclose(surface_velocity_at_wheels_r(surface, pose, xy, velocities, steer,
                                                        1.0, config), former,
                           rtol=0.0, atol=1e-12)


def test_rectified_twist_matches_the_array_formula():
    rng = np.random.default_rng(8)
    surface, odometry, inverse = _edge_surface(), RectifiedOdometry(G), TwistFromWheels(G)
    for _ in range(200):
        pose = Pose2D(*rng.uniform([-1.0, -1.0, -4.0], [1.0, 1.0, 4.0]))
        steer, rates = rng.uniform(-3.0, 3.0, 4), rng.normal(0.0, 5.0, 4)
        rolling = wheel_velocities_from_states(steer, rates, G.wheel_radius_m)
        v_w = np.array(surface.velocities_at(pose.transform(G.wheel_xy_m).tolist(), 2.0))
        former = inverse.from_velocities(rolling + rotate(v_w.reshape(-1, 2), -pose.theta))
        twist = odometry.twist_r(WheelStates(steer, rates), surface, pose, 2.0)
        assert np.allclose((twist.vx, twist.vy, twist.omega),
                           (former.vx, former.vy, former.omega), rtol=0.0, atol=1e-12)


def test_wheel_velocities_equal_eq1_in_numpy():
    rng = np.random.default_rng(9)
    xy = G.wheel_xy_m
    for _ in range(100):
        twist = Twist2D(*rng.normal(0.0, 1.0, 3))
        former = np.column_stack((twist.vx - twist.omega * xy[:, 1],
                                  twist.vy + twist.omega * xy[:, 0]))
        assert _same(wheel_velocities(twist, xy), former)


def test_norm_xy_matches_numpys_norm():
    rng = np.random.default_rng(10)
    for x, y in (rng.normal(0.0, 1.0, (20000, 2)) * rng.choice([1e-3, 1.0, 1e3], (20000, 1))
                 ).tolist():
        assert norm_xy(x, y) == pytest.approx(float(np.linalg.norm(np.array([x, y]))),
                                              rel=1e-15)


def _former_track(desired_w, feedforward_w, pose_w, c):
    v_w = feedforward_w.linear + c.position_gain_1_s * (desired_w.position - pose_w.position)
    speed = float(np.linalg.norm(v_w))
    if speed > c.max_speed_m_s:
        v_w *= c.max_speed_m_s / speed
    omega = feedforward_w.omega + c.heading_gain_1_s * wrap_angle(desired_w.theta - pose_w.theta)
    omega = float(min(max(omega, -c.max_yaw_rate_rad_s), c.max_yaw_rate_rad_s))
    return Twist2D(float(v_w[0]), float(v_w[1]), omega).rotated(-pose_w.theta)


def test_track_matches_the_former_array_formula():
    rng = np.random.default_rng(11)
    config = TrackerConfig()
    for _ in range(2000):
        desired, pose = (Pose2D(*rng.uniform([-2.0, -2.0, -4.0], [2.0, 2.0, 4.0]))
                         for _ in range(2))
        feedforward = Twist2D(*rng.normal(0.0, 0.3, 3))
        got, former = (track(desired, feedforward, pose, config),
                       _former_track(desired, feedforward, pose, config))
        assert (got.vx, got.vy, got.omega) == pytest.approx((former.vx, former.vy, former.omega),
                                                            rel=1e-14, abs=1e-15)


def test_controller_cycle_matches_its_steps_in_numpy():
    """One compiled cycle (Eq. 1, Algorithm 1, limit, flip rule; steering loop; clip) against
    the same steps from the public numpy functions and the surface's Python methods."""
    from navstack.controller import ControllerConfig, SwerveController
    from navstack.kinematics import limit_wheel_speeds, select_setpoints

    rng = np.random.default_rng(12)
    config = ControllerConfig()
    comp, surface = config.compensation, _edge_surface()
    controller, steering = SwerveController(G, config, surface), PDSteering(config.steering.pd)
    last = np.zeros(4)
    for _ in range(200):
        pose = Pose2D(*rng.uniform([-1.0, -1.0, -4.0], [1.0, 1.0, 4.0]))
        twist = Twist2D(*rng.normal(0.0, 0.5, 3))
        wheels = WheelStates(rng.uniform(-3.0, 3.0, 4), np.zeros(4))
        nominal = wheel_velocities(twist, G.wheel_xy_m)
        centers_w = pose.transform(G.wheel_xy_m + nominal * comp.lookahead_s)
        dirs = [(math.cos(h), math.sin(h)) for h in (wheels.steer_rad + pose.theta).tolist()]
        v_w = surface.mean_velocities_along(centers_w.tolist(), dirs,
                                            comp.contact_patch_length_m, 1.0 + comp.lookahead_s)
        v_surf = rotate(np.array(v_w), -pose.theta)
        targets = limit_wheel_speeds(nominal - v_surf, G.max_wheel_speed_m_s)
        setpoints = select_setpoints(targets, wheels.steer_rad, last, G.wheel_radius_m,
                                     config.min_wheel_speed_m_s)
        last = setpoints.steer_rad
        rates = np.clip(steering.rate_command(last, wheels.steer_rad, 0.04),
                        -G.max_steer_rate_rad_s, G.max_steer_rate_rad_s)
        cmd = controller.command(1.0, pose, twist, wheels, 0.04)
        for got, expected in ((cmd.surface_velocity_r, v_surf), (cmd.steer_target_rad, last),
                              (cmd.drive_rate_rad_s, setpoints.drive_rate_rad_s),
                              (cmd.steer_rate_rad_s, rates)):
            np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-9)
