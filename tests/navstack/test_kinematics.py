"""Swerve kinematics: Eq. 1, the flip rule and its inverse for odometry."""

import math

import numpy as np
import pytest

from navstack.geometry import Twist2D, wrap_angle
from navstack.kinematics import (
    FLIP_WEIGHT_CURRENT,
    FLIP_WEIGHT_LAST_TARGET,
    TwistFromWheels,
    limit_wheel_speeds,
    select_setpoints,
    wheel_velocities,
    wheel_velocities_from_states,
)
from navstack.robot import ROB_AT_WORK_3, WHEEL_NAMES

G = ROB_AT_WORK_3
R_WHEEL = G.wheel_radius_m


def test_rob_at_work_geometry_is_the_published_one():
    assert WHEEL_NAMES == ("FL", "FR", "BL", "BR")
    np.testing.assert_array_equal(G.wheel_xy_m, [[0.368, 0.184], [0.368, -0.134],
                                                 [-0.368, 0.134], [-0.368, -0.184]])
    assert G.wheel_radius_m == 0.08
    assert G.max_wheel_speed_m_s == pytest.approx(12.3 * 0.08)


def test_eq1_known_values():
    xy = G.wheel_xy_m
    pure_x = wheel_velocities(Twist2D(0.5, 0.0, 0.0), xy)
    np.testing.assert_array_equal(pure_x, np.tile([0.5, 0.0], (4, 1)))
    spin = wheel_velocities(Twist2D(0.0, 0.0, 2.0), xy)
    np.testing.assert_allclose(spin, np.column_stack((-2.0 * xy[:, 1], 2.0 * xy[:, 0])))
    # on a spin every wheel moves perpendicular to its lever arm
    np.testing.assert_allclose(np.sum(spin * xy, axis=1), 0.0, atol=1e-15)


def _random_twists(rng: np.random.Generator, n: int) -> list[Twist2D]:
    return [Twist2D(*rng.uniform([-1.0, -1.0, -2.0], [1.0, 1.0, 2.0])) for _ in range(n)]


def test_round_trip_twist_wheels_setpoints_twist():
    rng = np.random.default_rng(10)
    inverse = TwistFromWheels(G)
    for twist in _random_twists(rng, 500):
        v = wheel_velocities(twist, G.wheel_xy_m)
        assert np.linalg.norm(v, axis=1).min() > 1e-3  # no wheel falls under the stop threshold
        current = rng.uniform(-math.pi, math.pi, 4)
        last = rng.uniform(-math.pi, math.pi, 4)
        sp = select_setpoints(v, current, last, R_WHEEL)
        back = inverse(sp.steer_rad, sp.drive_rate_rad_s)
        np.testing.assert_allclose([back.vx, back.vy, back.omega],
                                   [twist.vx, twist.vy, twist.omega], atol=1e-9)


def test_twist_from_wheels_least_squares_ignores_inconsistent_part():
    # add to one wheel a velocity no rigid twist can produce; the fit changes, but stays the
    # least-squares solution of the stacked Eq. 1
    inverse = TwistFromWheels(G)
    v = wheel_velocities(Twist2D(0.2, -0.1, 0.3), G.wheel_xy_m)
    v[0] += [0.04, 0.0]
    back = inverse(np.arctan2(v[:, 1], v[:, 0]), np.linalg.norm(v, axis=1) / R_WHEEL)
    A = np.array([row for x, y in G.wheel_xy_m for row in ([1, 0, -y], [0, 1, x])], float)
    expected, *_ = np.linalg.lstsq(A, v.reshape(-1), rcond=None)
    np.testing.assert_allclose([back.vx, back.vy, back.omega], expected, atol=1e-12)


def _random_flip_cases(seed: int, n: int):
    """n wheels: velocities (n, 2), current angles and last targets (n,).

    ``select_setpoints`` works wheel by wheel, so thousands of cases go in one call.
    """
    rng = np.random.default_rng(seed)
    speed = rng.uniform(1e-3, 1.0, n)
    heading = rng.uniform(-math.pi, math.pi, n)
    v = np.column_stack((speed * np.cos(heading), speed * np.sin(heading)))
    current = rng.uniform(-3 * math.pi, 3 * math.pi, n)  # also unwrapped angles
    last = rng.uniform(-math.pi, math.pi, n)
    # and some on the boundary: the velocity exactly perpendicular to the current angle
    k = n // 10
    current[:k] = wrap_angle(heading[:k] + rng.choice([-0.5, 0.5], k) * math.pi)
    return v, current, last


def test_flip_rule_never_turns_more_than_a_quarter_turn():
    v, current, last = _random_flip_cases(11, 20000)
    sp = select_setpoints(v, current, last, R_WHEEL)
    turn = np.abs(wrap_angle(sp.steer_rad - current))
    assert turn.max() <= math.pi / 2 + 1e-9


def test_flip_rule_setpoint_reproduces_the_wheel_velocity():
    v, current, last = _random_flip_cases(12, 20000)
    sp = select_setpoints(v, current, last, R_WHEEL)
    assert np.all(sp.steer_rad > -math.pi) and np.all(sp.steer_rad <= math.pi)
    rolled = wheel_velocities_from_states(sp.steer_rad, sp.drive_rate_rad_s, R_WHEEL)
    np.testing.assert_allclose(rolled, v, atol=1e-12)
    np.testing.assert_allclose(np.abs(sp.drive_rate_rad_s) * R_WHEEL, np.linalg.norm(v, axis=1),
                               rtol=1e-12)


def test_flip_rule_picks_the_cheapest_allowed_setpoint():
    v, current, last = _random_flip_cases(13, 20000)
    sp = select_setpoints(v, current, last, R_WHEEL)
    phi = np.arctan2(v[:, 1], v[:, 0])
    candidates = np.stack((phi, wrap_angle(phi + math.pi)))
    turns = np.abs(wrap_angle(candidates - current))
    cost = (FLIP_WEIGHT_CURRENT * turns
            + FLIP_WEIGHT_LAST_TARGET * np.abs(wrap_angle(candidates - last)))
    allowed = turns <= math.pi / 2 + 1e-9
    assert allowed.any(axis=0).all()
    both = allowed.all(axis=0)
    assert both.sum() > 100  # the boundary cases really test the tie-break by cost
    best = np.argmin(np.where(allowed, cost, np.inf), axis=0)
    expected = candidates[best, np.arange(len(phi))]
    np.testing.assert_allclose(wrap_angle(sp.steer_rad - expected), 0.0, atol=1e-12)
    np.testing.assert_array_equal(np.sign(sp.drive_rate_rad_s), np.where(best == 0, 1.0, -1.0))
    # where only one is allowed, it is the one nearer the current angle
    one = ~both
    np.testing.assert_array_equal(best[one], np.argmin(turns[:, one], axis=0))


def _vendor_cost(target: float, current: float, last: float) -> float:
    return (FLIP_WEIGHT_CURRENT * abs(wrap_angle(target - current))
            + FLIP_WEIGHT_LAST_TARGET * abs(wrap_angle(target - last)))


@pytest.mark.parametrize("last", [0.1, -0.3, 0.0, math.pi - 0.1, -math.pi + 0.2, 1.4, -1.7])
def test_flip_rule_uses_the_vendor_cost_when_both_setpoints_are_allowed(last):
    # wheel velocity along +x, wheel steered at +90 deg: both (0, +v) and (pi, -v) need
    # exactly a quarter turn, so the last target decides
    v = np.array([[0.3, 0.0]])
    current = np.array([math.pi / 2])
    sp = select_setpoints(v, current, np.array([last]), R_WHEEL)
    costs = {0.0: _vendor_cost(0.0, math.pi / 2, last),
             math.pi: _vendor_cost(math.pi, math.pi / 2, last)}
    best = min(costs, key=costs.get)
    assert sp.steer_rad[0] == pytest.approx(best, abs=1e-12)
    assert sp.drive_rate_rad_s[0] == pytest.approx((0.3 if best == 0.0 else -0.3) / R_WHEEL)


def test_flip_rule_prefers_the_target_near_the_last_one_among_allowed():
    v = np.tile([0.0, 0.2], (4, 1))           # all wheels asked to move along +y (phi = +90 deg)
    current = np.zeros(4)                     # steered at 0: +90 and -90 both a quarter turn
    last = np.array([1.0, -1.0, 2.0, -2.0])
    sp = select_setpoints(v, current, last, R_WHEEL)
    np.testing.assert_allclose(sp.steer_rad, [math.pi / 2, -math.pi / 2,
                                              math.pi / 2, -math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(sp.drive_rate_rad_s, np.array([1, -1, 1, -1]) * 0.2 / R_WHEEL)


def test_slow_wheels_keep_their_angle_and_drive_the_component_along_it():
    v = np.array([[0.0, 0.0], [5e-5, -5e-5], [0.2, 0.0], [0.0, 0.0]])
    current = np.array([0.3, -1.0, 0.1, 2.0])
    last = np.array([0.25, -1.1, 1.0, 2.2])
    sp = select_setpoints(v, current, last, R_WHEEL, min_speed_m_s=1e-4)
    np.testing.assert_array_equal(sp.steer_rad[[0, 1, 3]], last[[0, 1, 3]])
    np.testing.assert_array_equal(sp.drive_rate_rad_s[[0, 3]], 0.0)
    along = 5e-5 * (np.cos(-1.1) - np.sin(-1.1)) / R_WHEEL      # v . (cos psi, sin psi) / r
    assert sp.drive_rate_rad_s[1] == pytest.approx(along, rel=1e-12)
    assert sp.steer_rad[2] == pytest.approx(0.0)
    assert sp.drive_rate_rad_s[2] == pytest.approx(0.2 / R_WHEEL)


def test_limit_wheel_speeds_scales_uniformly():
    rng = np.random.default_rng(14)
    limit = G.max_wheel_speed_m_s
    for _ in range(200):
        v = rng.normal(0.0, 1.5, (4, 2))
        limited = limit_wheel_speeds(v, limit)
        fastest = np.linalg.norm(v, axis=1).max()
        if fastest <= limit:
            np.testing.assert_array_equal(limited, v)
            continue
        assert np.linalg.norm(limited, axis=1).max() == pytest.approx(limit, rel=1e-12)
        np.testing.assert_allclose(limited * (fastest / limit), v, rtol=1e-12, atol=1e-15)
    # the body twist keeps its direction: Eq. 1 of a scaled twist
    twist = Twist2D(2.0, 1.0, 3.0)
    limited = limit_wheel_speeds(wheel_velocities(twist, G.wheel_xy_m), limit)
    back = TwistFromWheels(G)(np.arctan2(limited[:, 1], limited[:, 0]),
                              np.linalg.norm(limited, axis=1) / R_WHEEL)
    ratio = back.vx / twist.vx
    np.testing.assert_allclose([back.vy / twist.vy, back.omega / twist.omega], ratio, rtol=1e-9)
    assert ratio < 1.0


def test_limit_wheel_speeds_all_zero():
    np.testing.assert_array_equal(limit_wheel_speeds(np.zeros((4, 2)), 1.0), np.zeros((4, 2)))
