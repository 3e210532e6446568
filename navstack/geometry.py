"""SE(2) geometry with explicit frames.

Frames: W (world, static), B (belt: a static frame on the belt edge alpha, x along the
direction of travel), R (robot: x forward, y left, origin at the base centre), I, J, ... (cars).
A ``Pose2D`` named ``pose_w`` is the pose of a frame expressed in W; ``transform`` maps a point
from that frame into W: ``p_w = R(theta) p_local + t``.
Angles are in rad and wrap to (-pi, pi].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(angle: ArrayLike) -> FloatArray | float:
    """Wrap an angle (or array of angles) in rad to (-pi, pi]."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def wrap_scalar(angle: float) -> float:
    """:func:`wrap_angle` of one angle, without numpy (for inner loops): the same float.

    Python's float ``%`` and ``np.mod`` are the same operation (fmod, then shifted to the sign
    of the divisor), so both formulas round identically.
    """
    return float(math.pi - (math.pi - angle) % (2.0 * math.pi))


def rotation(theta: float) -> FloatArray:
    """2x2 rotation matrix of angle theta (rad)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def rotate(vectors: ArrayLike, theta: float) -> FloatArray:
    """Rotate vectors of shape (..., 2) by theta (rad)."""
    return np.asarray(vectors, dtype=float) @ rotation(theta).T


@dataclass(frozen=True)
class Pose2D:
    """Pose of a frame: position x, y in m and heading theta in rad, in the parent frame."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    @property
    def position(self) -> FloatArray:
        return np.array([self.x, self.y])

    def transform(self, points_local: ArrayLike) -> FloatArray:
        """Map points (..., 2) from this frame into the parent frame."""
        return rotate(points_local, self.theta) + self.position

    def inverse_transform(self, points_parent: ArrayLike) -> FloatArray:
        """Map points (..., 2) from the parent frame into this frame."""
        return rotate(np.asarray(points_parent, dtype=float) - self.position, -self.theta)

    def compose(self, other: Pose2D) -> Pose2D:
        """``self * other``: the pose ``other`` (given in this frame) in the parent frame."""
        x, y = self.transform([other.x, other.y])
        return Pose2D(float(x), float(y), wrap_angle(self.theta + other.theta))

    def inverse(self) -> Pose2D:
        x, y = rotate(-self.position, -self.theta)
        return Pose2D(float(x), float(y), wrap_angle(-self.theta))

    def distance_to(self, other: Pose2D) -> float:
        return math.hypot(self.x - other.x, self.y - other.y)

    def advanced(self, twist_parent: Twist2D, dt_s: float) -> Pose2D:
        """The pose ``dt_s`` later, moving with ``twist_parent`` (in the parent frame) held."""
        return Pose2D(self.x + twist_parent.vx * dt_s, self.y + twist_parent.vy * dt_s,
                      math.remainder(self.theta + twist_parent.omega * dt_s, 2.0 * math.pi))


@dataclass(frozen=True)
class Twist2D:
    """Planar velocity: vx, vy in m/s and omega in rad/s; the frame is named by the variable."""

    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0

    @property
    def linear(self) -> FloatArray:
        return np.array([self.vx, self.vy])

    def rotated(self, theta: float) -> Twist2D:
        """The twist with its linear part rotated by theta (rad).

        ``twist_r.rotated(pose_w.theta)`` is the same motion in W, and
        ``twist_w.rotated(-pose_w.theta)`` brings it back into R.
        """
        vx, vy = rotate(self.linear, theta)
        return Twist2D(float(vx), float(vy), self.omega)


def polygon_area(vertices: ArrayLike) -> float:
    """Area of a simple polygon (shoelace formula), vertices (N, 2) in order."""
    v = np.asarray(vertices, dtype=float)
    if len(v) < 3:
        return 0.0
    x, y = v[:, 0], v[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def clip_polygon_halfplane(vertices: ArrayLike, normal: ArrayLike, offset: float) -> FloatArray:
    """Part of a convex polygon where ``normal . p >= offset`` (Sutherland-Hodgman, one edge)."""
    v = np.asarray(vertices, dtype=float)
    n = np.asarray(normal, dtype=float)
    side = v @ n - offset
    kept: list[FloatArray] = []
    for i in range(len(v)):
        j = (i + 1) % len(v)
        if side[i] >= 0:
            kept.append(v[i])
        if (side[i] >= 0) != (side[j] >= 0):
            s = side[i] / (side[i] - side[j])
            kept.append(v[i] + s * (v[j] - v[i]))
    return np.array(kept).reshape(-1, 2)


def point_polygon_distance_m(polygon: ArrayLike, point: ArrayLike) -> float:
    """Distance from a point to a convex polygon (vertices counter-clockwise), 0 inside it."""
    poly = np.asarray(polygon, float)
    p = np.asarray(point, float)
    a, ab = poly, np.roll(poly, -1, axis=0) - poly
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    distance = float(np.min(np.hypot(*(a + t[:, None] * ab - p).T)))
    inside = (ab[:, 0] * (p[1] - a[:, 1]) - ab[:, 1] * (p[0] - a[:, 0]) >= 0.0).all()
    return 0.0 if bool(inside) else distance
