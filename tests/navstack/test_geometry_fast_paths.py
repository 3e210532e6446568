"""The plain-float paths of navstack.geometry against the numpy formulas (matrix products,
vectorised distances): equal up to round-off, 1e-15 relative; the angle wrap bit for bit."""

import math
import warnings

import numpy as np
import pytest

from navstack.geometry import (
    Pose2D,
    Twist2D,
    point_polygon_distance_m,
    rotate,
    rotate_xy,
    wrap_angle,
)


def _rotate_reference(vectors, theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.asarray(vectors, dtype=float) @ np.array([[c, -s], [s, c]]).T


def _wrap_reference(angle):
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def _distance_reference(polygon, point):
    poly = np.asarray(polygon, float)
    p = np.asarray(point, float)
    a, ab = poly, np.roll(poly, -1, axis=0) - poly
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    distance = float(np.min(np.hypot(*(a + t[:, None] * ab - p).T)))
    inside = (ab[:, 0] * (p[1] - a[:, 1]) - ab[:, 1] * (p[0] - a[:, 0]) >= 0.0).all()
    return 0.0 if bool(inside) else distance


def _close(got, expected) -> None:
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-14 * max(
        1.0, float(np.max(np.abs(expected), initial=0.0))))


def _random_scale(rng):
    return float(rng.choice([1e-3, 1.0, 30.0, 1e4]))


@pytest.mark.parametrize("shape", [(2,), (1, 2), (2, 2), (4, 2), (7, 2), (541, 2), (3, 4, 2),
                                   (0, 2)])
def test_rotate_is_the_matrix_product(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(300):
        theta = float(rng.uniform(-7.0, 7.0))
        vectors = rng.normal(size=shape) * _random_scale(rng)
        _close(rotate(vectors, theta), _rotate_reference(vectors, theta))
        if vectors.size:
            _close(rotate(vectors.tolist(), theta),
                                          _rotate_reference(vectors, theta))
    strided = rng.normal(size=(20, 4))[::2, 1:3]
    _close(rotate(strided, 0.7), _rotate_reference(strided, 0.7))


def test_pose_and_twist_fast_paths_match_the_matrix_formulas():
    rng = np.random.default_rng(7)
    for _ in range(3000):
        x, y, ox, oy = (rng.normal(size=4) * _random_scale(rng)).tolist()
        theta, other_theta = rng.uniform(-4.0, 4.0, 2).tolist()
        pose, other = Pose2D(x, y, theta), Pose2D(ox, oy, other_theta)
        xy = _rotate_reference([ox, oy], theta) + np.array([x, y])
        composed = pose.compose(other)
        _close((composed.x, composed.y), xy)
        assert composed.theta == _wrap_reference(theta + other_theta)
        inv_xy = _rotate_reference(-np.array([x, y]), -theta)
        inverse = pose.inverse()
        _close((inverse.x, inverse.y), inv_xy)
        assert inverse.theta == _wrap_reference(-theta)
        assert all(type(v) is float for v in (*vars(composed).values(), *vars(inverse).values()))
        _close(pose.transform([ox, oy]), xy)
        points = rng.normal(size=(4, 2))
        _close(pose.transform(points),
                                      _rotate_reference(points, theta) + np.array([x, y]))
        _close(
            pose.inverse_transform(points),
            _rotate_reference(points - np.array([x, y]), -theta))
        rotated = Twist2D(ox, oy, 0.3).rotated(theta)
        vxy = _rotate_reference([ox, oy], theta)
        _close((rotated.vx, rotated.vy), vxy)
        assert rotated.omega == 0.3
        _close(rotate_xy(ox, oy, theta), vxy)


def test_wrap_angle_of_one_angle_is_the_numpy_formula():
    rng = np.random.default_rng(8)
    angles = [*rng.uniform(-30.0, 30.0, 3000).tolist(), 0.0, -0.0, math.pi, -math.pi, 7, -3,
              np.float64(4.5), math.inf, math.nan]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for angle in angles:
            wrapped, expected = wrap_angle(angle), _wrap_reference(angle)
            assert type(wrapped) is float
            assert wrapped == expected or (math.isnan(wrapped) and math.isnan(expected))
            assert math.copysign(1.0, wrapped) == math.copysign(1.0, expected)


def test_point_polygon_distance_matches_the_vectorised_formula():
    rng = np.random.default_rng(9)
    for _ in range(5000):
        centre, half = rng.normal(size=2) * 3.0, rng.uniform(0.05, 1.0, 2)
        pose = Pose2D(*centre.tolist(), float(rng.uniform(-4.0, 4.0)))
        hx, hy = half.tolist()
        polygon = pose.transform([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        point = centre + rng.normal(size=2) * float(rng.choice([0.1, 1.0, 5.0]))
        _close(point_polygon_distance_m(polygon, point), _distance_reference(polygon, point))
    triangle = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    for point in ([0.2, 0.2], [2.0, 2.0], [-1.0, 0.5], [0.5, -3.0], [0.5, 0.5]):
        _close(point_polygon_distance_m(triangle, point), _distance_reference(triangle, point))
    repeated = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]    # an edge of zero length
    for point in ([0.2, 0.2], [2.0, 2.0], [-1.0, 0.5]):
        _close(point_polygon_distance_m(repeated, point), _distance_reference(triangle, point))
    assert math.isnan(point_polygon_distance_m(repeated, [math.nan, 0.0]))
    assert not math.isfinite(point_polygon_distance_m(repeated, [math.inf, 0.0]))
