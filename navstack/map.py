"""The robot's a-priori map: static line and corner features, and the cars on the line.

Static features are given in W. A car's body features are mapped once in the car's own frame I
(x along the car, origin at its centre). Cars ride on a belt, equally spaced by d along x_B;
with p_b the belt position (how far the belt has carried car 0 from x_B = 0), Eq. 2 of
Unhelkar et al. (IEEE RAM 2018) places car i at::

    T_I_i^W = T_B^W * Trans(p_b + s_0 - i d, y_c) * Rot(psi_c)

(s_0: car 0's x_B at p_b = 0, y_c: the cars' lateral position on the belt, psi_c their yaw on
the belt, cars numbered against the direction of travel so car i+1 follows car i).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navstack.geometry import FloatArray, Pose2D
from navstack.surface import Belt


@dataclass(frozen=True)
class Segment:
    """A straight line feature between two points (m) in the frame that holds it."""

    start: tuple[float, float]
    end: tuple[float, float]

    @property
    def points(self) -> FloatArray:
        return np.array([self.start, self.end], dtype=float)

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.subtract(self.end, self.start)))

    def transformed(self, pose: Pose2D) -> Segment:
        a, b = pose.transform(self.points)
        return Segment((float(a[0]), float(a[1])), (float(b[0]), float(b[1])))


@dataclass(frozen=True)
class FeatureSet:
    """Line segments and corner points (m) in one frame."""

    segments: tuple[Segment, ...] = ()
    corners: tuple[tuple[float, float], ...] = ()

    def transformed(self, pose: Pose2D) -> FeatureSet:
        corners = pose.transform(np.array(self.corners).reshape(-1, 2))
        return FeatureSet(tuple(s.transformed(pose) for s in self.segments),
                          tuple((float(x), float(y)) for x, y in corners))


@dataclass(frozen=True)
class CarLine:
    """Identical cars riding a belt, spaced ``spacing_m`` apart: Eq. 2."""

    belt: Belt
    car_length_m: float
    car_width_m: float
    spacing_m: float
    first_car_x_b_m: float            # s_0
    lateral_y_b_m: float              # y_c, centre of the cars across the belt
    yaw_on_belt_rad: float = 0.0      # psi_c
    features_i: FeatureSet = FeatureSet()   # the body's mapped features in I

    def car_pose_w(self, index: int, p_b_m: float) -> Pose2D:
        """Eq. 2: the pose of car ``index`` in W when the belt position is ``p_b_m``."""
        x_b = p_b_m + self.first_car_x_b_m - index * self.spacing_m
        return self.belt.frame_w.compose(Pose2D(x_b, self.lateral_y_b_m, self.yaw_on_belt_rad))

    def car_features_w(self, index: int, p_b_m: float) -> FeatureSet:
        return self.features_i.transformed(self.car_pose_w(index, p_b_m))


@dataclass(frozen=True)
class StaticMap:
    """What the robot knows before it starts: static features in W, the belt, the cars."""

    features_w: FeatureSet
    belt: Belt
    cars: CarLine | None = None
