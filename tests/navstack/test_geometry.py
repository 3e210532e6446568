"""SE(2) helpers: angle wrapping, pose algebra, twists, polygons."""

import math

import numpy as np
import pytest

from navstack.geometry import (
    Pose2D,
    Twist2D,
    clip_polygon_halfplane,
    polygon_area,
    rotate,
    wrap_angle,
)

UNIT_SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


@pytest.mark.parametrize(("angle", "expected"), [
    (math.pi, math.pi),
    (-math.pi, math.pi),
    (3 * math.pi, math.pi),
    (-3 * math.pi, math.pi),
    (0.0, 0.0),
    (2 * math.pi, 0.0),
    (-2 * math.pi, 0.0),
    (7.0, 7.0 - 2 * math.pi),
    (-7.0, -7.0 + 2 * math.pi),
    (math.pi + 0.1, -math.pi + 0.1),
    (-math.pi + 0.1, -math.pi + 0.1),
])
def test_wrap_angle_scalars(angle, expected):
    wrapped = wrap_angle(angle)
    assert isinstance(wrapped, float)
    assert wrapped == pytest.approx(expected, abs=1e-12)


def test_wrap_angle_pi_is_exactly_pi_and_minus_pi_maps_to_pi():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == math.pi


def test_wrap_angle_arrays_land_in_half_open_interval():
    rng = np.random.default_rng(1)
    angles = rng.uniform(-50.0, 50.0, size=(20, 50))
    wrapped = wrap_angle(angles)
    assert isinstance(wrapped, np.ndarray)
    assert wrapped.shape == angles.shape
    assert np.all(wrapped > -math.pi)
    assert np.all(wrapped <= math.pi)
    # same angle: differs by a whole number of turns
    turns = (angles - wrapped) / (2 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    np.testing.assert_array_equal(wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi])),
                                  [math.pi, math.pi, math.pi])


def test_rotate_quarter_turn():
    np.testing.assert_allclose(rotate([1.0, 0.0], math.pi / 2), [0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(rotate([[1.0, 0.0], [0.0, 2.0]], math.pi / 2),
                               [[0.0, 1.0], [-2.0, 0.0]], atol=1e-15)


def test_pose_transform_known_values():
    pose = Pose2D(1.0, 2.0, math.pi / 2)
    # x of the frame points along +y of the parent
    np.testing.assert_allclose(pose.transform([1.0, 0.0]), [1.0, 3.0], atol=1e-15)
    np.testing.assert_allclose(pose.transform([0.0, 1.0]), [0.0, 2.0], atol=1e-15)
    np.testing.assert_allclose(pose.inverse_transform([1.0, 3.0]), [1.0, 0.0], atol=1e-15)


def test_pose_transform_inverse_transform_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(50):
        pose = Pose2D(*rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi))
        points = rng.uniform(-3, 3, size=(7, 2))
        np.testing.assert_allclose(pose.inverse_transform(pose.transform(points)), points,
                                   atol=1e-12)
        np.testing.assert_allclose(pose.transform(pose.inverse_transform(points)), points,
                                   atol=1e-12)


def test_pose_compose_with_inverse_is_identity():
    rng = np.random.default_rng(3)
    for _ in range(50):
        pose = Pose2D(*rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi))
        for ident in (pose.compose(pose.inverse()), pose.inverse().compose(pose)):
            assert ident.x == pytest.approx(0.0, abs=1e-12)
            assert ident.y == pytest.approx(0.0, abs=1e-12)
            assert abs(wrap_angle(ident.theta)) < 1e-12


def test_pose_compose_matches_sequential_transform():
    a = Pose2D(1.0, -2.0, 0.7)
    b = Pose2D(0.3, 0.4, 2.9)
    ab = a.compose(b)
    point = np.array([0.25, -0.5])
    np.testing.assert_allclose(ab.transform(point), a.transform(b.transform(point)), atol=1e-12)
    assert -math.pi < ab.theta <= math.pi
    assert ab.theta == pytest.approx(wrap_angle(0.7 + 2.9), abs=1e-12)


def test_pose_distance():
    assert Pose2D(1.0, 1.0, 0.3).distance_to(Pose2D(4.0, 5.0, -1.0)) == pytest.approx(5.0)


def test_twist_rotated_there_and_back():
    rng = np.random.default_rng(4)
    for _ in range(50):
        twist = Twist2D(*rng.uniform(-1, 1, 3))
        theta = rng.uniform(-4, 4)
        back = twist.rotated(theta).rotated(-theta)
        np.testing.assert_allclose([back.vx, back.vy, back.omega],
                                   [twist.vx, twist.vy, twist.omega], atol=1e-12)
        # rotation keeps speed and yaw rate
        turned = twist.rotated(theta)
        assert math.hypot(turned.vx, turned.vy) == pytest.approx(math.hypot(twist.vx, twist.vy))
        assert turned.omega == twist.omega


def test_twist_rotated_quarter_turn():
    twist = Twist2D(1.0, 0.0, 0.5).rotated(math.pi / 2)
    assert (twist.vx, twist.vy, twist.omega) == pytest.approx((0.0, 1.0, 0.5), abs=1e-15)


def test_polygon_area_square_and_triangle():
    assert polygon_area(UNIT_SQUARE) == pytest.approx(1.0)
    assert polygon_area(UNIT_SQUARE[::-1]) == pytest.approx(1.0)  # orientation-independent
    assert polygon_area([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]]) == pytest.approx(6.0)
    assert polygon_area([[0.0, 0.0], [1.0, 1.0]]) == 0.0


def test_clip_polygon_halfplane_halves_the_square():
    # keep x >= 0.5
    half = clip_polygon_halfplane(UNIT_SQUARE, [1.0, 0.0], 0.5)
    assert polygon_area(half) == pytest.approx(0.5)
    assert np.all(half[:, 0] >= 0.5 - 1e-12)
    # keep the part below the diagonal x - y >= 0: a triangle of area 0.5
    below = clip_polygon_halfplane(UNIT_SQUARE, [1.0, -1.0], 0.0)
    assert polygon_area(below) == pytest.approx(0.5)
    # everything or nothing
    assert polygon_area(clip_polygon_halfplane(UNIT_SQUARE, [1.0, 0.0], -1.0)) == pytest.approx(1)
    assert clip_polygon_halfplane(UNIT_SQUARE, [1.0, 0.0], 2.0).shape == (0, 2)


def test_advanced_moves_with_the_twist_and_wraps_the_heading():
    pose = Pose2D(1.0, -2.0, 3.13).advanced(Twist2D(0.5, -0.25, 1.0), 0.04)
    assert (pose.x, pose.y) == pytest.approx((1.02, -2.01), abs=1e-12)
    assert pose.theta == pytest.approx(3.17 - 2.0 * math.pi, abs=1e-12)
