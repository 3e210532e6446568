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
    lagged = theta_dot + (drive_cmd - theta_dot) * drive_gain
    limit = config.max_drive_accel_rad_s2 * dt
    return psi, psi_dot, theta_dot + min(max(lagged - theta_dot, -limit), limit)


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
    assert batched.steer == [w[0] for w in expected]
    assert batched.steer_rate == [w[1] for w in expected]
    assert np.array_equal(batched.drive_rate_rad_s, [w[2] for w in expected])
    assert np.all(np.abs(batched.steer_rad) <= math.pi)


def test_one_command_for_all_wheels():
    actuators = WheelActuators(ActuatorConfig(), 6.0, np.zeros(4), np.zeros(4))
    (steer, drive), = actuators.step(100.0, 100.0, 0.001)
    assert steer == [steer[0]] * 4 and drive == [40.0 * 0.001] * 4     # the limits bind
    assert 0.0 < steer[0] < 6.0 * 0.001
