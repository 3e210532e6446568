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
from numba import njit
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def kernel_array(values: ArrayLike, *shape: int) -> FloatArray:
    """``values`` as a writable C-ordered float64 array of ``shape`` (-1 allowed), copied only
    if it is not one already: numba compiles a kernel once per array type, and a read-only or
    strided argument would compile (or load) another specialization."""
    array = np.asarray(values, dtype=np.float64)
    if not (array.flags.c_contiguous and array.flags.writeable):
        array = array.copy(order="C")
    return array.reshape(shape)


def wrap_angle(angle: ArrayLike) -> FloatArray | float:
    """Wrap an angle (or array of angles) in rad to (-pi, pi]."""
    if isinstance(angle, float | int):      # one angle: the same float without numpy
        return wrap_scalar(angle)
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def wrap_scalar(angle: float) -> float:
    """:func:`wrap_angle` of one angle, without numpy (for inner loops).

    Python's float ``%`` and ``np.mod`` are the same operation (fmod, then shifted to the sign
    of the divisor), so both formulas round identically; numba compiles it alike.
    """
    return float(math.pi - (math.pi - angle) % (2.0 * math.pi))


wrap_scalar_compiled = njit(cache=True)(wrap_scalar)    # the same law, for numba kernels


def rotation(theta: float) -> FloatArray:
    """2x2 rotation matrix of angle theta (rad)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def rotate(vectors: ArrayLike, theta: float) -> FloatArray:
    """Rotate vectors of shape (..., 2) by theta (rad)."""
    v = np.asarray(vectors, dtype=float)
    if v.shape == (2,):                     # one vector: plain floats, less overhead
        return np.array(rotate_xy(float(v[0]), float(v[1]), theta))
    return v @ rotation(theta).T


def rotate_xy(x: float, y: float, theta: float) -> tuple[float, float]:
    """:func:`rotate` of one vector (x, y), in plain floats."""
    c, s = math.cos(theta), math.sin(theta)
    return c * x - s * y, s * x + c * y


def norm_xy(x: float, y: float) -> float:
    """Length of the vector (x, y)."""
    return math.hypot(x, y)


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
        rotated = rotate(points_local, self.theta)
        rotated += (self.x, self.y)
        return rotated

    def transform_xy(self, points_local: list[tuple[float, float]]) -> list[tuple[float, float]]:
        """:meth:`transform` of a few (x, y) points in plain floats (a footprint's corners)."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return [(self.x + c * x - s * y, self.y + s * x + c * y) for x, y in points_local]

    def inverse_transform(self, points_parent: ArrayLike) -> FloatArray:
        """Map points (..., 2) from the parent frame into this frame."""
        return rotate(np.asarray(points_parent, dtype=float) - (self.x, self.y), -self.theta)

    def compose(self, other: Pose2D) -> Pose2D:
        """``self * other``: the pose ``other`` (given in this frame) in the parent frame."""
        x, y = rotate_xy(other.x, other.y, self.theta)
        return Pose2D(x + self.x, y + self.y, wrap_scalar(self.theta + other.theta))

    def inverse(self) -> Pose2D:
        x, y = rotate_xy(-self.x, -self.y, -self.theta)
        return Pose2D(x, y, wrap_scalar(-self.theta))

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
        vx, vy = rotate_xy(self.vx, self.vy, theta)
        return Twist2D(vx, vy, self.omega)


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
    """Distance from a point to a convex polygon (vertices counter-clockwise), 0 inside it.

    The point is inside if it lies left of every edge a -> b; else the distance is the
    smallest over the edges of ``|a + t (b - a) - p|``, t the projection of p on the edge
    clipped to [0, 1] (0 for an edge of zero length). Plain floats over the edges: a footprint
    has four (a list of (x, y) pairs, and a point as an (x, y) tuple of floats, are taken as
    they are). NaN anywhere gives NaN.
    """
    vertices = polygon if isinstance(polygon, list) else \
        np.asarray(polygon, float).reshape(-1, 2).tolist()
    if not vertices:
        raise ValueError("point_polygon_distance_m: expected a polygon with vertices")
    px, py = point if isinstance(point, tuple) else np.asarray(point, float).tolist()
    inside, nearest = True, math.inf
    for (ax, ay), (bx, by) in zip(vertices, vertices[1:] + vertices[:1], strict=True):
        abx, aby = bx - ax, by - ay
        inside = inside and abx * (py - ay) - aby * (px - ax) >= 0.0
        squared_length = abx * abx + aby * aby
        t = ((px - ax) * abx + (py - ay) * aby) / squared_length if squared_length else 0.0
        t = min(max(t, 0.0), 1.0)
        distance = math.hypot(ax + t * abx - px, ay + t * aby - py)
        if math.isnan(distance):
            return math.nan
        nearest = min(nearest, distance)
    return 0.0 if inside else nearest
