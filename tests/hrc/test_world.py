"""The physics world: tyre forces against the surface under each wheel."""

import math

import numpy as np
import pymunk
import pytest

from hrc.world.physics import MovingFloorWorld, WorldConfig, box_inertia_kg_m2, tyre_wrench
from hrc.world.tyres import TyreConfig, tyre_force, tyre_forces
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
    """The wheel encoders draw from the world's generator: a seed fixes every reading (and the
    odometry-like feedback loop built on them), another seed changes them."""
    def run(seed: int) -> tuple[tuple[float, float, float], np.ndarray]:
        world = MovingFloorWorld(WorldConfig(), ROB_AT_WORK_3, _belt_surface(), Pose2D(0, 0, 0),
                                 np.random.default_rng(seed))
        readings = []
        drive = np.full(4, 2.0)
        for _ in range(100):
            wheels = world.measure_wheels()
            readings.append(wheels.drive_rate_rad_s)
            # feed the noisy reading back, so the noise reaches the trajectory too
            world.step(np.full(4, 0.2), drive + 0.5 * (2.0 - wheels.drive_rate_rad_s))
        p = world.pose_w
        return (p.x, p.y, p.theta), np.array(readings)

    pose_a, readings_a = run(7)
    pose_b, readings_b = run(7)
    pose_c, readings_c = run(8)
    assert pose_a == pose_b and np.array_equal(readings_a, readings_b)
    assert not np.array_equal(readings_a, readings_c)
    assert pose_a != pose_c
    # the readings are noisy about the true rate, not constant
    assert 1e-3 < float(np.std(readings_a[50:] - readings_c[50:])) < 0.1


def test_box_inertia_of_rob_at_work_footprint():
    assert box_inertia_kg_m2(120.0, 1.03, 0.57) == pytest.approx(13.86, abs=0.01)


def _two_belts() -> Surface:
    return Surface((Belt(Pose2D(0.0, 0.0, 0.3), 2.0, SpeedSchedule.constant(0.1)),
                    Belt(Pose2D(-1.0, 3.0, -0.2), 1.5, SpeedSchedule.ramp_on(-0.2, 1.0, 2.0),
                         start_m=-3.0, end_m=4.0)))


def _wrench_reference(world: MovingFloorWorld, t: float, steer: list[float],
                      rates: list[float]) -> tuple[list[tuple[float, float]], pymunk.Body]:
    """The module's equations, written out with the surface's and the tyres' own methods, at
    the world body's state: each wheel's force, and a body loaded with them by pymunk."""
    body = world.body
    (x, y), (vx, vy), theta, omega = body.position, body.velocity, body.angle, \
        body.angular_velocity
    points = Pose2D(x, y, theta).transform(ROB_AT_WORK_3.wheel_xy_m).tolist()
    rolling = [(math.cos(theta + psi), math.sin(theta + psi)) for psi in steer]
    tyres = world.config.tyres
    floor = world.surface.mean_velocities_along(points, rolling, tyres.contact_patch_length_m, t)
    load = world.config.robot_mass_kg * world.config.gravity_m_s2 / 4
    loaded, forces = pymunk.Body(1.0, 1.0), []
    loaded.position = (x, y)
    for (px, py), (ux, uy), (floor_x, floor_y), rate in zip(points, rolling, floor, rates,
                                                             strict=True):
        speed = rate * ROB_AT_WORK_3.wheel_radius_m
        force = tyre_force(vx - omega * (py - y) - floor_x - ux * speed,
                           vy + omega * (px - x) - floor_y - uy * speed, load, tyres)
        forces.append(force)
        loaded.apply_force_at_world_point(force, (px, py))
    return forces, loaded


@pytest.mark.parametrize("patch_m", [0.03, 0.0])
def test_tyre_wrench_is_the_law_at_each_contact_point(patch_m):
    config = WorldConfig(tyres=TyreConfig(contact_patch_length_m=patch_m))
    world = MovingFloorWorld(config, ROB_AT_WORK_3, _two_belts(), Pose2D(),
                             np.random.default_rng(0))
    rng = np.random.default_rng(2)
    straddling = 0
    for _ in range(2000):
        world.body.position = (rng.uniform(-5.0, 6.0), rng.uniform(-3.0, 6.0))
        world.body.angle = theta = rng.uniform(-4.0, 4.0)
        world.body.velocity = tuple(rng.normal(0.0, 0.5, 2).tolist())
        world.body.angular_velocity = rng.normal(0.0, 0.5)
        t, states = rng.uniform(0.0, 4.0), rng.normal(0.0, 5.0, (3, 2, 4))  # substep k = 1
        forces, loaded = _wrench_reference(world, t, *states[1].tolist())
        (x, y), (vx, vy) = world.body.position, world.body.velocity
        mean_forces = np.full((4, 2), 3.0)
        force, torque = tyre_wrench(world._tyre_model, t, x, y, theta, vx, vy,
                                    world.body.angular_velocity, states, 1, 0.25, mean_forces)
        np.testing.assert_allclose(mean_forces, 3.0 + 0.25 * np.array(forces), rtol=0.0,
                                   atol=1e-9)                                      # N
        np.testing.assert_allclose(force, tuple(loaded.force), rtol=0.0, atol=1e-9)
        assert torque == pytest.approx(loaded.torque, rel=0.0, abs=1e-9)          # N m
        rolling = np.stack([np.cos(theta + states[1, 0]), np.sin(theta + states[1, 0])], axis=1)
        for belt in world.surface.belts:
            on = belt.fraction_of_segments_on(world.wheel_positions_w(), rolling, 0.03)
            straddling += np.count_nonzero((on > 0.0) & (on < 1.0))
    assert straddling > 40                 # patches across a belt edge (at 3 cm)


def test_a_run_is_the_law_stepped_by_pymunk():
    """The world's steps against the module's equations in plain Python (the tyre forces
    applied with pymunk's apply_force_at_world_point), over belt edges, a ramp and a turn."""
    worlds = [MovingFloorWorld(WorldConfig(dt_s=0.02, substeps=4), ROB_AT_WORK_3, _two_belts(),
                               Pose2D(-0.5, -1.0, 0.4), np.random.default_rng(0))
              for _ in range(2)]
    world, reference = worlds
    sub_dt = 0.005
    for step in range(500):
        steer_cmd, drive_cmd = np.full(4, 0.3 if step < 250 else -0.2), np.full(4, 8.0)
        world.step(steer_cmd, drive_cmd)
        for k, (steer, rates) in enumerate(reference.actuators.step(steer_cmd, drive_cmd, sub_dt,
                                                                     4)):
            _, loaded = _wrench_reference(reference, reference.t_s + k * sub_dt, steer, rates)
            reference.body.force, reference.body.torque = loaded.force, loaded.torque
            reference.space.step(sub_dt)
        reference.t_s += 0.02
    assert world.pose_w.distance_to(reference.pose_w) < 1e-9             # m
    assert abs(world.pose_w.theta - reference.pose_w.theta) < 1e-9      # rad
    assert world.pose_w.distance_to(Pose2D(-0.5, -1.0, 0.4)) > 3.0     # it has gone places


def test_chipmunk_calls_are_pymunks_public_api_bit_for_bit():
    """The world reads and loads its body, and steps its space, through chipmunk's C functions
    (pymunk-internal, see physics.py): the same floats as Body's properties and Space.step,
    with the substep loop written out through the public API."""
    worlds = [MovingFloorWorld(WorldConfig(dt_s=0.005, substeps=4), ROB_AT_WORK_3,
                               _two_belts(), Pose2D(-0.5, -1.0, 0.4), np.random.default_rng(0),
                               initial_twist_w=Twist2D(0.1, -0.2, 0.3))
              for _ in range(2)]
    world, reference = worlds
    body, states, sub_dt = reference.body, reference._wheel_states, 0.005 / 4
    for step in range(600):
        steer_cmd, drive_cmd = np.full(4, 0.4 if step < 300 else -0.3), np.full(4, 9.0)
        world.step(steer_cmd, drive_cmd)
        reference.actuators.advance(steer_cmd, drive_cmd, sub_dt, states)
        mean_forces = np.zeros((4, 2))
        for k in range(4):
            (x, y), (vx, vy) = body.position, body.velocity
            body.force, body.torque = tyre_wrench(
                reference._tyre_model, reference.t_s + k * sub_dt, x, y, body.angle, vx, vy,
                body.angular_velocity, states, k, 0.25, mean_forces)
            reference.space.step(sub_dt)
        reference.t_s += 0.005
        assert world.wheel_forces_w.tolist() == mean_forces.tolist()
    assert (*world.body.position, world.body.angle) == (*body.position, body.angle)
    assert (*world.body.velocity, world.body.angular_velocity) == \
        (*body.velocity, body.angular_velocity)
    assert world.pose_w == Pose2D(*body.position, math.remainder(body.angle, 2 * math.pi))
    assert world.twist_w == Twist2D(*body.velocity, body.angular_velocity)
    assert world.pose_w.distance_to(Pose2D(-0.5, -1.0, 0.4)) > 1.0     # it has gone places
