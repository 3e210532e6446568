"""Planar laser scans: the message, the scanner mounts and the scanner configuration.

Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines", IEEE RAM 2018, "Localization
and Car Tracking": the Rob@Work 3 base carries two SICK S300 scanners at diagonally opposite
corners, each with a 270 deg field of view, 541 beams (0.5 deg apart), 25 Hz, range up to about
30 m. A feature-based EKF localises against the lines and corners extracted from the scans.

Frames. Scanner frame S_k has the pose of mount k in R (x_S along the central beam, y_S to its
left). Beam i of a scan points at ``phi_i = angle_min + i * angle_increment`` in S and measures
the range ``r_i``; the point it hit is::

    p_S = r_i (cos phi_i, sin phi_i),        p_R = R(yaw_k) p_S + (x_k, y_k)
                                                 = r_i R(yaw_k) (cos phi_i, sin phi_i) + (x_k, y_k)

(the beams' directions in S and in R are the same for every sweep: each is computed once;
:func:`hit_point_r` is the second equation, and :func:`returns_r` the points of the beams
with a return, for compiled kernels too).

A range is NaN when the beam returned nothing: beyond ``range_max_m``, or a dropout.
With the default mounts (front-left corner looking +45 deg, back-right corner looking -135 deg)
the fans span -90..180 deg and 90..360 deg in R: each grazes the two sides of the base that meet
at its corner, and together they see all around the robot. The scanners sit in notches at the
corners, so their own base never blocks a beam (the simulator does not model it).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D, rotate

# Rob@Work 3: S300 front-left and back-right, in R: (x m, y m, yaw rad)
S300_MOUNTS_R = ((0.45, 0.235, math.radians(45.0)), (-0.45, -0.235, math.radians(-135.0)))


@functools.lru_cache(maxsize=16)
def _beam_directions(angle_min_rad: float, angle_increment_rad: float,
                     n_beams: int) -> FloatArray:
    """Unit vectors (cos phi_i, sin phi_i) of the beams, shape (n_beams, 2), read-only: every
    sweep of a scanner has the same beams."""
    phi = angle_min_rad + angle_increment_rad * np.arange(n_beams)
    directions = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    directions.flags.writeable = False
    return directions


@functools.lru_cache(maxsize=16)
def _beam_directions_r(angle_min_rad: float, angle_increment_rad: float, n_beams: int,
                       yaw_rad: float) -> FloatArray:
    """The beams' unit vectors R(yaw) (cos phi_i, sin phi_i) in R of a scanner mounted at yaw,
    shape (n_beams, 2), read-only."""
    directions = rotate(_beam_directions(angle_min_rad, angle_increment_rad, n_beams), yaw_rad)
    directions.flags.writeable = False
    return directions


@njit(cache=True)
def hit_point_r(range_m: float, direction_x: float, direction_y: float, mount_x_m: float,
                mount_y_m: float) -> tuple[float, float]:
    """``p_R = r_i u_i + (x_k, y_k)``: the point hit at range_m along the beam with direction
    u_i = R(yaw_k) (cos phi_i, sin phi_i) in R, from the scanner at (x_k, y_k) in R."""
    return range_m * direction_x + mount_x_m, range_m * direction_y + mount_y_m


@njit(cache=True)
def _hit_points_r(ranges_m: FloatArray, directions_r: FloatArray, mount_x_m: float,
                  mount_y_m: float) -> FloatArray:
    """:func:`hit_point_r` of every beam (n_beams, 2); NaN rows where the range is NaN."""
    points = np.empty((len(ranges_m), 2))
    for i in range(len(ranges_m)):
        points[i, 0], points[i, 1] = hit_point_r(ranges_m[i], directions_r[i, 0],
                                                 directions_r[i, 1], mount_x_m, mount_y_m)
    return points


@njit(cache=True)
def returns_r(ranges_m: FloatArray, directions_r: FloatArray, mount_x_m: float,
              mount_y_m: float) -> tuple[np.ndarray, FloatArray]:
    """The beams with a return (ascending indices) and their hit points (n, 2) in R."""
    beams = np.flatnonzero(np.isfinite(ranges_m))
    points = np.empty((len(beams), 2))
    for i in range(len(beams)):
        points[i, 0], points[i, 1] = hit_point_r(ranges_m[beams[i]], directions_r[beams[i], 0],
                                                 directions_r[beams[i], 1], mount_x_m, mount_y_m)
    return beams, points


@dataclass(frozen=True)
class LaserMount:
    """Pose of a scanner frame S in R: position in m, yaw of the central beam in rad."""

    x_m: float
    y_m: float
    yaw_rad: float

    @property
    def pose_r(self) -> Pose2D:
        return Pose2D(self.x_m, self.y_m, self.yaw_rad)


@dataclass(frozen=True)
class LaserScan:
    """One sweep of one scanner; ``ranges_m[i]`` (m) along beam angle ``phi_i`` in S."""

    stamp_s: float              # when the sweep was measured (sim clock = sender clock)
    scanner: int                # index into the robot's laser mounts
    angle_min_rad: float        # angle of beam 0 in S
    angle_increment_rad: float  # angle between consecutive beams
    ranges_m: np.ndarray        # (n_beams,) float, NaN = no return (beyond range or dropout)
    range_max_m: float

    @property
    def n_beams(self) -> int:
        return len(self.ranges_m)

    @property
    def angles_rad(self) -> FloatArray:
        """Beam angles phi_i in S, rad."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.n_beams)

    @property
    def valid(self) -> np.ndarray:
        """Boolean mask of the beams with a return."""
        return np.isfinite(self.ranges_m)

    def directions_r(self, mount: LaserMount) -> FloatArray:
        """The beams' unit vectors (n_beams, 2) in R from the scanner on ``mount`` (read-only,
        shared by every sweep)."""
        return _beam_directions_r(self.angle_min_rad, self.angle_increment_rad, self.n_beams,
                                  mount.yaw_rad)

    def points_r(self, mount: LaserMount) -> FloatArray:
        """Hit points (n_beams, 2) in R, m; NaN rows for beams without a return."""
        return _hit_points_r(self.ranges_m, self.directions_r(mount), mount.x_m, mount.y_m)

    def returns_r(self, mount: LaserMount) -> FloatArray:
        """The hit points (n, 2) in R, m, of the beams with a return, in scan order."""
        return returns_r(self.ranges_m, self.directions_r(mount), mount.x_m, mount.y_m)[1]


@dataclass(frozen=True)
class LaserConfig(StrictConfig):
    fov_deg: float = param(270.0, gt=0.0, le=360.0, unit="deg", doc="field of view, centred")
    beams: int = param(541, ge=2, le=100000, doc="beams per sweep, first and last at the edges")
    rate_hz: float = param(25.0, gt=0.0, le=1000.0, unit="Hz", doc="sweeps per second")
    range_max_m: float = param(29.5, gt=0.0, le=1000.0, unit="m",
                               doc="farther returns are reported as NaN")
    range_noise_m: float = param(0.01, ge=0.0, le=1.0, unit="m",
                                 doc="1-sigma Gaussian range noise")
    dropout_probability: float = param(0.005, ge=0.0, lt=1.0,
                                       doc="chance that a beam returns nothing (NaN)")
    mounts: tuple[tuple[float, float, float], ...] = param(  # validate: |yaw| <= pi as well
        S300_MOUNTS_R, ge=-10.0, le=10.0, doc="scanner poses in R: (x m, y m, yaw rad) each")

    def validate(self) -> None:
        if not self.mounts:
            raise ConfigError("mounts: expected at least one scanner")
        for k, (x, y, yaw) in enumerate(self.mounts):
            if abs(x) > 10.0 or abs(y) > 10.0:
                raise ConfigError(f"mounts[{k}]: expected |x|, |y| <= 10 m on the base")
            if abs(yaw) > math.pi:
                raise ConfigError(f"mounts[{k}]: expected yaw in [-pi, pi] rad, got {yaw:g}")

    @property
    def angle_min_rad(self) -> float:
        return -0.5 * math.radians(self.fov_deg)

    @property
    def angle_increment_rad(self) -> float:
        return math.radians(self.fov_deg) / (self.beams - 1)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def laser_mounts(self) -> tuple[LaserMount, ...]:
        return tuple(LaserMount(x, y, yaw) for x, y, yaw in self.mounts)
