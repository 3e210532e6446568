"""Navigation to a goal that may ride on the line: costmap layers, global plan, Elastic Band.

Costmap layers, as in ROS costmap_2d, all inflated exactly by the robot's footprint at its
travel heading (:func:`navstack.planning.costmap.footprint_dilation`):

* static    - walls, columns and fixtures, rasterised once by the caller;
* cars      - the cars where the EKF's belt position p_b puts them (Eq. 2): moving obstacles;
* obstacles - laser returns of the newest sweeps within ``obstacle_range_m``; those the map
  and the cars do not explain (people, carts) are padded by ``person_padding_m`` more.

Global: A* or OMPL (``global_planner``) on the whole map at plan time, aiming at the point
where the goal will be when the robot gets there (:mod:`navstack.planning.moving_goal`).
Local: an Elastic Band (:mod:`navstack.planning.elastic_band`) re-optimised every local
cycle against a rolling window rebuilt from the newest scan and car positions (outside the
window the band sees the global map). The band is solved in the goal's frame: its end is
pinned to where the goal is now, and the goal's velocity u is fed forward, so::

    v^W = v_band + u

brings the robot to the goal with zero velocity *relative to the goal* - it arrives moving
with the car, and obstacles riding the belt stand still in that frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from scipy import ndimage

from navstack.config import StrictConfig, param
from navstack.errors import PlanningError
from navstack.geometry import FloatArray, kernel_array
from navstack.planning.costmap import Costmap, CostmapConfig, bilinear_at, cell_of, mark, mark_disc
from navstack.planning.elastic_band import BandCommand, ElasticBand, ElasticBandConfig
from navstack.planning.global_planner import GlobalPlannerConfig, make_global_planner
from navstack.planning.moving_goal import interception_time_s

FloorDisplacement = Callable[[FloatArray], FloatArray]   # points (N, 2) -> (N, 2) m in W
_SLACK_M = 1e-6     # m, margin of the bounding-box test of the cars, far above its round-off


@dataclass(frozen=True)
class NavigatorConfig(StrictConfig):
    costmap: CostmapConfig = CostmapConfig()
    planner: GlobalPlannerConfig = GlobalPlannerConfig()
    band: ElasticBandConfig = ElasticBandConfig()
    footprint_padding_m: float = param(0.05, ge=0.0, le=1.0, unit="m",
                                       doc="safety margin added to every side of the footprint")
    window_m: float = param(6.0, gt=1.0, le=100.0, unit="m",
                            doc="side of the rolling local costmap around the robot")
    obstacle_range_m: float = param(5.0, gt=0.0, le=30.0, unit="m",
                                    doc="laser returns farther from the robot are ignored")
    person_padding_m: float = param(0.3, ge=0.0, le=2.0, unit="m",
                                    doc="extra clearance from returns the map does not explain")
    explained_within_m: float = param(0.15, ge=0.0, le=1.0, unit="m",
                                      doc="a return this close to the map or a car is explained")


@dataclass(frozen=True)
class Obstacles:
    """What the robot believes is around it now (W): car outlines and laser returns."""

    cars_w: FloatArray = field(default_factory=lambda: np.zeros((0, 4, 2)))  # (M, K, 2) convex
    points_w: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))   # (N, 2)


class Navigator:
    """Plans and follows a band to a (moving) goal; one leg at a time."""

    def __init__(self, static: Costmap, footprint_r: ArrayLike, config: NavigatorConfig,
                 heading_rad: float = 0.0) -> None:
        self.static = static
        self.config = config
        corners = np.asarray(footprint_r, float)
        self.footprint_r = corners + np.sign(corners) * config.footprint_padding_m
        self.heading_rad = heading_rad
        self.planner = make_global_planner(config.planner)
        self.band = ElasticBand(config.band)
        self.global_map: Costmap | None = None
        self.local_map: Costmap | None = None
        self.path_w: FloatArray = np.zeros((0, 2))
        self.obstacles = Obstacles()          # the newest obstacles sensed
        self._world: tuple = ()       # the global map's clearance grid and frame (m)
        self._window: tuple = ()      # the local window's grid, frame and inner bounds (m)
        reach = 2 * round(config.explained_within_m / config.costmap.resolution_m) + 1
        self._static_known = ndimage.maximum_filter(static.occupied, size=reach,
                                                    mode="constant", cval=False)

    # ------------------------------------------------------------------ costmaps

    def _layered(self, costmap: Costmap, obstacles: Obstacles, robot_xy: FloatArray) -> Costmap:
        if len(obstacles.cars_w):
            costmap.mark_polygons(obstacles.cars_w)
        c = self.config
        padding_cells = int(c.person_padding_m / costmap.config.resolution_m) \
            if c.person_padding_m > 0.0 else -1
        _mark_returns(costmap.occupied, *costmap.frame, kernel_array(obstacles.points_w, -1, 2),
                      float(robot_xy[0]), float(robot_xy[1]), c.obstacle_range_m,
                      self._static_known, *self.static.frame, _car_array(obstacles.cars_w),
                      c.explained_within_m, padding_cells)
        costmap.inflate(self.footprint_r, self.heading_rad)
        return costmap

    def _unexplained(self, points: FloatArray, cars_w: FloatArray) -> FloatArray:
        """The laser returns farther than ``explained_within_m`` from the static map and
        from every car: people, carts - what the robot keeps ``person_padding_m`` more
        clearance from. Returns beyond the static map count as explained."""
        unexplained = _unexplained(np.ascontiguousarray(points, dtype=float),
                                   self._static_known, *self.static.frame, _car_array(cars_w),
                                   self.config.explained_within_m)
        return points[unexplained]

    def build_global(self, obstacles: Obstacles, robot_xy: ArrayLike) -> Costmap:
        costmap = Costmap(tuple(self.static.origin_m), self.static.shape, self.config.costmap)
        costmap.occupied = self.static.occupied.copy()
        self.global_map = self._layered(costmap, obstacles, np.asarray(robot_xy, float))
        self._world = (costmap.clearance_grid, *costmap.frame)
        return self.global_map

    def build_local(self, obstacles: Obstacles, robot_xy: ArrayLike) -> Costmap:
        """The rolling window around the robot, aligned with the static grid; outside the
        static map counts as occupied."""
        robot = np.asarray(robot_xy, float)
        cell_m = self.config.costmap.resolution_m
        half = round(0.5 * self.config.window_m / cell_m)
        ci, cj = self.static.cell_of(robot)
        row0, col0 = ci - half, cj - half                  # the window's first cell
        occupied = np.ones((2 * half, 2 * half), dtype=bool)
        rows = slice(max(row0, 0), min(ci + half, self.static.shape[0]))
        cols = slice(max(col0, 0), min(cj + half, self.static.shape[1]))
        if rows.start < rows.stop and cols.start < cols.stop:
            occupied[rows.start - row0:rows.stop - row0, cols.start - col0:cols.stop - col0] = \
                self.static.occupied[rows, cols]
        origin = self.static.origin_m + np.array([col0, row0]) * cell_m
        costmap = Costmap((float(origin[0]), float(origin[1])), occupied.shape,
                          self.config.costmap)
        costmap.occupied = occupied
        self.local_map = self._layered(costmap, obstacles, robot)
        x0, y0, _ = costmap.frame
        x1, y1 = x0 + occupied.shape[1] * cell_m, y0 + occupied.shape[0] * cell_m
        self._window = (costmap.clearance_grid, *costmap.frame, x0 + 0.5, y0 + 0.5, x1 - 0.5,
                        y1 - 0.5)
        return self.local_map

    def clearance_m(self, points_w: FloatArray) -> FloatArray:
        """The local window's clearance, the global map's beyond its edge (0.5 m margin)."""
        assert self.global_map is not None
        points = np.ascontiguousarray(points_w, dtype=float).reshape(-1, 2)
        if self.local_map is None:
            return self.global_map.clearance_at(points)
        return _window_clearance(points, *self._window, *self._world)

    # ------------------------------------------------------------------ planning

    def aim_point(self, robot_xy: ArrayLike, goal_xy: ArrayLike,
                  goal_velocity_w: ArrayLike) -> FloatArray:
        """Where the goal will be when the robot, at cruise speed, can be there."""
        u = np.asarray(goal_velocity_w, float)
        goal = np.asarray(goal_xy, float)
        if not u.any():
            return goal
        t = interception_time_s(robot_xy, goal, u, self.config.band.max_speed_m_s)
        return goal + u * t

    def plan(self, robot_xy: ArrayLike, goal_xy: ArrayLike, goal_velocity_w: ArrayLike,
             obstacles: Obstacles | None, heading_rad: float) -> FloatArray:
        """A new global plan to where the goal will be; resets the band. PlanningError if none.
        ``obstacles`` None: the newest ones seen before."""
        self.heading_rad = heading_rad
        self.obstacles = obstacles or self.obstacles
        robot = np.asarray(robot_xy, float)
        costmap = self.build_global(self.obstacles, robot)
        self.build_local(self.obstacles, robot)
        aim = self.aim_point(robot, goal_xy, goal_velocity_w)
        self.path_w = self.planner.plan(costmap, robot, aim)
        band_path = np.vstack([self.path_w[:-1], np.asarray(goal_xy, float)])
        self.band.reset(band_path)
        return self.path_w

    def step(self, robot_xy: ArrayLike, goal_xy: ArrayLike, goal_velocity_w: ArrayLike,
             obstacles: Obstacles | None,
             floor_displacement_m: FloorDisplacement | None = None) -> tuple[FloatArray,
                                                                              BandCommand]:
        """One local cycle: (commanded velocity in W, the band's report). ``obstacles`` is
        None when nothing new was sensed since the last cycle (the window is kept).
        ``floor_displacement_m(points)``: how far the floor under each point moved since the
        last cycle; the band rides along, as the cars beside it do."""
        if self.global_map is None:
            raise PlanningError("navigator: step() before plan()")
        if floor_displacement_m is not None:
            self.band.carry(floor_displacement_m(self.band.bubbles_m))
        if obstacles is not None:
            self.obstacles = obstacles
            self.build_local(obstacles, robot_xy)
        command = self.band.update(robot_xy, goal_xy, self.clearance_m)
        if not command.feasible:
            return np.zeros(2), command
        velocity = np.asarray(command.velocity_w, float) + np.asarray(goal_velocity_w, float)
        return velocity, command


def _car_array(cars_w: FloatArray) -> FloatArray:
    """The car outlines (M, K, 2) as the kernels take them."""
    return np.ascontiguousarray(cars_w, dtype=float).reshape(-1, *np.shape(cars_w)[-2:])


def polygons_distance_m(polygons_w: FloatArray, points_w: FloatArray) -> FloatArray:
    """Distance (N,) from each point to the nearest edge of any polygon (M, K, 2)."""
    polygons = np.ascontiguousarray(polygons_w, dtype=float)
    return _polygons_distance_m(polygons.reshape(-1, *polygons.shape[-2:]),
                                np.ascontiguousarray(points_w, dtype=float).reshape(-1, 2))


# ---------------------------------------------------------------------- kernels

@njit(cache=True)
def _polygons_distance_m(polygons: FloatArray, points: FloatArray) -> FloatArray:
    out = np.full(len(points), np.inf)
    for n in range(len(points)):
        for poly in polygons:
            out[n] = min(out[n], _edges_distance(points[n, 0], points[n, 1], poly))
    return out


@njit(cache=True)
def _edges_distance(px: float, py: float, poly: FloatArray) -> float:
    """|p - (a + t (b - a))|, t = clip((p - a).(b - a) / |b - a|^2, 0, 1), least over the
    edges a -> b of the polygon (K, 2)."""
    nearest = np.inf
    for k in range(len(poly)):
        ax, ay = poly[k, 0], poly[k, 1]
        ex, ey = poly[(k + 1) % len(poly), 0] - ax, poly[(k + 1) % len(poly), 1] - ay
        t = min(max(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        nearest = min(nearest, math.hypot(px - ax - t * ex, py - ay - t * ey))
    return nearest


@njit(cache=True)
def _unexplained(points: FloatArray, known: np.ndarray, x0: float, y0: float, s: float,
                 cars: FloatArray, reach_m: float) -> np.ndarray:
    """Which points are :func:`_is_unexplained`."""
    lower, upper = _grown_boxes(cars, reach_m)
    out = np.zeros(len(points), dtype=np.bool_)
    for n in range(len(points)):
        out[n] = _is_unexplained(points[n, 0], points[n, 1], known, x0, y0, s, cars, lower,
                                 upper, reach_m)
    return out


@njit(cache=True)
def _grown_boxes(cars: FloatArray, reach_m: float) -> tuple[FloatArray, FloatArray]:
    """The cars' bounding boxes (lower and upper corners, (M, 2) each) grown by ``reach_m``
    and a slack far above the round-off."""
    lower, upper = np.empty((len(cars), 2)), np.empty((len(cars), 2))
    for m in range(len(cars)):
        for axis in range(2):
            lower[m, axis] = cars[m, :, axis].min() - reach_m - _SLACK_M
            upper[m, axis] = cars[m, :, axis].max() + reach_m + _SLACK_M
    return lower, upper


@njit(cache=True)
def _is_unexplained(px: float, py: float, known: np.ndarray, x0: float, y0: float, s: float,
                    cars: FloatArray, lower: FloatArray, upper: FloatArray,
                    reach_m: float) -> bool:
    """Whether the point is on the map, in a cell not ``known`` (within reach of the static
    map) and farther than ``reach_m`` from every car. A car is measured only if its grown
    bounding box (:func:`_grown_boxes`) holds the point: a point is no nearer to a polygon's
    edges than to its box."""
    i, j = cell_of(known.shape[0], known.shape[1], px, py, x0, y0, s)
    if i < 0 or known[i, j]:
        return False
    for m in range(len(cars)):
        if (lower[m, 0] <= px <= upper[m, 0] and lower[m, 1] <= py <= upper[m, 1]
                and _edges_distance(px, py, cars[m]) <= reach_m):
            return False
    return True


@njit(cache=True)
def _mark_returns(occupied: np.ndarray, x0: float, y0: float, s: float, points: FloatArray,
                  robot_x: float, robot_y: float, range_m: float, known: np.ndarray,
                  kx0: float, ky0: float, ks: float, cars: FloatArray, reach_m: float,
                  padding_cells: int) -> None:
    """The obstacle layer of the laser returns within ``range_m`` of the robot (|p - r| as
    ``np.linalg.norm`` rounds it): each return's cell and, if ``padding_cells`` >= 0, the
    cells within ``padding_cells`` of those :func:`_is_unexplained` (known: the static map's
    grid with origin (kx0, ky0) and cell size ks)."""
    lower, upper = _grown_boxes(cars, reach_m)
    for n in range(len(points)):
        px, py = points[n, 0], points[n, 1]
        dx, dy = px - robot_x, py - robot_y
        if not math.sqrt(dx * dx + dy * dy) <= range_m:
            continue
        mark(occupied, px, py, x0, y0, s)
        if padding_cells >= 0 and _is_unexplained(px, py, known, kx0, ky0, ks, cars, lower,
                                                   upper, reach_m):
            mark_disc(occupied, px, py, x0, y0, s, padding_cells)


@njit(cache=True)
def _window_clearance(points: FloatArray, local: FloatArray, lx0: float, ly0: float, ls: float,
                      lower_x: float, lower_y: float, upper_x: float, upper_y: float,
                      world: FloatArray, gx0: float, gy0: float, gs: float) -> FloatArray:
    """:func:`bilinear_at` the local grid inside [lower, upper], at the global one beyond."""
    out = np.empty(len(points))
    for k in range(len(points)):
        x, y = points[k, 0], points[k, 1]
        if lower_x <= x <= upper_x and lower_y <= y <= upper_y:
            out[k] = bilinear_at(local, x, y, lx0, ly0, ls)
        else:
            out[k] = bilinear_at(world, x, y, gx0, gy0, gs)
    return out
