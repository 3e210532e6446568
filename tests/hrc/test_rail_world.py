"""The carriage on its rail: held on the axis, driven by its motor's law, its encoder's noise."""

import math
import pickle

import numpy as np
import pytest

from hrc.world.physics import WorldConfig, box_inertia_kg_m2
from hrc.world.rail import AxisEncoderConfig, RailCarriageWorld, RailWorldConfig
from navstack.config import from_table
from navstack.errors import ConfigError
from navstack.geometry import wrap_scalar
from navstack.rail import RailAxis, RailController, RailControllerConfig
from navstack.robot import ROB_AT_WORK_3

AXIS = RailAxis((1.0, 2.0), (4.0, 6.0))          # 5 m at 53 deg; the carriage along it
CONTROL_DT = 0.01                                 # 100 Hz, as the closed loop
STEPS_PER_CYCLE = 2                               # of the world's 5 ms


def _world(s_m: float = 2.5, seed: int = 0, config: RailWorldConfig | None = None,
           axis: RailAxis = AXIS) -> RailCarriageWorld:
    return RailCarriageWorld(config or RailWorldConfig(), ROB_AT_WORK_3, axis, s_m,
                             np.random.default_rng(seed))


def _offsets(world: RailCarriageWorld) -> tuple[float, float, float]:
    """(s, r) of the true centre, and the heading error (rad)."""
    pose = world.pose_w
    s, r = world.axis.local_coordinates(pose.position)
    return s, r, wrap_scalar(pose.theta - world.axis.carriage_heading_rad)


def _pushes(rng: np.random.Generator, axis: RailAxis) -> tuple[tuple[float, float], float]:
    """A lateral push of up to 5 kN either way and a torque of up to 2 kN m."""
    nx, ny = axis.normal_w
    lateral = rng.uniform(-5000.0, 5000.0)
    return (lateral * nx, lateral * ny), rng.uniform(-2000.0, 2000.0)


def _back_and_forth(rng: np.random.Generator, seconds: float) -> list[tuple[int, float]]:
    """(world steps, speed) segments of alternating sign, 0.3 - 1.5 m/s for 1 - 5 s."""
    segments, total, sign = [], 0, 1.0
    while total < seconds / 0.005:
        steps = int(rng.uniform(1.0, 5.0) / 0.005)
        segments.append((steps, sign * rng.uniform(0.3, 1.5)))
        total, sign = total + steps, -sign
    return segments


def test_the_carriage_never_leaves_its_axis_when_pushed_and_slammed_into_its_ends():
    """Raw motor commands (no controller) for 60 s, up to 1.5 m/s into the end stops, and
    large lateral pushes and torques every step."""
    world, rng = _world(), np.random.default_rng(1)
    worst_r = worst_heading = 0.0
    low = high = 2.5
    for steps, speed in _back_and_forth(rng, 60.0):
        for _ in range(steps):
            world.step(speed, *_pushes(rng, AXIS))
            s, r, heading = _offsets(world)
            worst_r, worst_heading = max(worst_r, abs(r)), max(worst_heading, abs(heading))
            low, high = min(low, s), max(high, s)
    assert world.t_s >= 60.0
    assert worst_r < 1e-3 and worst_heading < 1e-3             # measured: ~4e-14 m, 0 rad
    # an end stop catches the carriage within one substep's travel (<= 1.5 mm at 1.5 m/s)
    impact_m = 1.5 * world.config.dt_s / world.config.substeps
    assert -impact_m < low < 0.0 and AXIS.length_m < high < AXIS.length_m + impact_m
    assert abs(world.twist_w.omega) < 1e-9


def test_an_end_stop_pushes_a_carriage_driven_into_it_back_to_the_end():
    world = _world(4.0)
    overshoot = []
    for _ in range(round(2.0 / 0.005)):
        world.step(1.2)
        overshoot.append(world.s_m - AXIS.length_m)
    assert 0.0 < max(overshoot) < 1.2 * 0.001               # measured: 0.8 mm at impact
    assert abs(overshoot[-1]) < 1e-5 and abs(world.speed_m_s) < 1e-4   # held at the end
    assert world.motor_force_n == pytest.approx(120.0 * 3.2)           # pressing at m a


def test_under_its_controller_the_carriage_never_reaches_the_end_stops():
    world, rng = _world(), np.random.default_rng(2)
    config = RailControllerConfig()
    controller = RailController(AXIS, config)
    low = high = 2.5
    for steps, speed in _back_and_forth(rng, 60.0):
        for k in range(steps):
            if k % STEPS_PER_CYCLE == 0:
                command = controller.command_speed(world.measure_axis().s_m, speed, CONTROL_DT)
            world.step(command.speed_m_s, *_pushes(rng, AXIS))
            low, high = min(low, world.s_m), max(high, world.s_m)
            assert abs(world.speed_m_s) <= config.max_speed_m_s + 1e-12
    c = config.end_clearance_m
    assert c - 1e-3 < low < c + 1e-3 and AXIS.length_m - c - 1e-3 < high < AXIS.length_m - c + 1e-3


def test_the_motor_follows_the_drive_law_substep_by_substep():
    config = RailWorldConfig()
    world, h = _world(1.0, config=config), config.dt_s / config.substeps
    g = 1.0 - math.exp(-h / config.motor.time_constant_s)
    a = config.motor.max_accel_m_s2
    assert (a, config.motor.time_constant_s) == pytest.approx((3.2, 0.02))  # the wheel drives'
    v = 0.0
    for command in [1.2] * 100 + [-0.3] * 60 + [0.5] * 40:
        for _ in range(config.substeps):
            v += min(max((command - v) * g, -a * h), a * h)
        world.step(command)
        assert world.speed_m_s == pytest.approx(v, abs=1e-12)
        assert abs(world.motor_force_n) <= config.carriage_mass_kg * a + 1e-9


def test_a_speed_step_takes_the_time_the_acceleration_limit_implies_plus_the_lag():
    config = RailWorldConfig()
    world = _world(0.5, config=config)
    speeds = []
    for _ in range(200):
        world.step(1.2)
        speeds.append(world.speed_m_s)
    speeds = np.array(speeds)
    t95 = (np.flatnonzero(speeds >= 0.95 * 1.2)[0] + 1) * config.dt_s
    a, tau = config.motor.max_accel_m_s2, config.motor.time_constant_s
    assert 0.95 * 1.2 / a - config.dt_s <= t95 <= 0.95 * 1.2 / a + 3 * tau   # 0.36 s
    assert speeds.max() <= 1.2 + 1e-12


def test_through_its_controller_a_step_ramps_at_0_5_m_s2_and_stops_before_the_end():
    """Full speed along a 5 m rail from s = 0.5 m: the controller's ramp, then braking at
    the end; the carriage stops within 1 cm of it, never touching the end stop."""
    world = _world(0.5)
    controller = RailController(AXIS, RailControllerConfig())
    speeds, positions = [], []
    for k in range(round(12.0 / 0.005)):
        if k % STEPS_PER_CYCLE == 0:
            command = controller.command_speed(world.measure_axis().s_m, 1.2, CONTROL_DT)
        world.step(command.speed_m_s)
        speeds.append(world.speed_m_s)
        positions.append(world.s_m)
    speeds = np.array(speeds)
    t95 = (np.flatnonzero(speeds >= 0.95 * 1.2)[0] + 1) * 0.005
    lag = 0.02 + 2 * CONTROL_DT                       # the motor's tau and a cycle's hold
    assert 0.95 * 1.2 / 0.5 <= t95 <= 0.95 * 1.2 / 0.5 + lag     # 2.28 s
    assert speeds.max() <= 1.2 + 1e-12
    room = AXIS.length_m - positions[-1]
    assert 0.004 < room < 0.01 and abs(speeds[-1]) < 1e-6        # measured: ~5 mm, at rest
    assert max(positions) < AXIS.length_m - 0.004


def test_an_axial_push_makes_the_standing_carriage_creep_as_a_damper():
    config = RailWorldConfig()
    world = _world(1.0, config=config)
    h = config.dt_s / config.substeps
    g = 1.0 - math.exp(-h / config.motor.time_constant_s)
    ux, uy = AXIS.direction_w
    for _ in range(400):
        world.step(0.0, (200.0 * ux, 200.0 * uy))
    creep = 200.0 * h / (config.carriage_mass_kg * g)           # F h / (m g): 34 mm/s
    assert world.speed_m_s == pytest.approx(creep, rel=1e-3)
    assert world.motor_force_n == pytest.approx(-200.0, rel=1e-3)


def test_the_carriage_has_rob_at_work_3_s_mass_and_footprint():
    world = _world()
    assert world.body.mass == WorldConfig().robot_mass_kg == 120.0
    assert world.body.moment == pytest.approx(box_inertia_kg_m2(120.0, 1.03, 0.57))
    corners = world.footprint_w()
    s, r = AXIS.local_coordinates(corners)
    assert sorted(np.round(np.abs(s - 2.5), 9)) == [0.515] * 4
    assert sorted(np.round(np.abs(r), 9)) == [0.285] * 4


def test_the_world_reads_its_body_as_pymunk_s_public_api_does():
    world = _world()
    for _ in range(50):
        world.step(0.7, (100.0, -300.0), 40.0)
    pose, twist, body = world.pose_w, world.twist_w, world.body
    assert (pose.x, pose.y, pose.theta) == (body.position.x, body.position.y, body.angle)
    assert (twist.vx, twist.vy, twist.omega) == (*body.velocity, body.angular_velocity)


def test_a_pickled_world_continues_bit_for_bit():
    world = _world(seed=5)
    for _ in range(100):
        world.step(0.9, (0.0, 2000.0), 300.0)
    twin = pickle.loads(pickle.dumps(world))
    for _ in range(300):
        world.step(-0.4, (500.0, 0.0))
        twin.step(-0.4, (500.0, 0.0))
    assert (world.pose_w, world.twist_w, world.t_s) == (twin.pose_w, twin.twist_w, twin.t_s)
    assert world.measure_axis() == twin.measure_axis()


def test_a_config_from_a_file_is_strict_and_names_the_dotted_key():
    config = from_table(RailWorldConfig, {"motor": {"time_constant_s": 0.05}}, "rail.toml")
    assert config.motor.time_constant_s == 0.05 and config.dt_s == WorldConfig().dt_s
    with pytest.raises(ConfigError, match=r"^rail.toml: motor.max_accel_m_s2: expected .*<= 80"):
        from_table(RailWorldConfig, {"motor": {"max_accel_m_s2": 100.0}}, "rail.toml")
    with pytest.raises(ConfigError, match=r"^rail.toml: unknown key 'encoder.counts'"):
        from_table(RailWorldConfig, {"encoder": {"counts": 4096}}, "rail.toml")


def test_a_start_off_the_rail_is_refused():
    with pytest.raises(ValueError, match=r"initial_s_m: expected a position on the rail 'rail' "
                                         r"in \[0, 5\] m, got 5.1"):
        _world(5.1)


# --------------------------------------------------------------------------- encoder


def _readings(config: AxisEncoderConfig, count: int = 20000, seed: int = 7
              ) -> tuple[RailCarriageWorld, np.ndarray]:
    world = _world(2.5, seed, RailWorldConfig(encoder=config))
    for _ in range(100):
        world.step(0.6)                       # moving at 0.6 m/s, then frozen in time
    return world, np.array([(r.s_m, r.speed_m_s) for r in
                            (world.measure_axis() for _ in range(count))])


@pytest.mark.parametrize("encoder", [
    AxisEncoderConfig(),                                                   # 31 um, 40 um
    AxisEncoderConfig(quantum_m=0.001, position_noise_m=0.001),            # coarse
    AxisEncoderConfig(quantum_m=0.0, position_noise_m=0.0003, speed_noise_m_s=0.002),
], ids=["default", "coarse", "unquantised"])
def test_encoder_noise_matches_its_config(encoder):
    world, readings = _readings(encoder)
    s, v, n = readings[:, 0], readings[:, 1], len(readings)
    q, sigma_s, sigma_v = encoder.quantum_m, encoder.position_noise_m, encoder.speed_noise_m_s
    spread = math.sqrt(sigma_s**2 + q**2 / 12)       # noise plus the rounding (Sheppard)
    assert abs(s.mean() - world.s_m) < 4 * spread / math.sqrt(n)
    assert s.std() == pytest.approx(spread, rel=0.03)
    assert abs(v.mean() - world.speed_m_s) < 4 * sigma_v / math.sqrt(n)
    assert v.std() == pytest.approx(sigma_v, rel=0.03)
    if q > 0:
        assert np.abs(s / q - np.rint(s / q)).max() < 1e-6               # whole counts
    else:
        assert len(np.unique(s)) == n


def test_the_default_encoder_is_a_16384_count_encoder_on_a_0_08_m_pinion():
    encoder = AxisEncoderConfig()
    assert encoder.quantum_m == pytest.approx(2 * math.pi * 0.08 / 16384)     # 30.7 um
    assert (encoder.position_noise_m, encoder.speed_noise_m_s) == pytest.approx((4e-5, 4e-4))


def test_readings_are_fixed_by_the_seed():
    def readings(seed: int) -> list[tuple[float, float]]:
        world = _world(seed=seed)
        out = []
        for _ in range(20):
            world.step(0.5)
            reading = world.measure_axis()
            out.append((reading.s_m, reading.speed_m_s))
        return out

    assert readings(3) == readings(3) and readings(3) != readings(4)
