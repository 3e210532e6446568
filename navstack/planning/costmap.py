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

The clearance field c (m, bilinear between cell centres, :func:`bilinear_at`) is what the
Elastic Band sizes its bubbles with: how far the robot's centre can move from x before its
footprint touches anything.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from scipy import ndimage

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray
from navstack.planning.grid import GridFrame

LETHAL = 1.0


@dataclass(frozen=True)
class CostmapConfig(StrictConfig):
    resolution_m: float = param(0.05, gt=0.0, le=1.0, unit="m", doc="cell size")
    inscribed_radius_m: float = param(0.30, ge=0.0, le=3.0, unit="m",
                                      doc="closest the robot centre may come to an obstacle "
                                          "(<= 3 m: the longest base)")
    inflation_radius_m: float = param(1.0, ge=0.0, le=10.0, unit="m",
                                      doc="where the cost reaches 0 (<= 10 m: a third of a hall)")
    cost_scaling_1_m: float = param(3.0, gt=0.0, le=100.0, unit="1/m",
                                    doc="decay rate k (<= 100: an e-fold per cm, < a cell)")
    max_free_cost: float = param(0.8, gt=0.0, lt=1.0,
                                 doc="c_max, the cost just outside the inscribed radius")

    def validate(self) -> None:
        if self.inflation_radius_m < self.inscribed_radius_m:
            raise ConfigError(f"inflation_radius_m: expected >= inscribed_radius_m "
                              f"({self.inscribed_radius_m:g} m), got {self.inflation_radius_m:g}")


class Costmap:
    """A grid of costs in [0, 1] over a rectangle of W."""

    def __init__(self, origin_m: tuple[float, float], shape: tuple[int, int],
                 config: CostmapConfig) -> None:
        self.origin_m = np.asarray(origin_m, dtype=float)
        self.config = config
        self.occupied = np.zeros(shape, dtype=bool)
        # the layers before the first inflate (no lethal cell) are made when first read
        self._cost: np.ndarray | None = None
        self._lethal = np.zeros(shape, dtype=bool)
        self._clearance: FloatArray | None = None         # inf
        self._finite_clearance: FloatArray | None = None  # 1e3: inf is not interpolable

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
        """The cost layer; it is computed when first read (the band's rolling windows are read
        for their clearance only), in one array: each cell's c_max exp(-k c), 0 beyond the
        free reach, LETHAL on the lethal cells."""
        if self._cost is None:
            c = self.config
            cost = np.multiply(-c.cost_scaling_1_m, self.clearance)
            np.exp(cost, out=cost)
            cost *= c.max_free_cost
            free_reach = c.inflation_radius_m - c.inscribed_radius_m
            np.copyto(cost, 0.0, where=~(self.clearance <= free_reach))
            np.copyto(cost, LETHAL, where=self._lethal)
            self._cost = cost
        return self._cost

    @cost.setter
    def cost(self, value: np.ndarray) -> None:
        self._cost = value

    @property
    def clearance(self) -> FloatArray:
        """Distance (m) from each cell to the nearest lethal one; inf on a map without any."""
        if self._clearance is None:
            self._clearance = np.full(self.shape, math.inf)
        return self._clearance

    @property
    def clearance_grid(self) -> FloatArray:
        """The clearance layer as :meth:`clearance_at` interpolates it: 1e3 m in place of the
        inf of a map without a lethal cell (inf is not interpolable)."""
        if self._finite_clearance is None:
            self._finite_clearance = np.full(self.shape, 1e3)
        return self._finite_clearance

    @property
    def frame(self) -> tuple[float, float, float]:
        """(x0, y0, s): the grid's origin and cell size in m, as the kernels take them."""
        return float(self.origin_m[0]), float(self.origin_m[1]), self.config.resolution_m

    @property
    def grid(self) -> GridFrame:
        """The cells' frame in W (shared with the time-indexed occupancy)."""
        return GridFrame((float(self.origin_m[0]), float(self.origin_m[1])),
                         self.config.resolution_m, self.shape)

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
        _mark_points(self.occupied, _points(points_m), *self.frame)

    def mark_discs(self, points_m: ArrayLike, radius_m: float) -> None:
        """Mark every cell whose centre is within ``radius_m`` of one of the points (on the
        map): the seed cells dilated by a disc of ``int(radius_m / s)`` cells."""
        radius_cells = int(radius_m / self.config.resolution_m)
        _mark_discs(self.occupied, _points(points_m), *self.frame, radius_cells)

    def mark_segments(self, segments_m: ArrayLike) -> None:
        """Mark the cells along line segments (N, 2, 2) as obstacles (sampled at half a cell)."""
        segments = np.ascontiguousarray(segments_m, dtype=float).reshape(-1, 2, 2)
        _mark_segments(self.occupied, segments, *self.frame)

    def mark_polygons(self, polygons_m: ArrayLike) -> None:
        """Mark the cells whose centres lie inside convex polygons (M, K, 2), counter-clockwise,
        and their outlines (so thin polygons are never missed)."""
        polygons = np.asarray(polygons_m, float).reshape(-1, *np.shape(polygons_m)[-2:])
        if not np.isfinite(polygons).all():
            raise ValueError("polygons_m: expected finite corners, got NaN or inf")
        _mark_polygons(self.occupied, np.ascontiguousarray(polygons), *self.frame)

    def inflate(self, footprint_r: ArrayLike | None = None, heading_rad: float = 0.0) -> None:
        """Recompute the layers from the occupied cells (the inflation laws above; the cost
        layer when it is next read): by the inscribed radius, or exactly by a footprint
        (corners (K, 2) in R) at a heading."""
        c = self.config
        if footprint_r is None:
            distance = distance_cells(~self.occupied, c.resolution_m)
            lethal = distance <= c.inscribed_radius_m
            self._clearance = distance - c.inscribed_radius_m
        else:
            lethal = footprint_dilation(self.occupied, footprint_r, heading_rad, c.resolution_m)
            self._clearance = distance_cells(~lethal, c.resolution_m)
        # distances to a cell are finite; without one, 1e3 is made when read
        self._finite_clearance = self._clearance if lethal.any() else None
        self._lethal, self._cost = lethal, None

    def clearance_at(self, points_m: ArrayLike) -> FloatArray:
        """The clearance field (m) at points (N, 2) in W, bilinear between cell centres;
        0 outside the map (the map's edge is as far as the robot may go)."""
        return _clearance_at(self.clearance_grid, _points(points_m), *self.frame)

    def lethal(self, cell: tuple[int, int]) -> bool:
        return bool(self.cost[cell] >= LETHAL)


def _points(points_m: ArrayLike) -> FloatArray:
    return np.ascontiguousarray(points_m, dtype=float).reshape(-1, 2)


# ---------------------------------------------------------------------- rasterising kernels

@njit(cache=True)
def cell_of(rows: int, cols: int, x: float, y: float, x0: float, y0: float,
            s: float) -> tuple[int, int]:
    """The cell (row, column) of a map (rows x cols, origin (x0, y0), cell size s) that holds
    the point (x, y): (floor((y - y0) / s), floor((x - x0) / s)); (-1, -1) if it is off the
    map (NaN is)."""
    u, v = (y - y0) / s, (x - x0) / s
    if 0.0 <= u < rows and 0.0 <= v < cols:
        return int(u), int(v)
    return -1, -1


@njit(cache=True)
def mark(occupied: np.ndarray, x: float, y: float, x0: float, y0: float, s: float) -> None:
    """Mark the cell holding the point (x, y), if it is on the map."""
    i, j = cell_of(occupied.shape[0], occupied.shape[1], x, y, x0, y0, s)
    if i >= 0:
        occupied[i, j] = True


@njit(cache=True)
def _mark_points(occupied: np.ndarray, points: FloatArray, x0: float, y0: float,
                 s: float) -> None:
    for k in range(len(points)):
        mark(occupied, points[k, 0], points[k, 1], x0, y0, s)


@njit(cache=True)
def _mark_discs(occupied: np.ndarray, points: FloatArray, x0: float, y0: float, s: float,
                r: int) -> None:
    for k in range(len(points)):
        mark_disc(occupied, points[k, 0], points[k, 1], x0, y0, s, r)


@njit(cache=True)
def mark_disc(occupied: np.ndarray, x: float, y: float, x0: float, y0: float, s: float,
              r: int) -> None:
    """Every cell (i + di, j + dj), di^2 + dj^2 <= r^2, around the cell (i, j) of the point
    (x, y), if it is on the map."""
    rows, cols = occupied.shape
    i, j = cell_of(rows, cols, x, y, x0, y0, s)
    if i < 0:
        return
    for di in range(-r, r + 1):
        for dj in range(-r, r + 1):
            if di * di + dj * dj <= r * r and 0 <= i + di < rows and 0 <= j + dj < cols:
                occupied[i + di, j + dj] = True


@njit(cache=True)
def _mark_segment(occupied: np.ndarray, ax: float, ay: float, bx: float, by: float,
                  x0: float, y0: float, s: float) -> None:
    """The cells of n >= 2 points a + k/(n-1) (b - a), k = 0..n-1, at most half a cell apart."""
    dx, dy = bx - ax, by - ay
    n = max(2, math.ceil(math.hypot(dx, dy) / (0.5 * s)) + 1)
    for k in range(n):
        t = k / (n - 1)
        mark(occupied, ax + t * dx, ay + t * dy, x0, y0, s)


@njit(cache=True)
def _mark_segments(occupied: np.ndarray, segments: FloatArray, x0: float, y0: float,
                   s: float) -> None:
    for k in range(len(segments)):
        a, b = segments[k, 0], segments[k, 1]
        _mark_segment(occupied, a[0], a[1], b[0], b[1], x0, y0, s)


@njit(cache=True)
def _inside(poly: FloatArray, x: float, y: float) -> bool:
    """(x, y) is on the inner side of every edge e = p_{k+1} - p_k of a counter-clockwise
    polygon: e_x (y - p_y) - e_y (x - p_x) >= 0."""
    corners = len(poly)
    for k in range(corners):
        a, b = poly[k], poly[(k + 1) % corners]
        if (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]) < 0.0:
            return False
    return True


@njit(cache=True)
def _mark_polygons(occupied: np.ndarray, polygons: FloatArray, x0: float, y0: float,
                   s: float) -> None:
    """Each polygon's outline, and the cells of its bounding box whose centres are
    :func:`_inside` it. Each edge's test is monotone in x (so is every rounding in it), so
    along a row the inside centres are one run, found from both ends of the box. Polygons
    whose box is more than a cell off the map mark nothing and are skipped."""
    rows, cols = occupied.shape
    for poly in polygons:
        lo_x, lo_y = poly[:, 0].min(), poly[:, 1].min()
        hi_x, hi_y = poly[:, 0].max(), poly[:, 1].max()
        if (hi_x < x0 - s or hi_y < y0 - s
                or lo_x > x0 + (cols + 1) * s or lo_y > y0 + (rows + 1) * s):
            continue
        for k in range(len(poly)):
            a, b = poly[k], poly[(k + 1) % len(poly)]
            _mark_segment(occupied, a[0], a[1], b[0], b[1], x0, y0, s)
        i0 = min(max(math.floor((lo_y - y0) / s), 0), rows - 1)
        i1 = min(max(math.floor((hi_y - y0) / s), 0), rows - 1)
        j0 = min(max(math.floor((lo_x - x0) / s), 0), cols - 1)
        j1 = min(max(math.floor((hi_x - x0) / s), 0), cols - 1)
        for i in range(i0, i1 + 1):
            y = y0 + (i + 0.5) * s
            first, last = j0, j1
            while first <= j1 and not _inside(poly, x0 + (first + 0.5) * s, y):
                first += 1
            while last >= first and not _inside(poly, x0 + (last + 0.5) * s, y):
                last -= 1
            occupied[i, first:last + 1] = True


# ---------------------------------------------------------------------- the clearance field

@njit(cache=True)
def bilinear_at(grid: FloatArray, x: float, y: float, x0: float, y0: float, s: float) -> float:
    """The grid's values (at the cell centres) interpolated bilinearly at (x, y) in m; 0 beyond
    the outermost centres (as ``scipy.ndimage.map_coordinates(order=1, mode="constant")``)."""
    u, v = (y - y0) / s - 0.5, (x - x0) / s - 0.5            # (row, column) coordinates
    rows, cols = grid.shape
    if not (0.0 <= u <= rows - 1 and 0.0 <= v <= cols - 1):
        return 0.0
    i, j = min(int(u), max(rows - 2, 0)), min(int(v), max(cols - 2, 0))
    fu, fv = u - i, v - j
    i1, j1 = min(i + 1, rows - 1), min(j + 1, cols - 1)
    return ((1.0 - fu) * ((1.0 - fv) * grid[i, j] + fv * grid[i, j1])
            + fu * ((1.0 - fv) * grid[i1, j] + fv * grid[i1, j1]))


@njit(cache=True)
def _clearance_at(grid: FloatArray, points: FloatArray, x0: float, y0: float,
                  s: float) -> FloatArray:
    out = np.empty(len(points))
    for k in range(len(points)):
        out[k] = bilinear_at(grid, points[k, 0], points[k, 1], x0, y0, s)
    return out


def distance_cells(free: np.ndarray, cell_m: float = 1.0) -> FloatArray:
    """For every cell, the Euclidean distance (in cells, times ``cell_m``) to the nearest False
    cell, 0 on those and inf everywhere when there is none. Exact: the root of the integer
    d^2 = di^2 + dj^2 (times ``cell_m``), the floats of ``scipy.ndimage.distance_transform_edt``
    (and of multiplying them by ``cell_m``)."""
    free = np.ascontiguousarray(free, dtype=bool)
    if free.all():
        return np.full(free.shape, math.inf)
    return _distance_cells(free, cell_m)


@njit(cache=True)
def _distance_cells(free: np.ndarray, cell_m: float) -> FloatArray:
    """Felzenszwalb & Huttenlocher, "Distance transforms of sampled functions" (2012), in
    integers. 1: g(i, j), the distance along column j to the nearest False cell (rows + cols,
    farther than any cell, where the column has none), kept (exact, in floats) in the output
    array until row i is measured. 2: along each row the distance is the
    lower envelope of the parabolas f_k(j) = (j - k)^2 + g(i, k)^2; parabola q meets the
    envelope's last one, r, at z = num / den, num = f_q + q^2 - f_r - r^2, den = 2 (q - r) > 0,
    and intersections are compared by cross-multiplying (no division, no rounding). Of a run
    of False cells along the row only its ends are parabolas: to a cell outside the run an
    end is nearer than the cells within, and the cells within are at distance 0."""
    rows, cols = free.shape
    distance = np.empty((rows, cols))         # holds g until its row is measured
    for j in range(cols):
        distance[0, j] = rows + cols if free[0, j] else 0
    for i in range(1, rows):
        for j in range(cols):
            distance[i, j] = distance[i - 1, j] + 1 if free[i, j] else 0
    for i in range(rows - 2, -1, -1):
        for j in range(cols):
            distance[i, j] = min(distance[i, j], distance[i + 1, j] + 1)
    g = np.empty(cols, dtype=np.int64)        # g(i, k) along the row
    at = np.empty(cols, dtype=np.int64)       # the parabolas' columns k along the row
    f = np.empty(cols, dtype=np.int64)        # and their g(i, k)^2
    v = np.empty(cols, dtype=np.int64)        # the envelope's parabolas, left to right
    zn = np.empty(cols, dtype=np.int64)       # where each begins: zn[k] / zd[k]
    zd = np.empty(cols, dtype=np.int64)
    for i in range(rows):
        for k in range(cols):
            g[k] = int(distance[i, k])
        n = 0
        for k in range(cols):
            if g[k] or k == 0 or k == cols - 1 or g[k - 1] or g[k + 1]:
                at[n], f[n] = k, g[k] * g[k]
                n += 1
        k, v[0] = 0, 0
        for q in range(1, n):
            while True:                       # drop the parabolas that q hides
                r = v[k]
                num = f[q] + at[q] * at[q] - f[r] - at[r] * at[r]
                den = 2 * (at[q] - at[r])
                if k == 0 or num * zd[k] > zn[k] * den:
                    break
                k -= 1
            k += 1
            v[k], zn[k], zd[k] = q, num, den
        last, k = k, 0
        for j in range(cols):
            if not g[j]:
                distance[i, j] = 0.0
                continue
            while k < last and zn[k + 1] < j * zd[k + 1]:
                k += 1
            r = v[k]
            distance[i, j] = math.sqrt((j - at[r]) * (j - at[r]) + f[r]) * cell_m
    return distance


# ---------------------------------------------------------------------- footprint inflation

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
