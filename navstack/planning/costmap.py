"""A 2-D costmap: lethal obstacles, inflated by the robot's size, with a cost that decays away.

Cells hold a cost in [0, 1]: ``LETHAL`` (1) where the robot's centre may not be, i.e. within
``inscribed_radius_m`` of an obstacle; beyond it the cost decays exponentially with the
distance d from the nearest obstacle (the ROS costmap_2d inflation law)::

    cost(d) = 1                                                  d <= r_inscribed
            = c_max exp(-k (d - r_inscribed))                    r_inscribed < d <= r_inflation
            = 0                                                  d > r_inflation

Distances come from an exact Euclidean distance transform (scipy.ndimage). Obstacles are
line segments (walls, fixtures, cars) rasterised at the cell size, or points (laser returns).
Cell (i, j) = (row, column) covers x in [x0 + j s, x0 + (j+1) s), y in [y0 + i s, ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray

LETHAL = 1.0


@dataclass(frozen=True)
class CostmapConfig(StrictConfig):
    resolution_m: float = param(0.05, gt=0.0, le=1.0, unit="m", doc="cell size")
    inscribed_radius_m: float = param(0.30, ge=0.0, unit="m",
                                      doc="closest the robot centre may come to an obstacle")
    inflation_radius_m: float = param(1.0, ge=0.0, unit="m", doc="where the cost reaches 0")
    cost_scaling_1_m: float = param(3.0, gt=0.0, unit="1/m", doc="decay rate k")
    max_free_cost: float = param(0.8, gt=0.0, lt=1.0,
                                 doc="c_max, the cost just outside the inscribed radius")


class Costmap:
    """A grid of costs in [0, 1] over a rectangle of W."""

    def __init__(self, origin_m: tuple[float, float], shape: tuple[int, int],
                 config: CostmapConfig) -> None:
        self.origin_m = np.asarray(origin_m, dtype=float)
        self.config = config
        self.occupied = np.zeros(shape, dtype=bool)
        self.cost = np.zeros(shape)

    @classmethod
    def covering(cls, lower_m: ArrayLike, upper_m: ArrayLike, config: CostmapConfig) -> Costmap:
        lower, upper = np.asarray(lower_m, float), np.asarray(upper_m, float)
        cols, rows = np.ceil((upper - lower) / config.resolution_m).astype(int)
        return cls((float(lower[0]), float(lower[1])), (int(rows), int(cols)), config)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    def cell_of(self, point_m: ArrayLike) -> tuple[int, int]:
        j, i = np.floor((np.asarray(point_m, float) - self.origin_m) / self.config.resolution_m)
        return int(i), int(j)

    def centre_of(self, cell: tuple[int, int]) -> FloatArray:
        i, j = cell
        return self.origin_m + (np.array([j, i]) + 0.5) * self.config.resolution_m

    def contains(self, cell: tuple[int, int]) -> bool:
        return 0 <= cell[0] < self.shape[0] and 0 <= cell[1] < self.shape[1]

    def mark_points(self, points_m: ArrayLike) -> None:
        """Mark the cells holding these points (N, 2) as obstacles."""
        points = np.asarray(points_m, float).reshape(-1, 2)
        ij = np.floor((points - self.origin_m) / self.config.resolution_m).astype(int)[:, ::-1]
        inside = (ij >= 0).all(axis=1) & (ij < np.array(self.shape)).all(axis=1)
        self.occupied[ij[inside, 0], ij[inside, 1]] = True

    def mark_segments(self, segments_m: ArrayLike) -> None:
        """Mark the cells along line segments (N, 2, 2) as obstacles (sampled at half a cell)."""
        for a, b in np.asarray(segments_m, float).reshape(-1, 2, 2):
            steps = max(2, math.ceil(np.linalg.norm(b - a) / (0.5 * self.config.resolution_m)) + 1)
            self.mark_points(a + np.linspace(0.0, 1.0, steps)[:, None] * (b - a))

    def inflate(self) -> None:
        """Recompute the cost layer from the occupied cells (the inflation law above)."""
        c = self.config
        if not self.occupied.any():
            self.cost = np.zeros(self.shape)
            return
        distance = ndimage.distance_transform_edt(~self.occupied) * c.resolution_m
        decayed = c.max_free_cost * np.exp(-c.cost_scaling_1_m
                                           * (distance - c.inscribed_radius_m))
        cost = np.where(distance <= c.inflation_radius_m, decayed, 0.0)
        self.cost = np.where(distance <= c.inscribed_radius_m, LETHAL, cost)

    def lethal(self, cell: tuple[int, int]) -> bool:
        return bool(self.cost[cell] >= LETHAL)
