"""The workstation layout of Unhelkar et al. (IEEE RAM 2018), Fig. 2, loaded strictly from TOML.

A workstation beside an automotive final assembly line: one conveyor belt (frame B on its edge
alpha_b, x_B along travel, the belt occupies ``0 <= y_B <= width``), identical cars riding it
``d`` apart (Eq. 2, :class:`navstack.map.CarLine`), walls, columns and fixtures (racks, tables)
on the static floor beside it, the robot's Start (in W), Goal-A and Goal-B (in the car's frame
I, so they move with the car) and the human workers' goal locations (in W).

Geometry used by the checks and by the laser simulator:

- a wall is a polyline of segments (its centre line, in W) of thickness ``wall_thickness_m``;
  the map and the laser see the centre line, the thickness only keeps the robot clear of it;
- columns, fixtures and cars are rectangles (centre pose, length along their x, width along
  their y); a car's a-priori features in I are its 4 sides and 4 corners;
- the robot at a pose is its footprint rectangle; it "intersects" a rectangle when the convex
  polygons overlap (separating-axis test), it "crosses" a wall when its distance to a wall
  segment is below half the wall thickness. Only the obstacles within the footprint's reach
  (the distance from the pose to its farthest corner) get these tests: the reach tests are
  plain-float distances with a slack (1 um) far above their round-off, so they never drop an
  obstacle the exact tests would find.

Cars form an unbounded line (index i may be negative: car -1 is ahead of car 0); the cars
present at belt position p_b are those whose centre lies within the belt's extent
``start_m <= x_B <= end_m``.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from humans.library import MIN_CHORD_M
from navstack.config import StrictConfig, from_table, param, read_toml
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D, wrap_angle, wrap_scalar
from navstack.map import CarLine, FeatureSet, Segment, StaticMap
from navstack.robot import ROB_AT_WORK_3, SwerveGeometry
from navstack.surface import Belt, SpeedChange, SpeedSchedule, Surface

C = TypeVar("C", bound=StrictConfig)

_COORD = 1000.0        # m, bound on any coordinate in a layout
_EPS = 1e-9            # m, geometric tolerance: touching is not intersecting
_PRUNE_M = 1e-6        # m, slack of the reach tests, far above their round-off


def default_layout_path() -> Path:
    """The default workstation (Fig. 2): ``data/layouts/workstation.toml`` in the repository."""
    return Path(__file__).resolve().parents[1] / "data" / "layouts" / "workstation.toml"


# --------------------------------------------------------------------------- values


def rectangle_corners(pose: Pose2D, length_m: float, width_m: float) -> FloatArray:
    """Corners (4, 2), counter-clockwise, of a rectangle centred at ``pose`` (its parent frame)."""
    hl, hw = 0.5 * length_m, 0.5 * width_m
    return pose.transform([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])


def _polygon_sides(corners: FloatArray) -> tuple[Segment, ...]:
    ends = np.roll(corners, -1, axis=0)
    return tuple(Segment((float(a[0]), float(a[1])), (float(b[0]), float(b[1])))
                 for a, b in zip(corners, ends, strict=True))


@dataclass(frozen=True)
class Box:
    """A rectangular obstacle (column or fixture): centre pose in W, length along its x (m)."""

    name: str
    pose_w: Pose2D
    length_m: float
    width_m: float
    kind: str = "column"

    @property
    def corners_w(self) -> FloatArray:
        return rectangle_corners(self.pose_w, self.length_m, self.width_m)

    @property
    def sides_w(self) -> tuple[Segment, ...]:
        return _polygon_sides(self.corners_w)


@dataclass(frozen=True)
class HumanGoal:
    """A location a human worker walks to (W, m)."""

    name: str
    x_m: float
    y_m: float

    @property
    def position_w(self) -> FloatArray:
        return np.array([self.x_m, self.y_m])


def car_features_i(length_m: float, width_m: float) -> FeatureSet:
    """A car body's a-priori features in its frame I: 4 sides and 4 corners of its rectangle."""
    corners = rectangle_corners(Pose2D(), length_m, width_m)
    return FeatureSet(_polygon_sides(corners),
                      tuple((float(x), float(y)) for x, y in corners))


def _wall_corners(walls: tuple[Segment, ...], min_angle_rad: float = math.radians(10.0)
                  ) -> tuple[tuple[float, float], ...]:
    """Points where two wall segments share an end and turn by at least ``min_angle_rad``."""
    corners: list[tuple[float, float]] = []
    for i, a in enumerate(walls):
        for b in walls[i + 1:]:
            for pa in (a.start, a.end):
                for pb in (b.start, b.end):
                    if math.dist(pa, pb) > 1e-6:
                        continue
                    da = np.subtract(a.end, a.start) / a.length_m
                    db = np.subtract(b.end, b.start) / b.length_m
                    if abs(_cross(da, db)) >= math.sin(min_angle_rad) and all(
                            math.dist(pa, c) > 1e-6 for c in corners):
                        corners.append((float(pa[0]), float(pa[1])))
    return tuple(corners)


@dataclass(frozen=True)
class Layout:
    """A workstation: static features in W, one belt with its cars, robot and human goals."""

    name: str
    walls: tuple[Segment, ...]          # centre lines in W
    wall_thickness_m: float
    columns: tuple[Box, ...]
    fixtures: tuple[Box, ...]
    belt: Belt
    cars: CarLine
    start_w: Pose2D                     # robot Start, on the static floor
    goal_a_i: Pose2D                    # Goal-A in the car's frame I, on the belt
    goal_b_i: Pose2D | None = None      # Goal-B in I (far side of the car), optional
    human_goals: tuple[HumanGoal, ...] = ()
    source: Path | None = None
    downstream_limit_x_b_m: float = math.inf   # the station ends here along the line (x_B)

    @property
    def boxes(self) -> tuple[Box, ...]:
        return self.columns + self.fixtures

    @property
    def human_goal_points_w(self) -> FloatArray:
        """Human goal locations (N, 2) in W."""
        return np.array([g.position_w for g in self.human_goals]).reshape(-1, 2)

    def surface(self) -> Surface:
        return Surface((self.belt,))

    def static_features_w(self) -> FeatureSet:
        """Wall segments, the sides of every column and fixture; wall and box corners."""
        segments = self.walls + tuple(s for box in self.boxes for s in box.sides_w)
        corners = _wall_corners(self.walls) + tuple(
            (float(x), float(y)) for box in self.boxes for x, y in box.corners_w)
        return FeatureSet(segments, corners)

    def static_map(self) -> StaticMap:
        return StaticMap(self.static_features_w(), self.belt, self.cars)

    def cars_on_belt(self, p_b_m: float) -> tuple[int, ...]:
        """Indices of the cars whose centre is within the belt's extent at belt position p_b."""
        return tuple(self._cars_on_belt_range(p_b_m))

    def _cars_on_belt_range(self, p_b_m: float) -> range:
        base = p_b_m + self.cars.first_car_x_b_m
        first = math.ceil((base - self.belt.end_m) / self.cars.spacing_m - 1e-12)
        last = math.floor((base - self.belt.start_m) / self.cars.spacing_m + 1e-12)
        return range(first, last + 1)

    def car_corners_w(self, index: int, p_b_m: float) -> FloatArray:
        return rectangle_corners(self.cars.car_pose_w(index, p_b_m), self.cars.car_length_m,
                                 self.cars.car_width_m)

    def obstacle_segments_w(self, p_b_m: float) -> FloatArray:
        """Segments (N, 2, 2) in W for ray casting: walls, columns, fixtures, then the cars
        (4 sides each, in the order of :meth:`cars_on_belt`) at belt position ``p_b_m``."""
        corners = self.cars_corners_w(self.cars_on_belt(p_b_m), p_b_m)
        static = self._static_segments_w
        segments = np.empty((len(static) + 4 * len(corners), 2, 2))
        segments[:len(static)] = static
        sides = segments[len(static):].reshape(-1, 4, 2, 2)
        sides[:, :, 0] = corners
        sides[:, :3, 1] = corners[:, 1:]
        sides[:, 3, 1] = corners[:, 0]
        return segments

    def car_centres_w(self, indices: Sequence[int], p_b_m: float) -> FloatArray:
        """Centres (N, 2) in W of the cars ``indices``: Eq. 2, ``R(frame) (x_b_i, y_c) +
        frame.position`` with x_b_i = p_b + s_0 - i d, in the order ``car_pose_w`` has it."""
        cars, frame = self.cars, self.belt.frame_w
        along_b = p_b_m + cars.first_car_x_b_m - cars.spacing_m * np.asarray(indices, float)
        c, s = math.cos(frame.theta), math.sin(frame.theta)
        centres = np.empty((len(along_b), 2))
        centres[:, 0] = (c * along_b - s * cars.lateral_y_b_m) + frame.x
        centres[:, 1] = (s * along_b + c * cars.lateral_y_b_m) + frame.y
        return centres

    def cars_corners_w(self, indices: Sequence[int], p_b_m: float) -> FloatArray:
        """:meth:`car_corners_w` of the cars ``indices``, shape (N, 4, 2), in one batch: the
        cars share the heading, so the corners about their centre are computed once."""
        return self.car_centres_w(indices, p_b_m)[:, None, :] + self._car_corners_about_centre

    @cached_property
    def _car_corners_about_centre(self) -> FloatArray:
        """A car's corners (4, 2) about its centre, turned to its heading in W."""
        cars = self.cars
        heading = Pose2D(0.0, 0.0, wrap_scalar(self.belt.frame_w.theta + cars.yaw_on_belt_rad))
        hl, hw = 0.5 * cars.car_length_m, 0.5 * cars.car_width_m
        return np.array(heading.transform_xy([(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]))

    def obstacle_circles_w(self) -> FloatArray:
        """No people in a bare layout (see :mod:`hrc.experiments.factory` for a worker)."""
        return np.zeros((0, 3))

    def with_speed(self, schedule: SpeedSchedule) -> Layout:
        """This layout with the belt (and so the cars) running on ``schedule``."""
        belt = dataclasses.replace(self.belt, speed=schedule)
        return dataclasses.replace(self, belt=belt, cars=dataclasses.replace(self.cars, belt=belt))

    @cached_property
    def _static_segments_w(self) -> FloatArray:
        segments = self.static_features_w().segments
        return np.array([s.points for s in segments], dtype=float).reshape(-1, 2, 2)

    def goal_a_w(self, p_b_m: float, car_index: int = 0) -> Pose2D:
        """Goal-A in W when the belt position is ``p_b_m`` (it rides with car ``car_index``)."""
        return self.cars.car_pose_w(car_index, p_b_m).compose(self.goal_a_i)

    def goal_b_w(self, p_b_m: float, car_index: int = 0) -> Pose2D:
        """Goal-B in W; a ConfigError if the layout defines none."""
        if self.goal_b_i is None:
            raise ConfigError(f"{self.source or self.name}: goal_b: this layout has no Goal-B")
        return self.cars.car_pose_w(car_index, p_b_m).compose(self.goal_b_i)

    def belt_polygon_w(self) -> FloatArray:
        """Corners (4, 2) in W of the belt strip over its extent, counter-clockwise."""
        b = self.belt
        return b.frame_w.transform([[b.start_m, 0.0], [b.end_m, 0.0], [b.end_m, b.width_m],
                                    [b.start_m, b.width_m]])

    def footprint_conflict(self, pose_w: Pose2D, footprint_r: ArrayLike | None = None,
                           p_b_m: float = 0.0) -> str | None:
        """What a robot footprint (corners (4, 2) in R, counter-clockwise; default Rob@Work 3)
        at ``pose_w`` hits, or None if it is free: a wall (closer than half its thickness to
        its centre line), a column, a fixture or a car on the belt at ``p_b_m``."""
        footprint = np.asarray(ROB_AT_WORK_3.footprint_r if footprint_r is None
                               else footprint_r, dtype=float)
        walls, boxes, cars = self._within_reach(pose_w, footprint, p_b_m)
        if not (walls or boxes or cars):
            return None
        poly = pose_w.transform(footprint)
        half = 0.5 * self.wall_thickness_m
        for k in walls:
            wall = self.walls[k]
            if _segment_polygon_distance(wall.points, poly) < half + _EPS:
                (x0, y0), (x1, y1) = wall.start, wall.end
                return (f"wall segment {k} ({x0:g}, {y0:g})-({x1:g}, {y1:g}) of thickness "
                        f"{self.wall_thickness_m:g} m")
        for box in boxes:
            if _convex_overlap(poly, box.corners_w):
                return f"{box.kind} '{box.name}'"
        reach = 0.5 * math.hypot(self.cars.car_length_m, self.cars.car_width_m) + \
            float(np.max(np.hypot(*(poly - pose_w.position).T)))
        for i in cars:
            car_w = self.cars.car_pose_w(i, p_b_m)
            if car_w.distance_to(pose_w) > reach:
                continue            # too far apart to touch
            if _convex_overlap(poly, rectangle_corners(car_w, self.cars.car_length_m,
                                                       self.cars.car_width_m)):
                return f"car {i} (at p_b = {p_b_m:g} m)"
        return None

    def _within_reach(self, pose_w: Pose2D, footprint_r: FloatArray, p_b_m: float
                      ) -> tuple[list[int], list[Box], list[int]]:
        """The walls (indices), boxes and cars (indices) a footprint at ``pose_w`` may hit:
        those within its reach, the distance to its farthest corner plus ``_PRUNE_M``. A wall
        or box whose bounding circle is out of reach is passed over before its exact test.

        Each test is written ``not distance > reach``, so a NaN pose keeps every obstacle."""
        reach = max(math.hypot(x, y) for x, y in footprint_r.tolist()) + _PRUNE_M
        x, y, half = pose_w.x, pose_w.y, 0.5 * self.wall_thickness_m
        walls = [k for k, (wall, (cx, cy, radius)) in enumerate(self._wall_circles)
                 if not math.hypot(x - cx, y - cy) - radius > reach + half + _PRUNE_M
                 and not _point_segment_distance((x, y), wall.start, wall.end) > reach + half]
        boxes = [box for box, (cx, cy, radius) in self._box_circles
                 if not math.hypot(x - cx, y - cy) - radius > reach + _PRUNE_M
                 and not _rectangle_gap(x, y, box.pose_w, box.length_m, box.width_m) > reach]
        return walls, boxes, self._cars_within(pose_w, reach, p_b_m)

    @cached_property
    def _wall_circles(self) -> tuple[tuple[Segment, tuple[float, float, float]], ...]:
        """Each wall with its bounding circle (centre x, y, radius; m, W)."""
        return tuple((wall, (0.5 * (wall.start[0] + wall.end[0]),
                             0.5 * (wall.start[1] + wall.end[1]), 0.5 * wall.length_m))
                     for wall in self.walls)

    @cached_property
    def _box_circles(self) -> tuple[tuple[Box, tuple[float, float, float]], ...]:
        """Each column and fixture with its bounding circle (centre x, y, radius; m, W)."""
        return tuple((box, (box.pose_w.x, box.pose_w.y,
                            0.5 * math.hypot(box.length_m, box.width_m)))
                     for box in self.boxes)

    def _cars_within(self, pose_w: Pose2D, distance_m: float, p_b_m: float) -> list[int]:
        """The cars of :meth:`cars_on_belt` whose rectangle may be within ``distance_m`` of
        ``pose_w``, tested in B, where car i is centred at (p_b + s_0 - i d, y_c) (Eq. 2);
        only the indices near the robot's x_B (and one more each side) are tested."""
        cars, frame = self.cars, self.belt.frame_w
        c, s = math.cos(frame.theta), math.sin(frame.theta)
        dx, dy = pose_w.x - frame.x, pose_w.y - frame.y
        robot_x_b, robot_y_b = c * dx + s * dy, c * dy - s * dx
        along_m = distance_m + 0.5 * math.hypot(cars.car_length_m, cars.car_width_m)
        indices = self._cars_on_belt_range(p_b_m)
        if math.isfinite(robot_x_b):
            base = p_b_m + cars.first_car_x_b_m - robot_x_b
            first = math.floor((base - along_m) / cars.spacing_m) - 1
            last = math.ceil((base + along_m) / cars.spacing_m) + 1
            indices = range(max(indices.start, first), min(indices.stop, last + 1))
        near = []
        for i in indices:
            car_x_b = p_b_m + cars.first_car_x_b_m - i * cars.spacing_m
            if abs(robot_x_b - car_x_b) > along_m:
                continue            # too far along the belt, whatever the car's yaw
            car_b = Pose2D(car_x_b, cars.lateral_y_b_m, cars.yaw_on_belt_rad)
            if not _rectangle_gap(robot_x_b, robot_y_b, car_b, cars.car_length_m,
                                  cars.car_width_m) > distance_m:
                near.append(i)
        return near


# --------------------------------------------------------------------------- geometry tests


def _convex_overlap(a: ArrayLike, b: ArrayLike) -> bool:
    """Do two convex polygons (N, 2) overlap by more than the tolerance (separating axes)?
    Plain floats: the footprint check runs it at 20 Hz on quadrilaterals."""
    a, b = np.asarray(a, float).tolist(), np.asarray(b, float).tolist()
    for poly in (a, b):
        for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1], strict=True):
            nx, ny = y0 - y1, x1 - x0                   # the edge's normal
            norm = math.hypot(nx, ny)
            if norm < 1e-15:
                continue
            pa = [(x * nx + y * ny) / norm for x, y in a]
            pb = [(x * nx + y * ny) / norm for x, y in b]
            if max(pa) <= min(pb) + _EPS or max(pb) <= min(pa) + _EPS:
                return False
    return True


def _point_segment_distance(p: Sequence[float], a: Sequence[float], b: Sequence[float]
                            ) -> float:
    """Distance (m) from the point p to the segment a-b (each an (x, y) pair), in plain
    floats: the reach tests call it in loops, the geometry tests on polygon corners."""
    (x, y), (ax, ay), (bx, by) = p, a, b
    dx, dy = bx - ax, by - ay
    s = min(max(((x - ax) * dx + (y - ay) * dy) / max(dx * dx + dy * dy, 1e-30), 0.0), 1.0)
    return math.hypot(x - ax - s * dx, y - ay - s * dy)


def _rectangle_gap(x: float, y: float, pose: Pose2D, length_m: float, width_m: float
                   ) -> float:
    """Distance (m) from the point (x, y) to a rectangle centred at ``pose`` in the point's
    frame, 0 inside it, in plain floats (for the reach tests)."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    dx, dy = x - pose.x, y - pose.y
    along, across = abs(c * dx + s * dy), abs(c * dy - s * dx)
    return math.hypot(max(along - 0.5 * length_m, 0.0), max(across - 0.5 * width_m, 0.0))


def _cross(u: FloatArray, v: FloatArray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def _segments_cross(p: FloatArray, q: FloatArray, a: FloatArray, b: FloatArray) -> bool:
    d1, d2 = _cross(b - a, p - a), _cross(b - a, q - a)
    d3, d4 = _cross(q - p, a - p), _cross(q - p, b - p)
    return d1 * d2 < 0 and d3 * d4 < 0


def _inside_convex(p: FloatArray, poly: FloatArray) -> bool:
    """Is p inside (or on) a counter-clockwise convex polygon?"""
    ends = np.roll(poly, -1, axis=0)
    return all(_cross(b - a, p - a) >= -_EPS for a, b in zip(poly, ends, strict=True))


def _segment_polygon_distance(segment: FloatArray, poly: FloatArray) -> float:
    """Distance (m) from a segment (2, 2) to a convex polygon (N, 2), 0 when they meet."""
    p, q = segment
    ends = np.roll(poly, -1, axis=0)
    if _inside_convex(p, poly) or _inside_convex(q, poly) or any(
            _segments_cross(p, q, a, b) for a, b in zip(poly, ends, strict=True)):
        return 0.0
    return min([_point_segment_distance(x, a, b) for a, b in zip(poly, ends, strict=True)
                for x in (p, q)] + [_point_segment_distance(v, p, q) for v in poly])


# --------------------------------------------------------------------------- file schema


def required(*, unit: str = "", ge: float | None = None, gt: float | None = None,
              le: float | None = None, doc: str = "") -> Any:
    """A config field without default: the key must be in the file."""
    return dataclasses.field(metadata={"unit": unit, "ge": ge, "gt": gt, "le": le, "lt": None,
                                       "choices": None, "doc": doc})


@dataclass(frozen=True, kw_only=True)
class _Root(StrictConfig):
    name: str = required(doc="name of the layout")
    wall_thickness_m: float = required(unit="m", ge=0.0, le=5.0,
                                        doc="thickness of every wall")


@dataclass(frozen=True, kw_only=True)
class _Pose(StrictConfig):
    x_m: float = required(unit="m", ge=-_COORD, le=_COORD)
    y_m: float = required(unit="m", ge=-_COORD, le=_COORD)
    yaw_deg: float = required(unit="deg", ge=-360.0, le=360.0)


@dataclass(frozen=True, kw_only=True)
class _Belt(StrictConfig):
    x_m: float = required(unit="m", ge=-_COORD, le=_COORD, doc="origin of B (on alpha_b)")
    y_m: float = required(unit="m", ge=-_COORD, le=_COORD, doc="origin of B (on alpha_b)")
    yaw_deg: float = required(unit="deg", ge=-360.0, le=360.0, doc="direction of travel")
    width_m: float = required(unit="m", gt=0.0, le=50.0, doc="alpha_b to beta_b")
    start_m: float = required(unit="m", ge=-10 * _COORD, le=10 * _COORD, doc="extent, x_B")
    end_m: float = required(unit="m", ge=-10 * _COORD, le=10 * _COORD, doc="extent, x_B")
    speed_m_s: float = required(unit="m/s", ge=-1.0, le=1.0, doc="initial signed speed")
    name: str = param("belt")

    def validate(self) -> None:
        if not self.end_m > self.start_m:
            raise ConfigError(f"end_m: expected a number > start_m = {self.start_m:g} m, "
                              f"got {self.end_m:g}")


@dataclass(frozen=True, kw_only=True)
class _SpeedChange(StrictConfig):
    t_s: float = required(unit="s", ge=0.0, le=86400.0,
                           doc="time the change starts (within a day: every run's horizon)")
    speed_m_s: float = required(unit="m/s", ge=-1.0, le=1.0, doc="signed speed after it")
    ramp_s: float = param(0.0, unit="s", ge=0.0, le=600.0,
                          doc="duration of the linear ramp (a belt ramps in seconds, <= 10 min)")


@dataclass(frozen=True, kw_only=True)
class _Cars(StrictConfig):
    length_m: float = required(unit="m", gt=0.0, le=20.0)
    width_m: float = required(unit="m", gt=0.0, le=10.0)
    spacing_m: float = required(unit="m", gt=0.0, le=10 * _COORD, doc="d, centre to centre")
    first_car_x_b_m: float = required(unit="m", ge=-10 * _COORD, le=10 * _COORD,
                                       doc="s_0: car 0's x_B at p_b = 0")
    lateral_y_b_m: float = required(unit="m", ge=-_COORD, le=_COORD, doc="y_c, car centre")
    yaw_deg: float = param(0.0, unit="deg", ge=-360.0, le=360.0, doc="psi_c, yaw on the belt")

    @property
    def extent_b_m(self) -> tuple[float, float]:
        """Half extents of a car's rectangle along x_B and y_B."""
        c, s = abs(math.cos(math.radians(self.yaw_deg))), abs(math.sin(math.radians(self.yaw_deg)))
        return (0.5 * (self.length_m * c + self.width_m * s),
                0.5 * (self.length_m * s + self.width_m * c))

    def validate(self) -> None:
        along = 2.0 * self.extent_b_m[0]
        if not self.spacing_m > along:
            raise ConfigError(f"spacing_m: expected a number > the car's length along the belt "
                              f"({along:g} m) so cars do not overlap, got {self.spacing_m:g}")


@dataclass(frozen=True, kw_only=True)
class _Wall(StrictConfig):
    points_m: tuple[tuple[float, float], ...] = required(
        unit="m", ge=-_COORD, le=_COORD, doc="polyline [[x, y], ...] in W")

    def validate(self) -> None:
        if len(self.points_m) < 2:
            raise ConfigError(f"points_m: expected at least 2 points, got {len(self.points_m)}")
        for k in range(len(self.points_m) - 1):
            if math.dist(self.points_m[k], self.points_m[k + 1]) < 1e-6:
                raise ConfigError(f"points_m: expected distinct consecutive points, points {k} "
                                  f"and {k + 1} coincide")


@dataclass(frozen=True, kw_only=True)
class _Box(StrictConfig):
    name: str = param("")
    x_m: float = required(unit="m", ge=-_COORD, le=_COORD, doc="centre in W")
    y_m: float = required(unit="m", ge=-_COORD, le=_COORD, doc="centre in W")
    yaw_deg: float = param(0.0, unit="deg", ge=-360.0, le=360.0)
    length_m: float = required(unit="m", gt=0.0, le=100.0, doc="along its x")
    width_m: float = required(unit="m", gt=0.0, le=100.0, doc="along its y")


@dataclass(frozen=True, kw_only=True)
class _Fixture(_Box):
    kind: str = param("fixture", doc="rack, table, ... (free text)")


@dataclass(frozen=True, kw_only=True)
class _Station(StrictConfig):
    downstream_limit_x_b_m: float = required(
        unit="m", ge=-10 * _COORD, le=10 * _COORD,
        doc="x_B where the next station begins: the robot never goes past it")


@dataclass(frozen=True, kw_only=True)
class _HumanGoal(StrictConfig):
    name: str = required()
    x_m: float = required(unit="m", ge=-_COORD, le=_COORD)
    y_m: float = required(unit="m", ge=-_COORD, le=_COORD)


_TABLES = {"belt": True, "cars": True, "start": True, "goal_a": True, "goal_b": False,
           "station": False}
_ARRAYS = ("walls", "columns", "fixtures", "human_goals")


def table_of(cls: type[C], table: Any, source: str, key: str, extra: tuple[str, ...] = ()) -> C:
    """``from_table`` plus required keys and a hint for near-miss keys (``width_cm``)."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"{source}: {key}: expected a table [{key}], got {table!r}")
    prefix = f"{key}." if key else ""
    names = [f.name for f in dataclasses.fields(cls)]
    expected = sorted([*names, *extra])
    unknown = sorted(set(table) - set(expected))
    if unknown:
        near = difflib.get_close_matches(unknown[0], expected, n=1, cutoff=0.6)
        hint = f" (did you mean '{near[0]}'? every quantity carries its unit in its key)" \
            if near else ""
        raise ConfigError(f"{source}: unknown key '{prefix}{unknown[0]}'{hint}; expected one of "
                          + ", ".join(expected))
    for f in dataclasses.fields(cls):
        if f.default is dataclasses.MISSING and f.name not in table:
            what = dict((k, e) for k, e, _ in cls.describe())[f.name]
            raise ConfigError(f"{source}: missing key '{prefix}{f.name}' (expected {what})")
    return from_table(cls, {k: v for k, v in table.items() if k not in extra}, source, prefix)


def array_of(data: Mapping[str, Any], key: str, source: str) -> list[tuple[str, Any]]:
    """The tables of an array of tables ``[[key]]``, each with its dotted key."""
    value = data.get(key, [])
    if not isinstance(value, list):
        raise ConfigError(f"{source}: {key}: expected an array of tables [[{key}]], "
                          f"got {value!r}")
    return [(f"{key}[{i}]", item) for i, item in enumerate(value)]


def _rad(yaw_deg: float) -> float:
    return float(wrap_angle(math.radians(yaw_deg)))


def _pose(p: _Pose) -> Pose2D:
    return Pose2D(p.x_m, p.y_m, _rad(p.yaw_deg))


def _where(pose: Pose2D) -> str:
    return f"x_W = {pose.x:.3g} m, y_W = {pose.y:.3g} m, yaw {math.degrees(pose.theta):.3g} deg"


def load_layout(path: str | Path, geometry: SwerveGeometry = ROB_AT_WORK_3,
                extra_tables: tuple[str, ...] = ()) -> Layout:
    """Load and check a layout; every error is one line naming the file and the dotted key.

    ``geometry`` gives the robot footprint used to check Start, Goal-A and Goal-B;
    ``extra_tables`` are top-level tables a richer format reads itself (they are let through).
    """
    path = Path(path)
    source = str(path)
    data = read_toml(path)
    if isinstance(data.get("belt"), list) or "belts" in data:
        n = len(data["belt"]) if isinstance(data.get("belt"), list) else "several"
        raise ConfigError(f"{source}: belt: a layout has exactly one belt; expected one [belt] "
                          f"table, got {n} belts")
    root = table_of(_Root, data, source, "", extra=(*_TABLES, *_ARRAYS, *extra_tables))
    for key, required in _TABLES.items():
        if required and key not in data:
            raise ConfigError(f"{source}: missing table [{key}]")

    belt_cfg = table_of(_Belt, data["belt"], source, "belt", extra=("speed_changes",))
    changes = [table_of(_SpeedChange, t, source, k)
               for k, t in array_of(data["belt"], "speed_changes", source)]
    for k, (a, b) in enumerate(itertools.pairwise(changes), start=1):
        if b.t_s < a.t_s + a.ramp_s:
            raise ConfigError(f"{source}: belt.speed_changes[{k}].t_s: expected a time >= "
                              f"{a.t_s + a.ramp_s:g} s (after the previous ramp), got {b.t_s:g}")
    belt = Belt(Pose2D(belt_cfg.x_m, belt_cfg.y_m, _rad(belt_cfg.yaw_deg)),
                belt_cfg.width_m,
                SpeedSchedule(belt_cfg.speed_m_s, tuple(SpeedChange(c.t_s, c.speed_m_s, c.ramp_s)
                                                        for c in changes)),
                belt_cfg.start_m, belt_cfg.end_m, belt_cfg.name)

    cars_cfg = table_of(_Cars, data["cars"], source, "cars")
    half_y = cars_cfg.extent_b_m[1]
    if not half_y <= cars_cfg.lateral_y_b_m <= belt.width_m - half_y:
        raise ConfigError(f"{source}: cars.lateral_y_b_m: expected a number between {half_y:g} "
                          f"and {belt.width_m - half_y:g} m so the cars lie on the belt, got "
                          f"{cars_cfg.lateral_y_b_m:g}")
    cars = CarLine(belt, cars_cfg.length_m, cars_cfg.width_m, cars_cfg.spacing_m,
                   cars_cfg.first_car_x_b_m, cars_cfg.lateral_y_b_m,
                   _rad(cars_cfg.yaw_deg), car_features_i(cars_cfg.length_m,
                                                                   cars_cfg.width_m))

    walls_cfg = [(k, table_of(_Wall, t, source, k)) for k, t in array_of(data, "walls", source)]
    walls = tuple(Segment(tuple(a), tuple(b)) for _, w in walls_cfg
                  for a, b in itertools.pairwise(w.points_m))
    boxes: dict[str, list[tuple[str, Box]]] = {"columns": [], "fixtures": []}
    for key, cls in (("columns", _Box), ("fixtures", _Fixture)):
        for k, t in array_of(data, key, source):
            b = table_of(cls, t, source, k)
            boxes[key].append((k, Box(b.name or k, Pose2D(b.x_m, b.y_m, _rad(b.yaw_deg)),
                                      b.length_m, b.width_m,
                                      getattr(b, "kind", "column"))))
    humans = [(k, table_of(_HumanGoal, t, source, k)) for k, t in array_of(data, "human_goals",
                                                                         source)]
    poses = {key: _pose(table_of(_Pose, data[key], source, key))
             for key in _TABLES if key not in ("belt", "cars", "station") and key in data}
    station = table_of(_Station, data["station"], source, "station") if "station" in data \
        else None

    layout = Layout(root.name, walls, root.wall_thickness_m,
                    tuple(b for _, b in boxes["columns"]), tuple(b for _, b in boxes["fixtures"]),
                    belt, cars, poses["start"], poses["goal_a"], poses.get("goal_b"),
                    tuple(HumanGoal(h.name, h.x_m, h.y_m) for _, h in humans), path,
                    math.inf if station is None else station.downstream_limit_x_b_m)
    _check_placement(layout, source, walls_cfg, boxes["columns"] + boxes["fixtures"], humans,
                     geometry)
    return layout


def _check_placement(layout: Layout, source: str, walls_cfg: list[tuple[str, _Wall]],
                     boxes: list[tuple[str, Box]], humans: list[tuple[str, _HumanGoal]],
                     geometry: SwerveGeometry) -> None:
    """Cross-table checks: obstacles off the belt, Start and goals free and where they belong."""
    belt_poly = layout.belt_polygon_w()
    half = 0.5 * layout.wall_thickness_m
    for key, wall in walls_cfg:
        for a, b in itertools.pairwise(wall.points_m):
            if _segment_polygon_distance(np.array([a, b]), belt_poly) < half + _EPS:
                raise ConfigError(f"{source}: {key}.points_m: the wall {a}-{b} (thickness "
                                  f"{layout.wall_thickness_m:g} m) reaches onto the belt; "
                                  f"expected walls on the static floor")
    for key, box in boxes:
        if _convex_overlap(box.corners_w, belt_poly):
            raise ConfigError(f"{source}: {key}: {box.kind} '{box.name}' overlaps the belt; "
                              f"expected it on the static floor")
    names = [h.name for _, h in humans]
    for n, (key, h) in enumerate(humans):
        p = np.array([h.x_m, h.y_m])
        if h.name in names[:n]:
            raise ConfigError(f"{source}: {key}.name: expected a unique name, '{h.name}' repeats")
        same = next((other for _, other in humans[:n]
                     if math.dist((h.x_m, h.y_m), (other.x_m, other.y_m)) < MIN_CHORD_M), None)
        if same is not None:
            raise ConfigError(f"{source}: {key}: human goal '{h.name}' at ({h.x_m:g}, {h.y_m:g})"
                              f" m coincides with '{same.name}' (less than "
                              f"{MIN_CHORD_M * 100:g} cm apart); expected distinct locations")
        hit = next((f"{b.kind} '{b.name}'" for b in layout.boxes
                    if _inside_convex(p, b.corners_w)), None)
        if hit is None and any(_point_segment_distance(p, w.points[0], w.points[1]) < half
                               for w in layout.walls):
            hit = "a wall"
        if hit:
            raise ConfigError(f"{source}: {key}: human goal '{h.name}' at ({h.x_m:g}, "
                              f"{h.y_m:g}) m lies inside {hit}; expected free floor")

    footprint = geometry.footprint_r
    size = f"{geometry.footprint_length_m:g} x {geometry.footprint_width_m:g} m"
    checks = [("start", "Start", layout.start_w, False)]
    checks.append(("goal_a", "Goal-A", layout.goal_a_w(0.0), True))
    if layout.goal_b_i is not None:
        checks.append(("goal_b", "Goal-B", layout.goal_b_w(0.0), True))
    for key, label, pose, on_belt in checks:
        where = _where(pose) + (" with car 0 at p_b = 0" if on_belt else "")
        hit = layout.footprint_conflict(pose, footprint, 0.0)
        if hit:
            raise ConfigError(f"{source}: {key}: the robot footprint ({size}) at {label} "
                              f"({where}) intersects {hit}; expected free floor")
        poly = pose.transform(footprint)
        if on_belt and not bool(np.all(layout.belt.contains(poly))):
            raise ConfigError(f"{source}: {key}: the robot footprint ({size}) at {label} "
                              f"({where}) is not wholly on belt '{layout.belt.name}' "
                              f"(0 <= y_B <= {layout.belt.width_m:g} m); expected {label} on "
                              f"the belt")
        x_b = float(layout.belt.to_belt_frame(poly)[:, 0].max())
        if x_b >= layout.downstream_limit_x_b_m:
            raise ConfigError(f"{source}: station.downstream_limit_x_b_m: expected a limit "
                              f"downstream of the robot footprint at {label} (x_B up to "
                              f"{x_b:.3g} m{' with car 0 at p_b = 0' if on_belt else ''}), "
                              f"got {layout.downstream_limit_x_b_m:g}")
        if not on_belt and _convex_overlap(poly, belt_poly):
            raise ConfigError(f"{source}: {key}: the robot footprint ({size}) at {label} "
                              f"({where}) lies on belt '{layout.belt.name}'; expected {label} "
                              f"wholly on the static floor")
