"""A 2-D costmap: lethal obstacles, inflated by the robot's size, with a cost that decays away.

Cells hold a cost in [0, 1]: ``LETHAL`` (1) where the robot's centre may not be, i.e. within
``inscribed_radius_m`` of an obstacle; beyond it the cost decays exponentially with the
distance d from the nearest obstacle (the ROS costmap_2d inflation law)::

    cost(d) = 1                                                  d <= r_inscribed
            = c_max exp(-k (d - r_inscribed))                    r_inscribed < d <= r_inflation
            = 0                                                  d > r_inflation

Distances come from an exact Euclidean distance transform (:func:`distance_cells`). Obstacles are
line segments (walls, fixtures), convex polygons (cars) rasterised at the cell size, or points
(laser returns). Cell (i, j) = (row, column) covers x in [x0 + j s, x0 + (j+1) s), y in
[y0 + i s, ...).

For a holonomic base that keeps one heading (ours faces the line on every leg) the lethal set
can be exact instead of a circle: the occupied cells dilated by the robot's footprint at that
heading (a Minkowski sum, ``inflate(footprint_r=..., heading_rad=...)``); the cost then decays
with the *clearance* c(x), the distance from x to the nearest lethal cell::

    cost = 1 on the dilated set,   c_max exp(-k c)  for 0 < c <= r_inflation - r_inscribed

The clearance field c (m, bilinear between cell centres) is what the Elastic Band sizes its
bubbles with: how far the robot's centre can move from x before its footprint touches anything.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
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
        self._cost: np.ndarray | None = np.zeros(shape)
        self._lethal = np.zeros(shape, dtype=bool)
        self.clearance = np.full(shape, math.inf)
        self._finite_clearance = np.full(shape, 1e3)     # inf is not interpolable

    @classmethod
    def covering(cls, lower_m: ArrayLike, upper_m: ArrayLike, config: CostmapConfig) -> Costmap:
        lower, upper = np.asarray(lower_m, float), np.asarray(upper_m, float)
        cols, rows = np.ceil((upper - lower) / config.resolution_m).astype(int)
        return cls((float(lower[0]), float(lower[1])), (int(rows), int(cols)), config)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    @property
    def cost(self) -> np.ndarray:
        """The cost layer; after :meth:`inflate` it is computed when first read (the band's
        rolling windows are read for their clearance only)."""
        if self._cost is None:
            c = self.config
            decayed = c.max_free_cost * np.exp(-c.cost_scaling_1_m * self.clearance)
            free_reach = c.inflation_radius_m - c.inscribed_radius_m
            cost = np.where(self.clearance <= free_reach, decayed, 0.0)
            self._cost = np.where(self._lethal, LETHAL, cost)
        return self._cost

    @cost.setter
    def cost(self, value: np.ndarray) -> None:
        self._cost = value

    def cell_of(self, point_m: ArrayLike) -> tuple[int, int]:
        j, i = np.floor((np.asarray(point_m, float) - self.origin_m) / self.config.resolution_m)
        return int(i), int(j)

    def centre_of(self, cell: tuple[int, int]) -> FloatArray:
        i, j = cell
        return self.origin_m + (np.array([j, i]) + 0.5) * self.config.resolution_m

    def contains(self, cell: tuple[int, int]) -> bool:
        return 0 <= cell[0] < self.shape[0] and 0 <= cell[1] < self.shape[1]

    def cells_of(self, points_m: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(row, column) indices (N, 2) of points (N, 2), and which of them are on the map."""
        points = np.asarray(points_m, float).reshape(-1, 2)
        ij = np.floor((points - self.origin_m) / self.config.resolution_m).astype(int)[:, ::-1]
        return ij, (ij >= 0).all(axis=1) & (ij < np.array(self.shape)).all(axis=1)

    def mark_points(self, points_m: ArrayLike) -> None:
        """Mark the cells holding these points (N, 2) as obstacles."""
        ij, inside = self.cells_of(points_m)
        self.occupied[ij[inside, 0], ij[inside, 1]] = True

    def mark_discs(self, points_m: ArrayLike, radius_m: float) -> None:
        """Mark every cell whose centre is within ``radius_m`` of one of the points."""
        ij, inside = self.cells_of(points_m)
        if not inside.any():
            return
        r = int(radius_m / self.config.resolution_m)
        window = self._window_around(ij[inside], r)
        seeds = np.zeros(self.occupied[window].shape, dtype=bool)
        seeds[ij[inside, 0] - window[0].start, ij[inside, 1] - window[1].start] = True
        self.occupied[window] |= ndimage.binary_dilation(seeds, structure=_disc(r))

    def _window_around(self, cells: np.ndarray, reach: int) -> tuple[slice, slice]:
        """The part of the grid within ``reach`` cells of the cells (N, 2): dilating seeds
        there, rather than on the whole grid, marks the same cells (a disc of ``reach``
        cells round a seed never leaves it) at the cost of the seeds' extent only."""
        lower = np.maximum(cells.min(axis=0) - reach, 0)
        upper = np.minimum(cells.max(axis=0) + reach + 1, self.shape)
        return slice(int(lower[0]), int(upper[0])), slice(int(lower[1]), int(upper[1]))

    def mark_segments(self, segments_m: ArrayLike) -> None:
        """Mark the cells along line segments (N, 2, 2) as obstacles (sampled at half a cell)."""
        segments = np.asarray(segments_m, float).reshape(-1, 2, 2)
        if not len(segments):
            return
        a, d = segments[:, 0], segments[:, 1] - segments[:, 0]
        steps = np.maximum(2, np.ceil(np.hypot(d[:, 0], d[:, 1])
                                      / (0.5 * self.config.resolution_m)).astype(int) + 1)
        owner = np.repeat(np.arange(len(segments)), steps)
        start = np.cumsum(steps) - steps
        fraction = (np.arange(len(owner)) - start[owner]) / (steps[owner] - 1)
        self.mark_points(a[owner] + fraction[:, None] * d[owner])

    def mark_polygons(self, polygons_m: ArrayLike) -> None:
        """Mark the cells whose centres lie inside convex polygons (M, K, 2), counter-clockwise,
        and their outlines (so thin polygons are never missed)."""
        polygons = np.asarray(polygons_m, float).reshape(-1, *np.shape(polygons_m)[-2:])
        if not np.isfinite(polygons).all():
            raise ValueError("polygons_m: expected finite corners, got NaN or inf")
        polygons = polygons[self._reaches_map(polygons)]
        self.mark_segments(np.stack([polygons, np.roll(polygons, -1, axis=1)], axis=2))
        for poly in polygons:
            self._fill_convex(poly)

    def _fill_convex(self, poly: FloatArray) -> None:
        """Mark the cells of the polygon's bounding box whose centres are on the inner side
        of every edge. The centres' x depends on the column only and y on the row only, so
        each edge's cross product is formed from a column of y and a row of x (the same
        floats as from the (rows, columns, 2) grid of centres)."""
        last = np.array(self.shape) - 1
        lower = np.array(self.cell_of(poly.min(axis=0))).clip(0, last)
        upper = np.array(self.cell_of(poly.max(axis=0))).clip(0, last)
        cell_m = self.config.resolution_m
        x = self.origin_m[0] + (np.arange(lower[1], upper[1] + 1) + 0.5) * cell_m
        y = self.origin_m[1] + (np.arange(lower[0], upper[0] + 1) + 0.5) * cell_m
        inside = np.ones((len(y), len(x)), dtype=bool)
        for (px, py), (ex, ey) in zip(poly, np.roll(poly, -1, axis=0) - poly, strict=True):
            inside &= ex * (y[:, None] - py) - ey * (x[None, :] - px) >= 0.0
        self.occupied[lower[0]:upper[0] + 1, lower[1]:upper[1] + 1] |= inside

    def _reaches_map(self, polygons: FloatArray) -> np.ndarray:
        """Which polygons (M, K, 2) have a bounding box within a cell of the map. The others
        mark nothing (no cell centre lies inside them, their outlines fall off the grid), so
        they need not be rasterised: the cars far along the line from a rolling window."""
        cell_m = self.config.resolution_m
        lower = self.origin_m - cell_m
        upper = self.origin_m + (np.array(self.shape[::-1]) + 1) * cell_m
        return ((polygons.max(axis=1) >= lower).all(axis=1)
                & (polygons.min(axis=1) <= upper).all(axis=1))

    def inflate(self, footprint_r: ArrayLike | None = None, heading_rad: float = 0.0) -> None:
        """Recompute the layers from the occupied cells (the inflation laws above; the cost
        layer when it is next read): by the inscribed radius, or exactly by a footprint
        (corners (K, 2) in R) at a heading."""
        c = self.config
        if footprint_r is None:
            distance = distance_cells(~self.occupied) * c.resolution_m
            lethal = distance <= c.inscribed_radius_m
            self.clearance = distance - c.inscribed_radius_m
        else:
            lethal = footprint_dilation(self.occupied, footprint_r, heading_rad, c.resolution_m)
            self.clearance = distance_cells(~lethal) * c.resolution_m
        if lethal.any():
            self._finite_clearance = self.clearance        # distances to a cell: finite
        else:
            self.clearance = np.full(self.shape, math.inf)
            self._finite_clearance = np.full(self.shape, 1e3)
        self._lethal, self._cost = lethal, None

    def clearance_at(self, points_m: ArrayLike) -> FloatArray:
        """The clearance field (m) at points (N, 2) in W, bilinear between cell centres;
        0 outside the map (the map's edge is as far as the robot may go)."""
        points = np.asarray(points_m, float).reshape(-1, 2)
        ji = (points - self.origin_m) / self.config.resolution_m - 0.5
        # (row, column) coordinates as a view and the output given: what scipy would build
        # itself (a stacked copy, a zeroed array) costs more than interpolating a band's probes
        return ndimage.map_coordinates(self._finite_clearance, ji[:, ::-1].T, order=1,
                                       mode="constant", cval=0.0, output=np.empty(len(ji)))

    def lethal(self, cell: tuple[int, int]) -> bool:
        return bool(self.cost[cell] >= LETHAL)


_EXACT_SQUARES_CELLS = 1400   # grid sides below this keep every d^2 < 4e6: float32 roots invert


def distance_cells(free: np.ndarray) -> FloatArray:
    """``scipy.ndimage.distance_transform_edt(free)``: for every cell, the Euclidean distance
    (in cells) to the nearest False cell, 0 on those; the same floats, twice as fast.

    OpenCV's exact transform (Felzenszwalb & Huttenlocher, ``DIST_MASK_PRECISE``) finds the
    nearest False cell; it returns the distance as a float32, the root of the integer
    d^2 = di^2 + dj^2. With d^2 < 4e6 the float32's square rounds back to d^2 exactly, and
    sqrt(d^2) in float64 is the float scipy returns (it takes the root of the same integer).
    Grids with no False cell (scipy then measures to a cell off the grid) or too large for
    that go to scipy."""
    if (not free.size or max(free.shape) >= _EXACT_SQUARES_CELLS or free.all()):
        return ndimage.distance_transform_edt(free)
    root = cv2.distanceTransform(np.ascontiguousarray(free, dtype=np.uint8), cv2.DIST_L2,
                                 cv2.DIST_MASK_PRECISE)
    return np.sqrt(np.rint(root.astype(np.float64) ** 2))


def footprint_dilation(occupied: np.ndarray, footprint_r: ArrayLike, heading_rad: float,
                       cell_m: float) -> np.ndarray:
    """Cells where a robot centred there, at ``heading_rad``, would overlap an occupied cell:
    the occupied set dilated by the footprint (a Minkowski sum on the grid)."""
    corners = tuple(map(tuple, np.asarray(footprint_r, float).tolist()))
    inside = footprint_cells(corners, float(heading_rad), float(cell_m))
    if inside.all() and occupied.size:   # an axis-aligned rectangle: a maximum filter
        return rectangle_dilation(occupied, inside.shape)
    return ndimage.binary_dilation(occupied, structure=inside)


def rectangle_dilation(occupied: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``ndimage.maximum_filter(occupied, size=size, mode="constant", cval=False)`` of a
    boolean grid, by OpenCV's dilation with a rectangle (~6x faster): the same cells, as both
    centre the window at ``size // 2`` and pad with False."""
    grid = np.ascontiguousarray(occupied, dtype=bool).view(np.uint8)
    dilated = cv2.dilate(grid, np.ones(size, np.uint8), borderType=cv2.BORDER_CONSTANT,
                         borderValue=0)
    return dilated.view(bool)


@functools.lru_cache(maxsize=64)
def footprint_cells(footprint_r: tuple[tuple[float, float], ...], heading_rad: float,
                    cell_m: float) -> np.ndarray:
    """The structuring element of :func:`footprint_dilation`: the cell offsets (rows, columns)
    a footprint (corners in R) at ``heading_rad`` covers. Cached (read-only): the navigator
    inflates every local window with the same footprint at the heading of its leg."""
    corners = np.asarray(footprint_r, float) @ np.array(
        [[math.cos(heading_rad), math.sin(heading_rad)],
         [-math.sin(heading_rad), math.cos(heading_rad)]])
    half = np.ceil(np.abs(corners).max(axis=0) / cell_m - 0.5).astype(int)   # (x, y) cells
    rows, cols = np.mgrid[-half[1]:half[1] + 1, -half[0]:half[0] + 1]
    offsets = np.stack([cols, rows], axis=-1) * cell_m
    edges = np.roll(corners, -1, axis=0) - corners
    rel = offsets[..., None, :] - corners
    # a cell offset is covered when its centre is within half a cell of the footprint
    cross = edges[:, 0] * rel[..., 1] - edges[:, 1] * rel[..., 0]
    inside = (cross / np.linalg.norm(edges, axis=1) >= -0.5 * cell_m).all(axis=-1)
    inside.flags.writeable = False
    return inside


@functools.lru_cache(maxsize=16)
def _disc(radius_cells: int) -> np.ndarray:
    """The cells (read-only) whose centres are within ``radius_cells`` of the middle one."""
    di, dj = np.mgrid[-radius_cells:radius_cells + 1, -radius_cells:radius_cells + 1]
    disc = di**2 + dj**2 <= radius_cells * radius_cells
    disc.flags.writeable = False
    return disc
