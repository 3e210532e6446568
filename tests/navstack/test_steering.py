"""Steering loops driving a simulated steering angle (an ideal rate-commanded motor)."""

import math

import numpy as np
import pytest

from navstack.config import ConfigError
from navstack.geometry import wrap_angle
from navstack.steering import (
    PDConfig,
    PDSteering,
    SpringDamperConfig,
    SpringDamperSteering,
    SteeringConfig,
    make_steering_loop,
)

DT = 0.001  # s


def _loops():
    return {
        "pd": make_steering_loop(SteeringConfig(loop="pd")),
        "pd_kd": PDSteering(PDConfig(kp=20.0, kd=0.02)),
        "spring_damper": make_steering_loop(SteeringConfig(loop="spring_damper")),
    }


def _simulate(loop, target_of_t, psi0: np.ndarray, duration_s: float):
    """Integrate psi' = rate command; returns times (n,), angles (n, 4) and targets (n, 4)."""
    loop.reset(psi0)
    psi = np.array(psi0, dtype=float)
    times = np.arange(round(duration_s / DT)) * DT
    angles, targets = np.empty((len(times), len(psi))), np.empty((len(times), len(psi)))
    for i, t in enumerate(times):
        target = target_of_t(t)
        angles[i], targets[i] = psi, target
        psi = psi + loop.rate_command(target, psi, DT) * DT
    return times, angles, targets


def test_loops_by_name_and_their_lags():
    assert isinstance(make_steering_loop(SteeringConfig()), PDSteering)
    spring = make_steering_loop(SteeringConfig(loop="spring_damper"))
    assert isinstance(spring, SpringDamperSteering)
    assert spring.ramp_lag_s == pytest.approx(2.75 / 15.0)
    assert make_steering_loop(SteeringConfig()).ramp_lag_s == pytest.approx(1.0 / 25.0)
    with pytest.raises(ConfigError, match="loop"):
        SteeringConfig(loop="pid")


# 2 % settling time: PD 4 / kp; spring-damper poles at -7.5 and -20 1/s give about 0.58 s
SETTLE_BOUND_S = {"pd": 0.25, "pd_kd": 0.3, "spring_damper": 0.7}


@pytest.mark.parametrize("name", ["pd", "pd_kd", "spring_damper"])
def test_step_response_settles_within_a_few_tenths_of_a_second(name):
    loop = _loops()[name]
    step = np.array([1.0, -0.5, 1.5, 0.2])
    times, angles, _ = _simulate(loop, lambda t: step, np.zeros(4), 1.0)
    error = np.abs(angles - step)
    within = np.all(error < 0.02 * np.abs(step), axis=1)
    settled_at = times[np.argmax(within)]
    assert 0.0 < settled_at < SETTLE_BOUND_S[name], settled_at
    # and it stays there, without more than a few per cent overshoot
    assert within[times >= settled_at].all()
    overshoot = np.max((angles - step) * np.sign(step), axis=0)
    assert np.all(overshoot < 0.05 * np.abs(step))


@pytest.mark.parametrize("name", ["pd", "pd_kd", "spring_damper"])
def test_ramp_is_followed_with_the_documented_lag(name):
    loop = _loops()[name]
    rate = np.array([0.5, -0.5, 1.0, 0.2])  # rad/s
    times, angles, targets = _simulate(loop, lambda t: wrap_angle(rate * t), np.zeros(4), 2.5)
    steady = times > 1.5
    lag_s = wrap_angle(targets[steady] - angles[steady]) / rate
    measured = float(np.mean(lag_s))
    assert np.ptp(lag_s) < 0.02 * loop.ramp_lag_s  # steady: the lag no longer changes
    assert measured == pytest.approx(loop.ramp_lag_s, rel=0.2)


@pytest.mark.parametrize("name", ["pd", "pd_kd", "spring_damper"])
def test_target_across_pi_is_reached_the_short_way(name):
    loop = _loops()[name]
    psi0 = np.full(4, math.pi - 0.05)
    target = np.full(4, -math.pi + 0.05)  # 0.1 rad further counter-clockwise, across pi
    first = loop.rate_command(target, psi0, DT)
    assert np.all(first > 0.0)
    loop = _loops()[name]
    _, angles, _ = _simulate(loop, lambda t: target, psi0, 1.0)
    # never turns back through 0: the angle stays within 0.2 rad of pi
    assert np.all(np.abs(wrap_angle(angles - math.pi)) < 0.2)
    assert np.all(np.abs(wrap_angle(angles[-1] - target)) < 1e-3)
    # and the other way round
    loop = _loops()[name]
    _, angles, _ = _simulate(loop, lambda t: -target, -psi0, 1.0)
    assert np.all(np.abs(wrap_angle(angles - math.pi)) < 0.2)
    assert np.all(np.abs(wrap_angle(angles[-1] + target)) < 1e-3)


def test_spring_damper_step_matches_the_overdamped_second_order_response():
    # m s^2 + d s + k = 0 with k = 15, d = 2.75, m = 0.1: s = -7.5 and -20 1/s
    loop = make_steering_loop(SteeringConfig(loop="spring_damper"))
    step = np.full(4, 0.8)
    times, angles, _ = _simulate(loop, lambda t: step, np.zeros(4), 1.0)
    expected = 1.0 - (20.0 * np.exp(-7.5 * times) - 7.5 * np.exp(-20.0 * times)) / 12.5
    np.testing.assert_allclose(angles[:, 0] / step[0], expected, atol=0.01)


def test_pd_step_is_first_order_with_time_constant_one_over_kp():
    loop = make_steering_loop(SteeringConfig(loop="pd"))
    step = np.full(4, -0.6)
    times, angles, _ = _simulate(loop, lambda t: step, np.zeros(4), 0.3)
    np.testing.assert_allclose(angles[:, 0] / step[0], 1.0 - np.exp(-25.0 * times), atol=0.01)


def test_spring_damper_first_command_follows_the_equation():
    c = SpringDamperConfig()
    loop = SpringDamperSteering(c)
    loop.reset(np.zeros(4))
    error = np.array([0.1, -0.2, 0.0, 0.3])
    rate = loop.rate_command(error, np.zeros(4), 0.01)
    np.testing.assert_allclose(rate, c.spring * error / c.virtual_mass * 0.01)
    rate2 = loop.rate_command(error, np.zeros(4), 0.01)
    expected = rate + (c.spring * error - c.damping * rate) / c.virtual_mass * 0.01
    np.testing.assert_allclose(rate2, expected)


def test_pd_command_follows_the_equation():
    loop = PDSteering(PDConfig(kp=10.0, kd=0.5))
    e0 = np.array([0.1, -0.2, 0.0, 0.3])
    np.testing.assert_allclose(loop.rate_command(e0, np.zeros(4), 0.01), 10.0 * e0)
    e1 = e0 * 0.5
    np.testing.assert_allclose(loop.rate_command(e1, np.zeros(4), 0.01),
                               10.0 * e1 + 0.5 * (e1 - e0) / 0.01)
    loop.reset(np.zeros(4))  # forgets the last error: no derivative kick
    np.testing.assert_allclose(loop.rate_command(e0, np.zeros(4), 0.01), 10.0 * e0)
