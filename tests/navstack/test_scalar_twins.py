"""Plain-float twins of vectorised helpers (for inner loops) give the same numbers."""

import math

import numpy as np
import pytest

from navstack.geometry import Pose2D, wrap_angle, wrap_scalar
from navstack.surface import Belt, SpeedSchedule, Surface


def test_wrap_scalar_is_wrap_angle_bit_for_bit():
    rng = np.random.default_rng(1)
    angles = np.concatenate([rng.uniform(-20.0, 20.0, 2000),
                             [0.0, -0.0, math.pi, -math.pi, 3 * math.pi, 2 * math.pi, 1e-300]])
    wrapped = wrap_angle(angles)
    for angle, expected in zip(angles.tolist(), wrapped.tolist(), strict=True):
        assert wrap_scalar(angle) == expected
        assert type(wrap_scalar(angle)) is float
    assert wrap_scalar(-math.pi) == math.pi            # (-pi, pi]


def _surfaces():
    """Axis-aligned and rotated, finite and endless belts, one and two of them."""
    rising = SpeedSchedule.ramp_on(0.1, at_s=0.5, ramp_s=1.0)
    straight = Belt(Pose2D(0.0, 0.0, 0.0), 1.0, rising, start_m=-1.0, end_m=1.5)
    endless = Belt(Pose2D(0.2, -0.3, 0.0), 0.5, SpeedSchedule.constant(-0.05))
    rotated = Belt(Pose2D(0.3, -0.2, 0.9), 0.5, SpeedSchedule.constant(0.2), start_m=0.0,
                   end_m=1.0)
    return [(Surface((straight,)), True), (Surface((straight, Belt(Pose2D(0.0, -1.0, 0.0), 1.0,
                                                                    rising))), True),
            (Surface((endless,)), True), (Surface((rotated,)), False)]


@pytest.mark.parametrize("length_m", [0.0, 0.03, 0.4])
def test_mean_velocities_along_matches_mean_velocity_along(length_m):
    rng = np.random.default_rng(2)
    for surface, axis_aligned in _surfaces():
        for _ in range(50):
            centres = rng.uniform(-1.5, 2.0, (4, 2))
            angles = rng.uniform(-math.pi, math.pi, 4)
            angles[0] = surface.belts[0].frame_w.theta            # along the edges
            directions = np.column_stack((np.cos(angles), np.sin(angles)))
            t_s = float(rng.uniform(0.0, 2.0))
            expected = surface.mean_velocity_along(centres, directions, length_m, t_s)
            floats = surface.mean_velocities_along(centres.tolist(), directions.tolist(),
                                                   length_m, t_s)
            if axis_aligned or length_m == 0.0:   # the rotation rounds alike only for theta = 0
                np.testing.assert_array_equal(np.array(floats), expected)
            else:
                np.testing.assert_allclose(np.array(floats), expected, rtol=0, atol=1e-12)


def test_velocities_at_and_contains_point_match_their_array_versions():
    rng = np.random.default_rng(3)
    for surface, _ in _surfaces():
        points = rng.uniform(-1.5, 2.0, (200, 2))
        np.testing.assert_array_equal(np.array(surface.velocities_at(points.tolist(), 1.2)),
                                      surface.velocity_at(points, 1.2))
        for belt in surface.belts:
            assert [belt.contains_point(x, y) for x, y in points.tolist()] == \
                belt.contains(points).tolist()


def test_fraction_of_segment_on_matches_the_vectorised_fraction():
    belt = Belt(Pose2D(0.0, 0.0, 0.0), 2.0, start_m=-10.0)
    centres = [(2.0, 0.01), (2.0, -0.05), (2.0, 1.0), (-10.0, 1.0), (2.0, 0.0)]
    directions = [(0.0, 1.0), (0.0, 1.0), (0.6, 0.8), (1.0, 0.0), (1.0, 0.0)]
    fractions = [belt.fraction_of_segment_on(c, d, 0.04) for c, d in zip(centres, directions,
                                                                         strict=True)]
    assert fractions == belt.fraction_of_segments_on(np.array(centres), np.array(directions),
                                                     0.04).tolist()
    assert fractions[:2] == [0.75, 0.0]
    assert fractions[3] == pytest.approx(0.5)
