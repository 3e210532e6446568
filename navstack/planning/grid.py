"""The frame of a planning grid in W, shared by the costmap and the time-indexed occupancy.

Cell (i, j) = (row, column) covers x in [x0 + j s, x0 + (j+1) s) and y in [y0 + i s,
y0 + (i+1) s), with origin (x0, y0) and cell size s in m. One frame type lets a timed
planner check that the static costmap and a predicted occupancy lie on the same cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from navstack.geometry import FloatArray


@dataclass(frozen=True)
class GridFrame:
    origin_m: tuple[float, float]
    resolution_m: float
    shape: tuple[int, int]              # (rows, cols)

    def __post_init__(self) -> None:
        origin = tuple(float(v) for v in self.origin_m)
        shape = tuple(int(n) for n in self.shape)
        if len(origin) != 2 or not all(map(math.isfinite, origin)):
            raise ValueError(f"origin_m: expected finite (x, y), got {self.origin_m!r}")
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0.0):
            raise ValueError(f"resolution_m: expected > 0, got {self.resolution_m!r}")
        if len(shape) != 2 or min(shape) < 1:
            raise ValueError(f"shape: expected (rows, cols) >= 1, got {self.shape!r}")
        object.__setattr__(self, "origin_m", origin)
        object.__setattr__(self, "resolution_m", float(self.resolution_m))
        object.__setattr__(self, "shape", shape)

    def cell_of(self, point_m: ArrayLike) -> tuple[int, int]:
        x, y = np.asarray(point_m, float)
        s = self.resolution_m
        return math.floor((y - self.origin_m[1]) / s), math.floor((x - self.origin_m[0]) / s)

    def centre_of(self, cell: tuple[int, int]) -> FloatArray:
        i, j = cell
        s = self.resolution_m
        return np.array([self.origin_m[0] + (j + 0.5) * s, self.origin_m[1] + (i + 0.5) * s])

    def contains(self, cell: tuple[int, int]) -> bool:
        return 0 <= cell[0] < self.shape[0] and 0 <= cell[1] < self.shape[1]
