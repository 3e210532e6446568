"""Wheel actuators: the first-order lags and limits of the model, step by step."""

import math

import numpy as np

from hrc.world.actuators import ActuatorConfig, WheelActuators


def _reference_step(psi: float, psi_dot: float, theta_dot: float, rate_cmd: float,
                    drive_cmd: float, config: ActuatorConfig, max_rate: float,
                    dt: float) -> tuple[float, float, float]:
    """One step of the module's law for one wheel, written out."""
    steer_gain = 1.0 - math.exp(-dt / config.steer_time_constant_s)
    drive_gain = 1.0 - math.exp(-dt / config.drive_time_constant_s)
    rate_cmd = min(max(rate_cmd, -max_rate), max_rate)
    psi_dot = psi_dot + (rate_cmd - psi_dot) * steer_gain
    psi = math.pi - (math.pi - (psi + psi_dot * dt)) % (2.0 * math.pi)     # wrap_scalar
    limit = config.max_drive_accel_rad_s2 * dt
    return psi, psi_dot, theta_dot + min(max((drive_cmd - theta_dot) * drive_gain, -limit), limit)


def test_substeps_at_once_follow_the_law_step_by_step():
    config, max_rate, dt = ActuatorConfig(), 6.0, 0.001
    rng = np.random.default_rng(3)
    start = np.array([3.1, -3.1, 0.2, -1.0])
    batched = WheelActuators(config, max_rate, start, np.array([0.0, 1.0, -2.0, 12.0]))
    expected = [(psi, 0.0, rate) for psi, rate in zip(start.tolist(), [0.0, 1.0, -2.0, 12.0],
                                                      strict=True)]
    for _ in range(40):
        steer_cmd, drive_cmd = rng.normal(0.0, 8.0, 4), rng.normal(0.0, 10.0, 4)
        states = batched.step(steer_cmd, drive_cmd, dt, 5)
        for k in range(5):
            expected = [_reference_step(*wheel, u, v, config, max_rate, dt) for wheel, u, v
                        in zip(expected, steer_cmd.tolist(), drive_cmd.tolist(), strict=True)]
            assert states[k] == ([w[0] for w in expected], [w[2] for w in expected])
    assert batched.steer_rad.tolist() == [w[0] for w in expected]
    assert batched.steer_rate_rad_s.tolist() == [w[1] for w in expected]
    assert np.array_equal(batched.drive_rate_rad_s, [w[2] for w in expected])
    assert np.all(np.abs(batched.steer_rad) <= math.pi)


def test_one_command_for_all_wheels():
    actuators = WheelActuators(ActuatorConfig(), 6.0, np.zeros(4), np.zeros(4))
    (steer, drive), = actuators.step(100.0, 100.0, 0.001)
    assert steer == [steer[0]] * 4 and drive == [40.0 * 0.001] * 4     # the limits bind
    assert 0.0 < steer[0] < 6.0 * 0.001


def test_advance_is_step_as_arrays():
    config, rng = ActuatorConfig(), np.random.default_rng(4)
    lists = WheelActuators(config, 6.0, np.full(4, 0.5), np.zeros(4))
    arrays = WheelActuators(config, 6.0, np.full(4, 0.5), np.zeros(4))
    states = np.empty((4, 2, 4))
    for _ in range(10):
        steer_cmd, drive_cmd = rng.normal(0.0, 8.0, 4), rng.normal(0.0, 10.0, 4)
        arrays.advance(steer_cmd, drive_cmd, 0.005, states)
        expected = [(steer, drive) for steer, drive in states.tolist()]
        assert lists.step(steer_cmd, drive_cmd, 0.005, 4) == expected


def _measure_reference(actuators: WheelActuators, rng: np.random.Generator
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The encoders of the module's docstring, with numpy."""
    c = actuators.config
    quantum = 2.0 * math.pi / c.steer_encoder_counts_per_rev
    steer = actuators.steer_rad + rng.normal(0.0, c.steer_encoder_noise_rad, 4)
    steer = np.pi - np.mod(np.pi - np.round(steer / quantum) * quantum, 2.0 * np.pi)
    return steer, actuators.drive_rate_rad_s + rng.normal(0.0, c.drive_encoder_noise_rad_s, 4)


def test_encoders_are_noisy_and_quantised():
    actuators = WheelActuators(ActuatorConfig(), 6.0, np.array([3.14159, -3.14159, 0.2, -1.0]),
                               np.array([0.0, 1.0, -2.0, 12.0]))
    ours, theirs = np.random.default_rng(9), np.random.default_rng(9)
    for _ in range(100):
        readings = actuators.measure(ours)
        steer, rate = _measure_reference(actuators, theirs)
        np.testing.assert_allclose(readings.steer_rad, steer, rtol=0.0, atol=1e-15)
        np.testing.assert_allclose(readings.drive_rate_rad_s, rate, rtol=0.0, atol=1e-15)
        quantum = 2.0 * math.pi / ActuatorConfig().steer_encoder_counts_per_rev
        counts = readings.steer_rad / quantum
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
        assert np.all(np.abs(readings.steer_rad) <= math.pi)
    assert ours.random() == theirs.random()                # the same draws
