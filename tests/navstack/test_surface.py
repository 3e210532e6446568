"""Belts, speed schedules and the surface velocity field."""

import itertools
import math

import numpy as np
import pytest

from navstack.errors import ConfigError
from navstack.geometry import Pose2D
from navstack.surface import (
    Belt,
    SpeedChange,
    SpeedSchedule,
    Surface,
    belt_velocities,
    segment_velocity,
)

BELT_SPEED = 0.0789  # m/s, the factory's belt (DESIGN.md section 3)


def test_constant_schedule():
    schedule = SpeedSchedule.constant(BELT_SPEED)
    for t in (-10.0, 0.0, 3.3, 1e4):
        assert schedule.speed_at(t) == BELT_SPEED


def test_ramp_on_values():
    schedule = SpeedSchedule.ramp_on(0.1, at_s=2.0, ramp_s=3.0)
    assert schedule.speed_at(0.0) == 0.0
    assert schedule.speed_at(2.0) == 0.0
    assert schedule.speed_at(3.5) == pytest.approx(0.05, abs=1e-15)  # middle of the ramp: half
    assert schedule.speed_at(2.75) == pytest.approx(0.025, abs=1e-15)
    assert schedule.speed_at(5.0) == pytest.approx(0.1, abs=1e-15)
    assert schedule.speed_at(100.0) == pytest.approx(0.1, abs=1e-15)


def test_ramp_on_at_zero_without_ramp_is_running():
    schedule = SpeedSchedule.ramp_on(0.1, at_s=0.0, ramp_s=0.0)
    assert schedule.speed_at(-1.0) == 0.1
    assert schedule.speed_at(0.0) == 0.1


def test_stop_and_restart_values():
    schedule = SpeedSchedule.stop_and_restart(0.08, stop_at_s=10.0, restart_at_s=20.0,
                                              stop_ramp_s=0.5, start_ramp_s=3.0)
    expected = {0.0: 0.08, 9.99: 0.08, 10.0: 0.08, 10.25: 0.04, 10.5: 0.0, 15.0: 0.0,
                20.0: 0.0, 21.5: 0.04, 22.25: 0.06, 23.0: 0.08, 60.0: 0.08}
    for t, v in expected.items():
        assert schedule.speed_at(t) == pytest.approx(v, abs=1e-12), t


def test_reversed_negates_every_speed():
    schedule = SpeedSchedule.stop_and_restart(0.08, stop_at_s=1.0, restart_at_s=4.0)
    back = schedule.reversed()
    for t in np.linspace(-1.0, 10.0, 111):
        assert back.speed_at(t) == pytest.approx(-schedule.speed_at(t), abs=1e-15)
    assert back.reversed() == schedule


def test_overlapping_ramps_are_rejected():
    with pytest.raises(ConfigError, match="before the ramp"):
        SpeedSchedule.stop_and_restart(0.08, stop_at_s=10.0, restart_at_s=10.2, stop_ramp_s=0.5)
    with pytest.raises(ConfigError):
        SpeedSchedule(0.0, (SpeedChange(5.0, 0.1, 1.0), SpeedChange(2.0, 0.0)))  # out of order
    # back-to-back is fine
    ok = SpeedSchedule(0.0, (SpeedChange(1.0, 0.1, 1.0), SpeedChange(2.0, 0.0, 1.0)))
    assert ok.speed_at(2.5) == pytest.approx(0.05)


@pytest.mark.parametrize("changes", [(SpeedChange(1.0, 0.1, -1.0),),
                                     (SpeedChange(math.nan, 0.1, 1.0),),
                                     (SpeedChange(1.0, math.inf, 1.0),)])
def test_bad_schedules_are_rejected(changes):
    with pytest.raises(ConfigError):
        SpeedSchedule(0.0, changes)


def test_bad_belts_are_rejected():
    with pytest.raises(ConfigError, match="width_m"):
        Belt(Pose2D(), width_m=0.0)
    with pytest.raises(ConfigError):
        Belt(Pose2D(), width_m=1.0, start_m=2.0, end_m=1.0)


def _rotated_belt() -> Belt:
    return Belt(Pose2D(1.0, 2.0, math.radians(30.0)), width_m=0.5, start_m=0.0, end_m=3.0)


def test_belt_contains_in_rotated_frame():
    belt = _rotated_belt()
    eps = 1e-9
    # (x_B, y_B) -> expected
    cases = [
        ((1.5, 0.25), True),       # middle
        ((0.0, 0.0), True),        # the frame origin: on alpha, at start
        ((eps, eps), True),
        ((1.5, eps), True), ((1.5, 0.5 - eps), True),
        ((eps, 0.25), True), ((3.0 - eps, 0.25), True),
        ((1.5, -eps), False), ((1.5, 0.5 + eps), False),   # across alpha / beta
        ((-eps, 0.25), False), ((3.0 + eps, 0.25), False),  # before start / after end
        ((1.5, -0.25), False), ((1.5, 1.0), False), ((-1.0, 0.25), False),
    ]
    points_b = np.array([p for p, _ in cases])
    expected = np.array([e for _, e in cases])
    points_w = belt.frame_w.transform(points_b)
    np.testing.assert_array_equal(belt.contains(points_w), expected)
    # shape (...) for input (..., 2)
    assert belt.contains(points_w.reshape(2, 7, 2)).shape == (2, 7)
    np.testing.assert_allclose(belt.to_belt_frame(points_w), points_b, atol=1e-12)
    x_b = [belt.x_b_m(x, y) for x, y in points_w.tolist()]      # one point, plain floats
    np.testing.assert_allclose(x_b, points_b[:, 0], atol=1e-12)


def test_belt_contains_is_closed_at_edges():
    belt = Belt(Pose2D(0.0, 0.0, 0.0), width_m=0.5, start_m=-1.0, end_m=1.0)
    on_edges = np.array([[0.0, 0.0], [0.0, 0.5], [-1.0, 0.2], [1.0, 0.2]])
    assert belt.contains(on_edges).all()


def test_belt_velocity_and_edges():
    belt = Belt(Pose2D(1.0, 2.0, math.pi / 2), width_m=0.5,
                speed=SpeedSchedule.constant(BELT_SPEED))
    np.testing.assert_allclose(belt.velocity_w(0.0), [0.0, BELT_SPEED], atol=1e-15)
    (pa, da), (pb, db) = belt.edge_lines_w()
    np.testing.assert_allclose(pa, [1.0, 2.0])
    np.testing.assert_allclose(pb, [0.5, 2.0], atol=1e-15)  # beta is 0.5 m to the left of x_B
    np.testing.assert_allclose(da, db)


def _edge_surface(speed: float = BELT_SPEED) -> Surface:
    """A belt along +x covering 0 <= y <= 4 m."""
    return Surface((Belt(Pose2D(-10.0, 0.0, 0.0), width_m=4.0, start_m=0.0, end_m=20.0,
                         speed=SpeedSchedule.constant(speed)),))


def test_velocity_at_on_and_off_the_belt():
    surface = _edge_surface()
    points = np.array([[[0.0, 1.0], [0.0, -1.0], [0.0, 5.0]],
                       [[-20.0, 1.0], [3.0, 0.001], [3.0, -0.001]]])
    velocity = surface.velocity_at(points, t_s=0.0)
    assert velocity.shape == (2, 3, 2)
    expected = np.zeros((2, 3, 2))
    expected[0, 0] = expected[1, 1] = [BELT_SPEED, 0.0]
    np.testing.assert_array_equal(velocity, expected)
    np.testing.assert_array_equal(surface.on_belt(points), velocity[..., 0] > 0)
    # a single point gives shape (2,)
    assert surface.velocity_at([0.0, 1.0], 0.0).shape == (2,)
    assert surface.belt_at([0.0, 1.0]) is surface.belts[0]
    assert surface.belt_at([0.0, -1.0]) is None


def test_velocity_follows_the_schedule():
    belt = Belt(Pose2D(), width_m=1.0, speed=SpeedSchedule.ramp_on(0.1, at_s=1.0, ramp_s=2.0))
    surface = Surface((belt,))
    assert surface.velocity_at([[0.0, 0.5]], 0.5)[0, 0] == 0.0
    assert surface.velocity_at([[0.0, 0.5]], 2.0)[0, 0] == pytest.approx(0.05)


def test_mean_velocity_straddling_the_edge_is_the_on_belt_fraction():
    # patch of 0.04 m across the edge y = 0, centred 0.01 m inside: 0.03 m of it on the belt
    surface = _edge_surface()
    for direction in ([0.0, 1.0], [0.0, -1.0]):
        mean = surface.mean_velocity_along(np.array([[2.0, 0.01]]), np.array([direction]),
                                           length_m=0.04, t_s=0.0)
        assert mean.shape == (1, 2)
        np.testing.assert_allclose(mean[0], [0.75 * BELT_SPEED, 0.0], atol=1e-15)


def test_mean_velocity_changes_linearly_as_the_patch_crosses_the_edge():
    surface = _edge_surface()
    length = 0.04
    offsets = np.linspace(-0.03, 0.03, 61)  # patch centre relative to the edge y = 0
    centres = np.column_stack((np.full_like(offsets, 2.0), offsets))
    across = np.tile([0.0, 1.0], (len(offsets), 1))
    mean = surface.mean_velocity_along(centres, across, length, 0.0)
    expected = np.clip((offsets + 0.5 * length) / length, 0.0, 1.0) * BELT_SPEED
    np.testing.assert_allclose(mean[:, 0], expected, atol=1e-15)
    np.testing.assert_array_equal(mean[:, 1], 0.0)
    # a patch at 30 deg to the edge spans only L sin(30 deg) = 0.02 m across it
    tilted = np.tile([math.cos(math.radians(30)), math.sin(math.radians(30))], (len(offsets), 1))
    mean = surface.mean_velocity_along(centres, tilted, length, 0.0)
    expected = np.clip((offsets + 0.01) / 0.02, 0.0, 1.0) * BELT_SPEED
    np.testing.assert_allclose(mean[:, 0], expected, atol=1e-12)


def test_exact_fraction_matches_dense_sampling():
    # a rotated, finite belt; random patches, many crossing an edge or an end
    rng = np.random.default_rng(5)
    belt = Belt(Pose2D(0.3, -0.2, 0.9), width_m=0.5, start_m=0.0, end_m=1.0)
    n, length, samples = 400, 0.2, 20001
    centres_b = np.column_stack((rng.uniform(-0.2, 1.2, n), rng.uniform(-0.2, 0.7, n)))
    centres = belt.frame_w.transform(centres_b)
    angles = rng.uniform(-math.pi, math.pi, n)
    angles[:20] = 0.9  # along the edges
    directions = np.column_stack((np.cos(angles), np.sin(angles)))
    exact = belt.fraction_of_segments_on(centres, directions, length)
    s = np.linspace(-0.5, 0.5, samples) * length
    points = centres[:, None, :] + s[None, :, None] * directions[:, None, :]
    sampled = belt.contains(points).mean(axis=1)
    straddling = (exact > 0.0) & (exact < 1.0)
    assert straddling.sum() > 50
    # each sample stands for 1/(samples - 1) of the patch
    np.testing.assert_allclose(exact, sampled, atol=2.0 / (samples - 1))


def test_mean_velocity_sums_disjoint_belts():
    # two belts meeting at y = 0, running opposite ways: a patch centred on the seam sees zero
    up = Belt(Pose2D(0.0, 0.0, 0.0), width_m=1.0, speed=SpeedSchedule.constant(0.1))
    down = Belt(Pose2D(0.0, 0.0, math.pi), width_m=1.0, speed=SpeedSchedule.constant(0.1))
    surface = Surface((up, down))
    np.testing.assert_array_equal(surface.belt_index_at([[0.0, 0.5], [0.0, -0.5], [0.0, 2.0]]),
                                  [0, 1, -1])
    mean = surface.mean_velocity_along(np.array([[0.0, 0.0], [0.0, 0.005]]),
                                       np.array([[0.0, 1.0], [0.0, 1.0]]), 0.02, 0.0)
    np.testing.assert_allclose(mean, [[0.0, 0.0], [0.05, 0.0]], atol=1e-15)


def test_mean_velocity_patch_along_the_edge_or_zero_length():
    surface = _edge_surface()
    centres = np.array([[2.0, 0.005], [2.0, -0.005], [2.0, 0.0]])
    along = np.tile([1.0, 0.0], (3, 1))
    mean = surface.mean_velocity_along(centres, along, 0.04, 0.0)
    np.testing.assert_allclose(mean, [[BELT_SPEED, 0.0], [0.0, 0.0], [BELT_SPEED, 0.0]])
    point = surface.mean_velocity_along(centres, along, 0.0, 0.0)
    np.testing.assert_allclose(point, [[BELT_SPEED, 0.0], [0.0, 0.0], [BELT_SPEED, 0.0]])
    # across the start of a finite belt (x_B = 0 at x_W = -10): half of it
    start = surface.mean_velocity_along(np.array([[-10.0, 1.0]]), np.array([[1.0, 0.0]]), 0.04,
                                        0.0)
    np.testing.assert_allclose(start, [[0.5 * BELT_SPEED, 0.0]], atol=1e-15)


@pytest.mark.parametrize("schedule", [
    SpeedSchedule.constant(0.1),
    SpeedSchedule.ramp_on(0.0789, at_s=1.0, ramp_s=2.0),
    SpeedSchedule.stop_and_restart(0.1, 2.0, 5.0, stop_ramp_s=0.5, start_ramp_s=3.0).reversed(),
    SpeedSchedule.stop(0.1, 3.0, stop_ramp_s=0.0),
])
def test_distance_at_is_the_integral_of_speed(schedule):
    t = np.linspace(0.0, 12.0, 24001)
    v = np.array([schedule.speed_at(x) for x in t])
    numeric = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    for k in range(0, len(t), 1000):
        assert schedule.distance_at(float(t[k])) == pytest.approx(numeric[k], abs=1e-4)


def _speed_at_reference(schedule: SpeedSchedule, t_s: float) -> float:
    """The speed profile as a linear scan over the knots."""
    knots = schedule._knots
    if not knots or t_s < knots[0][0]:
        return schedule.initial_speed_m_s
    for (t0, v0), (t1, v1) in itertools.pairwise(knots):
        if t0 <= t_s < t1:
            return v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)
    return knots[-1][1]


def test_speed_at_bisection_equals_the_scan_bit_for_bit():
    rng = np.random.default_rng(7)
    for _ in range(200):
        t, changes = rng.uniform(-2.0, 2.0), []
        for _ in range(int(rng.integers(0, 6))):
            ramp = float(rng.choice([0.0, rng.uniform(0.0, 2.0)]))
            changes.append(SpeedChange(t, float(rng.uniform(-0.1, 0.1)), ramp))
            t += ramp + float(rng.choice([0.0, rng.uniform(0.0, 3.0)]))    # back to back, too
        schedule = SpeedSchedule(float(rng.uniform(-0.1, 0.1)), tuple(changes))
        times = [*rng.uniform(-3.0, t + 1.0, 50).tolist(), *[k for k, _ in schedule._knots],
                 math.nan]
        for time in times:
            expected = _speed_at_reference(schedule, time)
            assert schedule.speed_at(time) == expected or math.isnan(expected)


@pytest.mark.parametrize("length_m", [0.0, 0.03, 0.4])
def test_the_kernels_on_belt_arrays_give_the_methods_floats(length_m):
    """belt_velocities and segment_velocity (the world's substep kernel reads the belts as
    arrays) against velocity_w, mean_velocities_along and velocities_at."""
    surface = Surface((Belt(Pose2D(0.0, 0.0, 0.3), 2.0, SpeedSchedule.constant(0.1)),
                       Belt(Pose2D(0.0, 2.0, 0.3), 1.5, SpeedSchedule.constant(-0.05)),  # adjacent
                       Belt(Pose2D(-1.0, 5.0, -1.2), 2.5, SpeedSchedule.ramp_on(0.2, 1.0, 2.0),
                            start_m=-3.0, end_m=4.0),
                       Belt(Pose2D(3.0, -2.0, 2.0), 1, SpeedSchedule.stop_and_restart(
                           0.08, 0.5, 2.0, 0.5, 1.0).reversed())))
    arrays = surface.belt_arrays
    rng = np.random.default_rng(8)
    for _ in range(2000):
        x, y, heading = rng.uniform(-5.0, 5.0), rng.uniform(-4.0, 8.0), rng.uniform(-4.0, 4.0)
        t = float(rng.choice([rng.uniform(-1.0, 4.0), 0.5, 1.0, 2.0, 3.0]))
        velocities = belt_velocities(*arrays, t)
        assert velocities.tolist() == [list(belt.velocity_w(t)) for belt in surface.belts]
        direction = (math.cos(heading), math.sin(heading))
        expected, = surface.mean_velocities_along([(x, y)], [direction], length_m, t)
        assert segment_velocity(arrays.strips, velocities, x, y, *direction,
                                length_m) == expected
    assert Surface().belt_arrays.strips.shape == (0, 10)
    assert segment_velocity(Surface().belt_arrays.strips, np.zeros((0, 2)), 0.0, 0.0, 1.0, 0.0,
                            length_m) == (0.0, 0.0)


def test_belt_arrays_rows_and_knot_padding():
    ramp = SpeedSchedule.ramp_on(0.2, 1.0, 2.0)
    surface = Surface((Belt(Pose2D(1.0, 2.0, 0.3), 2.0, SpeedSchedule.constant(0.1)),
                       Belt(Pose2D(-1.0, 5.0, -1.2), 2.5, ramp, start_m=-3.0, end_m=4.0)))
    strips, knots = surface.belt_arrays
    for row, belt in zip(strips.tolist(), surface.belts, strict=True):
        assert row == [*belt._strip_floats, *belt._cos_sin, belt.speed.initial_speed_m_s]
    assert knots.shape == (2, 2, 2)
    assert knots[0].tolist() == [[math.inf, 0.1]] * 2         # no knots: padding at v_0
    assert knots[1].tolist() == [list(k) for k in ramp._knots]
    constant = Surface((Belt(Pose2D(), 1.0, SpeedSchedule.constant(0.3)),)).belt_arrays
    assert constant.strips.shape == (1, 10) and constant.knots.shape == (1, 0, 2)
