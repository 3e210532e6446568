"""What the laser scanners see: the static features around the belt, and the cars on it.

An environment gives the robot's a-priori map (:class:`navstack.map.StaticMap`) and the
obstacle segments for ray casting at a belt position. A workstation layout
(:mod:`hrc.layout`) is one; :func:`plain_hall` is the simple hall of the crossing and hold
experiments: walls on both sides of a straight belt and two columns, no cars.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from navstack.map import FeatureSet, Segment, StaticMap
from navstack.surface import Belt


class Environment(Protocol):
    def static_map(self) -> StaticMap: ...

    def obstacle_segments_w(self, p_b_m: float) -> np.ndarray: ...

    def obstacle_circles_w(self) -> np.ndarray:
        """People as discs [x, y, radius] (M, 3) in W, m, now."""
        ...


def box_segments(cx: float, cy: float, half_x: float, half_y: float) -> tuple[Segment, ...]:
    corners = [(cx - half_x, cy - half_y), (cx + half_x, cy - half_y),
               (cx + half_x, cy + half_y), (cx - half_x, cy + half_y)]
    return tuple(Segment(corners[i], corners[(i + 1) % 4]) for i in range(4))


@dataclass(frozen=True)
class PlainHall:
    """Static walls and columns only: the laser sees no cars."""

    belt: Belt
    features: FeatureSet

    def static_map(self) -> StaticMap:
        return StaticMap(self.features, self.belt, None)

    def obstacle_segments_w(self, p_b_m: float) -> np.ndarray:
        return np.array([s.points for s in self.features.segments])

    def obstacle_circles_w(self) -> np.ndarray:
        return np.zeros((0, 3))


def plain_hall(belt: Belt, half_length_m: float = 7.0, clearance_m: float = 3.5) -> PlainHall:
    """A hall around a belt along +x_W (edges at y = 0 and y = width): a back wall and side
    walls on each static floor, ``clearance_m`` from the belt, and a column on each side."""
    w, L, c = belt.width_m, half_length_m, clearance_m
    near, far = -c, w + c
    walls = (
        Segment((-L, near), (L, near)), Segment((-L, near), (-L, -0.3)),
        Segment((L, near), (L, -0.3)),
        Segment((-L, far), (L, far)), Segment((-L, far), (-L, w + 0.3)),
        Segment((L, far), (L, w + 0.3)),
    )
    columns = box_segments(-3.0, near + 1.0, 0.2, 0.2) + box_segments(3.5, far - 1.0, 0.2, 0.2)
    segments = walls + columns
    corners = ((-L, near), (L, near), (-L, far), (L, far), *(s.start for s in columns))
    return PlainHall(belt, FeatureSet(segments, corners))
