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

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage

from navstack.config import StrictConfig, param
from navstack.errors import PlanningError
from navstack.geometry import FloatArray
from navstack.planning.costmap import Costmap, CostmapConfig
from navstack.planning.elastic_band import BandCommand, ElasticBand, ElasticBandConfig
from navstack.planning.global_planner import GlobalPlannerConfig, make_global_planner
from navstack.planning.moving_goal import interception_time_s

FloorDisplacement = Callable[[FloatArray], FloatArray]   # points (N, 2) -> (N, 2) m in W
_SLACK_M = 1e-6     # m, margin of the bounding-box prune, far above its round-off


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
        self._window_inner_m = (np.zeros(2), np.zeros(2))   # the local window less 0.5 m
        reach = 2 * round(config.explained_within_m / config.costmap.resolution_m) + 1
        self._static_known = ndimage.maximum_filter(static.occupied, size=reach,
                                                    mode="constant", cval=False)

    # ------------------------------------------------------------------ costmaps

    def _layered(self, costmap: Costmap, obstacles: Obstacles, robot_xy: FloatArray) -> Costmap:
        if len(obstacles.cars_w):
            costmap.mark_polygons(obstacles.cars_w)
        points = np.asarray(obstacles.points_w, float).reshape(-1, 2)
        points = points[np.linalg.norm(points - robot_xy, axis=1) <= self.config.obstacle_range_m]
        if self.config.person_padding_m > 0.0:
            costmap.mark_discs(self._unexplained(points, obstacles.cars_w),
                               self.config.person_padding_m)
        costmap.mark_points(points)
        costmap.inflate(self.footprint_r, self.heading_rad)
        return costmap

    def _unexplained(self, points: FloatArray, cars_w: FloatArray) -> FloatArray:
        """The laser returns farther than ``explained_within_m`` from the static map and
        from every car: people, carts - what the robot keeps ``person_padding_m`` more
        clearance from. Returns beyond the static map count as explained."""
        ij, inside = self.static.cells_of(points)
        unexplained = inside.copy()
        unexplained[inside] = ~self._static_known[ij[inside, 0], ij[inside, 1]]
        if len(cars_w) and unexplained.any():
            reach_m = self.config.explained_within_m
            cars = np.asarray(cars_w, float)
            cars = cars[boxes_near(cars, points[unexplained], reach_m + _SLACK_M)]
            if len(cars):
                near = polygons_distance_m(cars, points[unexplained]) <= reach_m
                unexplained[np.flatnonzero(unexplained)[near]] = False
        return points[unexplained]

    def build_global(self, obstacles: Obstacles, robot_xy: ArrayLike) -> Costmap:
        costmap = Costmap(tuple(self.static.origin_m), self.static.shape, self.config.costmap)
        costmap.occupied = self.static.occupied.copy()
        self.global_map = self._layered(costmap, obstacles, np.asarray(robot_xy, float))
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
        lower = costmap.origin_m + 0.5
        upper = costmap.origin_m + np.array(costmap.shape[::-1]) * cell_m - 0.5
        self._window_inner_m = (lower, upper)
        return self.local_map

    def clearance_m(self, points_w: FloatArray) -> FloatArray:
        """The local window's clearance, the global map's beyond its edge (0.5 m margin)."""
        points = np.asarray(points_w, float).reshape(-1, 2)
        assert self.global_map is not None
        local = self.local_map
        if local is None:
            return self.global_map.clearance_at(points)
        lower, upper = self._window_inner_m
        inside = ((points >= lower) & (points <= upper)).all(axis=1)
        if inside.all():
            return local.clearance_at(points)
        out = self.global_map.clearance_at(points)
        if inside.any():
            out[inside] = local.clearance_at(points[inside])
        return out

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


def boxes_near(polygons_w: FloatArray, points_w: FloatArray, reach_m: float) -> np.ndarray:
    """Which polygons (M, K, 2) have a bounding box within ``reach_m`` (per axis) of the
    points' (N, 2) bounding box. A point is no nearer to a polygon's edges than to its box,
    so the others are farther than ``reach_m`` from every point: leaving them out of
    :func:`polygons_distance_m` changes none of the distances up to ``reach_m``."""
    lower, upper = points_w.min(axis=0) - reach_m, points_w.max(axis=0) + reach_m
    return ((polygons_w.max(axis=1) >= lower) & (polygons_w.min(axis=1) <= upper)).all(axis=1)


def polygons_distance_m(polygons_w: FloatArray, points_w: FloatArray) -> FloatArray:
    """Distance (N,) from each point to the nearest edge of any polygon (M, K, 2)."""
    a = np.asarray(polygons_w, float).reshape(-1, 2)                       # (E, 2) edge starts
    b = np.roll(np.asarray(polygons_w, float), -1, axis=1).reshape(-1, 2)  # edge ends
    ab = b - a
    rel = points_w[:, None, :] - a[None]                                   # (N, E, 2)
    t = np.clip(np.einsum("nek,ek->ne", rel, ab) / np.einsum("ek,ek->e", ab, ab), 0.0, 1.0)
    gap = rel - t[..., None] * ab
    return np.sqrt(np.einsum("nek,nek->ne", gap, gap)).min(axis=1)
