"""A scripted worker: walks a round of waypoints in the workstation and around the car.

A stand-in for the recorded walks of the human-motion issue: the worker walks at
``speed_m_s`` from waypoint to waypoint, dwelling at each for a time drawn uniformly from
[``dwell_min_s``, ``dwell_max_s``]. A waypoint is either in W (the rack, the table) or in
the frame I of the car at the station (round its ends and along its far side), so the round
follows the line. The worker is a disc of ``radius_m`` to the laser scanners and to the
collision check, walks relative to the floor under them (standing on the belt, they ride
it), and does not take a step that would bring them nearer the robot's footprint than
``yield_distance_m`` (people do not walk into a robot). The wait is bounded: after
``give_way_s`` they walk on round the robot, sideways along its outline (to the side their
heading leans to, head-on round the nearer end, with a slight outward lean so the gap never
shrinks), and only where even that would close in on the robot do they give up the waypoint
for the next. So a person and a robot that wait for each other never wait for ever: she
walks on, and the robot (:mod:`navstack.executive`) backs off the belt when it has been
blocked too long. The robot must still keep clear of a standing or approaching person.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D, point_polygon_distance_m, rotate_xy

# (frame, x m, y m): "W" world, "I" the car at the station (x_I along the car, y_I left)
DEFAULT_ROUND: tuple[tuple[str, float, float], ...] = (
    ("W", -1.9, -1.9),      # at the work table
    ("W", -1.8, -0.5),      # at the line, upstream
    ("I", -3.0, -1.4),      # behind the car, near side (on the belt)
    ("I", -3.0, 1.4),       # behind the car, far side
    ("I", 1.8, 1.4),        # along the far side (past Goal-B) to its front half
    ("I", 3.0, 1.4),        # in front of the car, far side
    ("I", 3.0, -1.4),       # in front of the car, near side
    ("W", 1.8, -0.5),       # at the line, downstream
    ("W", -1.8, -0.5),      # along the line to upstream: across the robot's lane
    ("W", 1.9, -3.7),       # at the parts rack
)


@dataclass(frozen=True)
class WorkerConfig(StrictConfig):
    speed_m_s: float = param(1.0, gt=0.0, le=3.0, unit="m/s")
    radius_m: float = param(0.25, gt=0.0, le=1.0, unit="m")
    dwell_min_s: float = param(2.0, ge=0.0, le=600.0, unit="s")
    dwell_max_s: float = param(8.0, ge=0.0, le=600.0, unit="s")
    yield_distance_m: float = param(0.6, ge=0.0, le=5.0, unit="m",
                                    doc="stop while the robot is this close ahead")
    give_way_s: float = param(3.0, gt=0.0, le=60.0, unit="s",
                              doc="after waiting this long for the robot, walk on round it")
    station_x_w_m: float = param(-1.0, ge=-100.0, le=100.0, unit="m",
                                 doc="the car whose centre is nearest this x_W is 'the car' "
                                     "(within 100 m of W's origin)")

    def validate(self) -> None:
        if self.dwell_max_s < self.dwell_min_s:
            raise ConfigError(f"dwell_max_s: expected >= dwell_min_s ({self.dwell_min_s:g} s), "
                              f"got {self.dwell_max_s:g} s")


class ScriptedWorker:
    """One worker on a round of waypoints; :meth:`step` moves them by dt."""

    def __init__(self, config: WorkerConfig, car_pose_w, rng: np.random.Generator,
                 round_: tuple[tuple[str, float, float], ...] = DEFAULT_ROUND) -> None:
        self.config = config
        self.car_pose_w = car_pose_w          # callable: p_b (m) -> pose of the station's car
        self.round = round_
        self.rng = rng
        self.index = 0
        self.xy_w = self._waypoint_w(0, 0.0)    # (x, y) m in W, plain floats
        self.dwell_left_s = self._dwell()
        self.waited_s = 0.0
        self.walking_round = False
        self._round_side = 1.0

    @property
    def position_w(self) -> FloatArray:
        return np.array(self.xy_w)

    def _dwell(self) -> float:
        return float(self.rng.uniform(self.config.dwell_min_s, self.config.dwell_max_s))

    def _waypoint_w(self, index: int, p_b_m: float) -> tuple[float, float]:
        frame, x, y = self.round[index % len(self.round)]
        if frame == "W":
            return x, y
        car: Pose2D = self.car_pose_w(p_b_m)
        x, y = rotate_xy(x, y, car.theta)
        return x + car.x, y + car.y

    def step(self, dt_s: float, p_b_m: float, robot_footprint_w: ArrayLike,
             floor_velocity_w: tuple[float, float] = (0.0, 0.0)) -> None:
        """Advance by ``dt_s``. Walking is relative to the floor: on the belt the worker is
        carried along with it, walking or standing."""
        (x, y), (floor_x, floor_y) = self.xy_w, floor_velocity_w
        self.xy_w = x, y = x + floor_x * dt_s, y + floor_y * dt_s
        if self.dwell_left_s > 0.0:
            self.dwell_left_s -= dt_s
            return
        target_x, target_y = self._waypoint_w(self.index + 1, p_b_m)
        offset_x, offset_y = target_x - x, target_y - y
        distance = float(np.hypot(offset_x, offset_y))
        if distance < 1e-6:
            self.index = (self.index + 1) % len(self.round)
            self.dwell_left_s = self._dwell()
            return
        step_m = min(distance, self.config.speed_m_s * dt_s)
        heading = offset_x / distance, offset_y / distance
        moved = x + heading[0] * step_m, y + heading[1] * step_m
        # once walking round, she keeps on round until the way ahead no longer closes in
        reach_m = (1.5 if self.walking_round else 1.0) * self.config.yield_distance_m
        if not self._closes_in_on_robot(moved, robot_footprint_w, reach_m):
            self.waited_s, self.walking_round = 0.0, False
            self.xy_w = moved
            return
        self.waited_s += dt_s
        if self.waited_s < self.config.give_way_s:
            return                              # she waits for the robot
        around = self._step_round_robot(heading, step_m, robot_footprint_w)
        self.walking_round = around is not None
        if around is not None:
            self.xy_w = around
        else:
            self.index, self.waited_s = (self.index + 1) % len(self.round), 0.0

    def _step_round_robot(self, heading: tuple[float, float], step_m: float,
                          footprint_w: ArrayLike) -> tuple[float, float] | None:
        """A step of ``step_m`` sideways along the robot's outline, to the side ``heading``
        leans to (head-on: round the nearer end); None if even that would close in."""
        x, y = self.xy_w
        h = 1e-3
        out_x = self.gap_m(footprint_w, (x + h, y)) - self.gap_m(footprint_w, (x - h, y))
        out_y = self.gap_m(footprint_w, (x, y + h)) - self.gap_m(footprint_w, (x, y - h))
        norm = math.hypot(out_x, out_y)
        if norm < 1e-12:
            return None
        out_x, out_y = out_x / norm, out_y / norm
        if not self.walking_round:               # choose a side once, then keep to it
            self._round_side = self._side_round(out_x, out_y, heading, footprint_w)
        side_x, side_y = -out_y * self._round_side, out_x * self._round_side
        lean = 0.1                               # outwards, so the gap does not shrink
        dx, dy = side_x + lean * out_x, side_y + lean * out_y
        scale = step_m / math.hypot(dx, dy)
        moved = x + dx * scale, y + dy * scale
        return None if self._closes_in_on_robot(moved, footprint_w) else moved

    def _side_round(self, out_x: float, out_y: float, heading: tuple[float, float],
                    footprint_w: ArrayLike) -> float:
        """+1 to go round with the robot on her right (the outward normal turned by +90 deg),
        -1 the other way: the side her heading leans to, head-on the nearer end."""
        towards = -out_y * heading[0] + out_x * heading[1]
        if abs(towards) < 0.05:
            x, y = self.xy_w
            centre_x, centre_y = np.mean(np.asarray(footprint_w, float).reshape(-1, 2), axis=0)
            towards = -out_y * (x - centre_x) + out_x * (y - centre_y)
        return 1.0 if towards >= 0.0 else -1.0

    def gap_m(self, footprint_w: ArrayLike, xy_w: tuple[float, float] | None = None) -> float:
        """Gap (m) between a footprint and the worker's disc (< 0: they overlap)."""
        centre = self.xy_w if xy_w is None else xy_w
        return point_polygon_distance_m(footprint_w, centre) - self.config.radius_m

    def _closes_in_on_robot(self, moved_xy_w: tuple[float, float], footprint_w: ArrayLike,
                            reach_m: float | None = None) -> bool:
        """Whether this step would bring the worker nearer the robot, and within ``reach_m``
        (default ``yield_distance_m``) of it."""
        after = self.gap_m(footprint_w, moved_xy_w)
        reach_m = self.config.yield_distance_m if reach_m is None else reach_m
        return after <= reach_m and after < self.gap_m(footprint_w)

    def circle_w(self) -> FloatArray:
        """[x, y, radius] (m, W) for the laser scanners."""
        return np.array([[*self.xy_w, self.config.radius_m]])
