"""The physics world: tyre forces against the surface under each wheel."""

import math

import numpy as np
import pymunk
import pytest

from hrc.world.physics import MovingFloorWorld, WorldConfig, box_inertia_kg_m2
from hrc.world.tyres import TyreConfig, tyre_forces
from navstack.geometry import Pose2D, Twist2D
from navstack.robot import ROB_AT_WORK_3
from navstack.surface import Belt, SpeedSchedule, Surface

BELT_SPEED = 0.1


def _belt_surface(speed: float = BELT_SPEED) -> Surface:
    return Surface((Belt(Pose2D(0.0, 0.0, 0.0), 2.0, SpeedSchedule.constant(speed)),))


def _run_locked(surface: Surface, pose: Pose2D, seconds: float) -> MovingFloorWorld:
    world = MovingFloorWorld(WorldConfig(), ROB_AT_WORK_3, surface, pose,
                             np.random.default_rng(0))
    zero = np.zeros(4)
    for _ in range(int(seconds / world.config.dt_s)):
        world.step(zero, zero)
    return world


def test_locked_wheels_on_running_belt_drift_at_belt_speed():
    world = _run_locked(_belt_surface(), Pose2D(0.0, 1.0, 0.3), 2.0)
    vx, vy = world.twist_w.linear
    assert abs(vx - BELT_SPEED) * 1000 < 0.1      # mm/s
    assert abs(vy) * 1000 < 0.1
    assert abs(world.twist_w.omega) < 1e-4
    assert np.linalg.norm(world.wheel_forces_w, axis=1).max() < 0.5


def test_locked_wheels_on_static_floor_stay():
    start = Pose2D(0.0, -2.0, 0.3)
    world = _run_locked(_belt_surface(), start, 2.0)
    assert world.pose_w.distance_to(start) < 1e-9
    assert abs(world.pose_w.theta - start.theta) < 1e-9


def test_straddling_robot_with_locked_wheels_is_dragged_and_loaded():
    world = _run_locked(_belt_surface(), Pose2D(0.0, 0.0, 0.0), 1.0)
    forces = np.linalg.norm(world.wheel_forces_w, axis=1)
    assert 0.02 < world.twist_w.vx < 0.08          # between the two floors' speeds
    assert forces.min() > 20.0                     # every wheel slips and is loaded


def test_moving_robot_decelerates_on_static_floor_with_locked_wheels():
    world = MovingFloorWorld(WorldConfig(), ROB_AT_WORK_3, Surface(), Pose2D(),
                             np.random.default_rng(0), initial_twist_w=Twist2D(0.5, 0.0, 0.0))
    for _ in range(200):
        world.step(np.zeros(4), np.zeros(4))
    assert abs(world.twist_w.vx) < 1e-3
    # friction-limited: a 120 kg base cannot stop faster than mu g
    assert world.pose_w.x > 0.5**2 / (2 * 0.8 * 9.81) - 1e-3


def test_tyre_force_saturates_at_friction_limit():
    config = TyreConfig(slip_stiffness_n_s_m=2500.0, friction_coefficient=0.8)
    slip = np.array([[0.01, 0.0], [1.0, 1.0]])
    forces = tyre_forces(slip, np.array([294.3, 294.3]), config)
    assert forces[0] == pytest.approx([-25.0, 0.0])
    assert np.linalg.norm(forces[1]) == pytest.approx(0.8 * 294.3)
    assert forces[1][0] == pytest.approx(forces[1][1])


def test_world_is_deterministic_for_a_seed():
    def run() -> tuple[float, float, float]:
        world = MovingFloorWorld(WorldConfig(), ROB_AT_WORK_3, _belt_surface(), Pose2D(0, 0, 0),
                                 np.random.default_rng(7))
        for _ in range(100):
            world.step(np.full(4, 0.2), np.full(4, 2.0))
        p = world.pose_w
        return p.x, p.y, p.theta
    assert run() == run()


def test_box_inertia_of_rob_at_work_footprint():
    assert box_inertia_kg_m2(120.0, 1.03, 0.57) == pytest.approx(13.86, abs=0.01)


def test_contact_points_are_the_pose_transform_of_the_wheels_bit_for_bit():
    world = MovingFloorWorld(WorldConfig(), ROB_AT_WORK_3, _belt_surface(), Pose2D(),
                             np.random.default_rng(0))
    for theta in np.random.default_rng(1).uniform(-7.0, 7.0, 200).tolist():
        x, y = 12.3 * theta, -4.5 + theta
        points = [(ax + x, ay + y) for ax, ay in world._arms_w(theta)]   # as _push_body has them
        expected = Pose2D(x, y, theta).transform(ROB_AT_WORK_3.wheel_xy_m)
        assert np.array_equal(np.array(points), expected)


def test_floor_under_the_wheels_is_the_surface_mean_velocity_bit_for_bit():
    """With or without the shortcut for a robot clear of every belt edge."""
    surface = Surface((Belt(Pose2D(0.0, 0.0, 0.3), 2.0, SpeedSchedule.constant(0.1)),
                       Belt(Pose2D(-1.0, 3.0, -0.2), 1.5, SpeedSchedule.ramp_on(-0.2, 1.0, 2.0),
                            start_m=-3.0, end_m=4.0)))
    world = MovingFloorWorld(WorldConfig(), ROB_AT_WORK_3, surface, Pose2D(),
                             np.random.default_rng(0))
    rng = np.random.default_rng(3)
    length = world.config.tyres.contact_patch_length_m
    shortcuts = 0
    for _ in range(3000):
        x, y, theta, t = rng.uniform(-5.0, 6.0), rng.uniform(-3.0, 6.0), rng.uniform(-4.0, 4.0), \
            rng.uniform(0.0, 4.0)
        steer = rng.uniform(-4.0, 4.0, 4).tolist()
        arms = world._arms_w(theta)
        points = [(ax + x, ay + y) for ax, ay in arms]
        roll_dirs = [(math.cos(s + theta), math.sin(s + theta)) for s in steer]
        expected = surface.mean_velocities_along(points, roll_dirs, length, t)
        assert world._floor_velocities(t, theta, x, y, arms, steer) == expected
        shortcuts += surface.belt_under_segments(x, y, world._wheel_reach_m, length) is not None
    assert 1000 < shortcuts < 2900


def test_tyre_forces_load_the_body_as_pymunk_applies_them():
    world = MovingFloorWorld(WorldConfig(), ROB_AT_WORK_3, _belt_surface(), Pose2D(0.7, -1.2, 0.4),
                             np.random.default_rng(0))
    reference = pymunk.Body(1.0, 1.0)
    rng = np.random.default_rng(2)
    for _ in range(50):
        position = tuple(rng.normal(0.0, 2.0, 2).tolist())
        world.body.position = reference.position = position
        world.body.angle = theta = rng.uniform(-4.0, 4.0)
        world.body.velocity = tuple(rng.normal(0.0, 0.5, 2).tolist())
        world.body.angular_velocity = rng.normal(0.0, 0.5)
        steer, rates = rng.uniform(-4.0, 4.0, 4).tolist(), rng.normal(0.0, 5.0, 4).tolist()
        forces = world._push_body(1.0, steer, rates, [(0.0, 0.0)] * 4)   # 0 + F = F
        force, torque = tuple(world.body.force), world.body.torque
        reference.force, reference.torque = (0.0, 0.0), 0.0
        for f, (ax, ay) in zip(forces, world._arms_w(theta), strict=True):
            reference.apply_force_at_world_point(f, (ax + position[0], ay + position[1]))
        assert force == tuple(reference.force)
        assert torque == reference.torque
        sums = world._push_body(1.0, steer, rates, [(1.0, -2.0)] * 4)
        assert sums == [(1.0 + fx, -2.0 + fy) for fx, fy in forces]
