"""Algorithm 1 per wheel, and the wheel-level controller built on it."""

import math

import numpy as np
import pytest

from navstack.compensation import (
    CompensationConfig,
    compensate,
    surface_velocity_at_wheels_r,
)
from navstack.controller import ControllerConfig, SwerveController
from navstack.geometry import Pose2D, Twist2D
from navstack.kinematics import WheelStates, wheel_velocities, wheel_velocities_from_states
from navstack.robot import ROB_AT_WORK_3
from navstack.surface import Belt, SpeedSchedule, Surface

G = ROB_AT_WORK_3
XY = G.wheel_xy_m
BELT_SPEED = 0.0789  # m/s
FL, FR, BL, BR = range(4)
NO_REFINEMENTS = CompensationConfig(lookahead_s=0.0, contact_patch_length_m=0.0)


def _edge_surface(speed: float = BELT_SPEED) -> Surface:
    """A belt running along +x that covers y >= 0 (edge alpha on the x axis), 5 m wide."""
    return Surface((Belt(Pose2D(0.0, 0.0, 0.0), width_m=5.0,
                         speed=SpeedSchedule.constant(speed)),))


def _v_surf_r(pose: Pose2D, config: CompensationConfig, velocities=None, steer=None,
              surface: Surface | None = None) -> np.ndarray:
    velocities = np.zeros((4, 2)) if velocities is None else velocities
    steer = np.zeros(4) if steer is None else steer
    return surface_velocity_at_wheels_r(surface or _edge_surface(), pose, XY, velocities, steer,
                                        0.0, config)


def test_straddling_the_edge_the_left_wheels_see_the_belt():
    # heading 0 at y = 0: FL (y = +0.184) and BL (+0.134) on the belt, FR (-0.134), BR (-0.184) off
    pose = Pose2D(1.0, 0.0, 0.0)
    on = _edge_surface().on_belt(pose.transform(XY))
    np.testing.assert_array_equal(on, [True, False, True, False])
    for config in (NO_REFINEMENTS, CompensationConfig()):
        v = _v_surf_r(pose, config)
        np.testing.assert_allclose(v[[FL, BL]], [[BELT_SPEED, 0.0]] * 2, atol=1e-15)
        np.testing.assert_array_equal(v[[FR, BR]], 0.0)


def test_rotated_robot_sees_the_belt_velocity_rotated_into_r():
    # heading +90 deg at the origin: the front wheels (x_R = +0.368) are at y_W = +0.368
    pose = Pose2D(0.0, 0.0, math.pi / 2)
    v = _v_surf_r(pose, NO_REFINEMENTS)
    # the belt moves along +x_W = -y_R
    np.testing.assert_allclose(v[[FL, FR]], [[0.0, -BELT_SPEED]] * 2, atol=1e-15)
    np.testing.assert_array_equal(v[[BL, BR]], 0.0)
    # any heading, all wheels on a wide belt: R(-theta) v_belt
    wide = Surface((Belt(Pose2D(0.0, -5.0, 0.0), width_m=10.0,
                         speed=SpeedSchedule.constant(BELT_SPEED)),))
    for theta in np.linspace(-math.pi, math.pi, 13):
        v = _v_surf_r(Pose2D(0.3, 0.2, theta), CompensationConfig(), surface=wide)
        expected = BELT_SPEED * np.array([math.cos(theta), -math.sin(theta)])
        np.testing.assert_allclose(v, np.tile(expected, (4, 1)), atol=1e-15)


def test_compensate_subtracts_per_wheel():
    rng = np.random.default_rng(20)
    nominal = rng.normal(size=(4, 2))
    v_surf = rng.normal(size=(4, 2))
    np.testing.assert_array_equal(compensate(nominal, v_surf), nominal - v_surf)
    # relative to the floor plus the floor gives the commanded velocity over ground
    np.testing.assert_allclose(compensate(nominal, v_surf) + v_surf, nominal, atol=1e-15)


def test_lookahead_uses_the_predicted_contact_point():
    # FL 1 cm before the edge (y_W = -0.01), all wheels moving towards the belt at 0.5 m/s
    pose = Pose2D(0.0, -0.184 - 0.01, 0.0)
    velocities = wheel_velocities(Twist2D(0.0, 0.5, 0.0), XY)
    steer = np.full(4, math.pi / 2)
    assert not _edge_surface().on_belt(pose.transform(XY)).any()
    now = _v_surf_r(pose, NO_REFINEMENTS, velocities, steer)
    np.testing.assert_array_equal(now, 0.0)
    # 0.04 s ahead FL is at y = +0.01 (on the belt); BL, at -0.06 + 0.02, is still off
    ahead = _v_surf_r(pose, CompensationConfig(lookahead_s=0.04, contact_patch_length_m=0.0),
                      velocities, steer)
    np.testing.assert_allclose(ahead[FL], [BELT_SPEED, 0.0], atol=1e-15)
    np.testing.assert_array_equal(ahead[[FR, BL, BR]], 0.0)
    # too short a look-ahead: FL reaches only y = -0.005
    short = _v_surf_r(pose, CompensationConfig(lookahead_s=0.01, contact_patch_length_m=0.0),
                      velocities, steer)
    np.testing.assert_array_equal(short, 0.0)


def test_lookahead_evaluates_the_schedule_ahead_in_time():
    surface = Surface((Belt(Pose2D(0.0, -5.0, 0.0), width_m=10.0,
                            speed=SpeedSchedule.ramp_on(0.1, at_s=0.0, ramp_s=1.0)),))
    config = CompensationConfig(lookahead_s=0.2, contact_patch_length_m=0.0)
    v = surface_velocity_at_wheels_r(surface, Pose2D(), XY, np.zeros((4, 2)), np.zeros(4), 0.3,
                                     config)
    np.testing.assert_allclose(v[:, 0], 0.05, atol=1e-15)  # speed at t = 0.5 s


def test_contact_patch_across_the_edge_sees_a_fraction():
    # FL 5 mm onto the belt, steered across the edge, patch 0.03 m: 20 mm of it on the belt
    pose = Pose2D(0.0, -0.184 + 0.005, 0.0)
    config = CompensationConfig(lookahead_s=0.0, contact_patch_length_m=0.03)
    v = _v_surf_r(pose, config, steer=np.full(4, math.pi / 2))
    assert v[FL, 0] == pytest.approx(2.0 / 3.0 * BELT_SPEED, abs=1e-12)
    assert v[FL, 1] == 0.0
    np.testing.assert_array_equal(v[[FR, BL, BR]], 0.0)
    # steered along the edge the whole patch is on the belt
    v = _v_surf_r(pose, config, steer=np.zeros(4))
    assert v[FL, 0] == pytest.approx(BELT_SPEED, abs=1e-15)
    # the patch direction is the steering angle plus the heading: robot turned by 90 deg with
    # the front wheels 5 mm onto the belt; steered at 0 their patches point across the edge
    pose = Pose2D(1.0, -0.368 + 0.005, math.pi / 2)
    v = _v_surf_r(pose, config, steer=np.zeros(4))
    np.testing.assert_allclose(v[[FL, FR]], [[0.0, -2.0 / 3.0 * BELT_SPEED]] * 2, atol=1e-12)
    np.testing.assert_array_equal(v[[BL, BR]], 0.0)
    # steered at 90 deg in R they lie along the edge: the whole patch is on the belt
    v = _v_surf_r(pose, config, steer=np.full(4, math.pi / 2))
    np.testing.assert_allclose(v[[FL, FR]], [[0.0, -BELT_SPEED]] * 2, atol=1e-12)


def _hold_commands(enabled: bool) -> tuple:
    config = ControllerConfig(compensation=CompensationConfig(enabled=enabled))
    controller = SwerveController(G, config, _edge_surface())
    wheels = WheelStates(np.zeros(4), np.zeros(4))
    controller.reset(wheels)
    return controller.command(0.0, Pose2D(1.0, 0.0, 0.0), Twist2D(), wheels, 0.01)


def test_controller_holding_still_on_the_edge_rolls_the_belt_wheels_backwards():
    cmd = _hold_commands(enabled=True)
    expected_rate = BELT_SPEED / G.wheel_radius_m
    assert expected_rate == pytest.approx(0.986, abs=1e-3)
    np.testing.assert_allclose(np.abs(cmd.drive_rate_rad_s[[FL, BL]]), expected_rate, rtol=1e-12)
    np.testing.assert_array_equal(cmd.drive_rate_rad_s[[FR, BR]], 0.0)
    # relative to the floor the belt wheels roll against the belt, so over ground they hold
    rolled = wheel_velocities_from_states(cmd.steer_target_rad, cmd.drive_rate_rad_s,
                                          G.wheel_radius_m)
    np.testing.assert_allclose(rolled[[FL, BL]], [[-BELT_SPEED, 0.0]] * 2, atol=1e-15)
    # steered at 0, they keep their angle (a reversed drive, not a half turn)
    np.testing.assert_allclose(cmd.steer_target_rad, 0.0, atol=1e-15)
    np.testing.assert_allclose(cmd.steer_rate_rad_s, 0.0, atol=1e-15)
    np.testing.assert_allclose(cmd.surface_velocity_r[[FL, BL]], [[BELT_SPEED, 0.0]] * 2)


def test_controller_without_compensation_holds_all_wheels_still():
    cmd = _hold_commands(enabled=False)
    np.testing.assert_array_equal(cmd.drive_rate_rad_s, 0.0)
    np.testing.assert_array_equal(cmd.surface_velocity_r, 0.0)


def test_controller_respects_the_drive_and_steering_rate_limits():
    controller = SwerveController(G, ControllerConfig(), _edge_surface())
    wheels = WheelStates(np.zeros(4), np.zeros(4))
    # 3 m/s sideways: far above 1.2 m/s, and every wheel must steer a quarter turn
    cmd = controller.command(0.0, Pose2D(1.0, 0.0, 0.0), Twist2D(0.0, 3.0, 0.0), wheels, 0.01)
    assert np.max(np.abs(cmd.drive_rate_rad_s)) == pytest.approx(G.max_drive_rate_rad_s)
    np.testing.assert_allclose(np.abs(cmd.steer_target_rad), math.pi / 2, atol=0.05)
    # the PD loop asks 25 * pi / 2 rad/s; the motor limit is 6 rad/s
    np.testing.assert_allclose(np.abs(cmd.steer_rate_rad_s), G.max_steer_rate_rad_s)
