"""Simulated planar laser scanners (SICK S300-like) by ray casting in a compiled kernel.

Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines", IEEE RAM 2018, "Localization
and Car Tracking": two S300 scanners at diagonally opposite corners of the base, 270 deg,
541 beams, 25 Hz, range ~30 m. The environment is given per scan as line segments (walls,
cars and other robots as rectangles) and circles (people, posts), all in W; the robot's own
footprint is not part of it.

Scanner k sits at ``pose_S = pose_R * mount_k`` in W. Beam i leaves the origin o along
``d_i = (cos a_i, sin a_i)`` with ``a_i = theta_S + angle_min + i * angle_increment``. Against
segment j from p_j to q_j (e_j = q_j - p_j), with ``w_j = p_j - o`` and ``x`` the 2-D cross
product::

    o + t d_i = p_j + u e_j   =>   t = (w_j x e_j) / (d_i x e_j),   u = (w_j x d_i) / (d_i x e_j)

a hit when ``d_i x e_j != 0``, ``t > 0`` and ``0 <= u <= 1``. Against circle (c_m, r_m), with
``b = d_i . (c_m - o)`` and ``D = b^2 - |c_m - o|^2 + r_m^2``: a hit at ``t = b - sqrt(D)``
(or ``b + sqrt(D)`` from inside) when ``D >= 0`` and t > 0. The true range is the nearest hit
over all segments and circles.

One compiled kernel (:func:`_fan_ranges`) casts the whole fan: every circle is tested against
every beam; a segment only against the beams inside the arc between its endpoint bearings
(:func:`_beam_interval`, one beam of margin per side; the others cannot cross it), which in a
workstation, where most segments subtend a few degrees, is ~5x less work than all beams x
all segments (same result). The measured range is::

    z_i = max(0, t_i + sigma_r n_i),   n_i ~ N(0, 1)
    z_i = NaN   if t_i > range_max (or no hit),   or with probability p_dropout

Every sweep draws 2 x beams random numbers from the generator passed in (the noise, then the
dropouts' uniforms), whatever the scene, so a run is the same for a seed; the kernel
:func:`_measure` only applies them. A sweep is one kernel call, :func:`_sweep` (the fan, then
the measurement).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from navstack.geometry import FloatArray, Pose2D, kernel_array
from navstack.sensing.laser import LaserConfig, LaserScan

ROBWORK3_LENGTH_M = 1.03
ROBWORK3_WIDTH_M = 0.57
_PARALLEL_EPS = 1e-12
_NO_CIRCLES = np.zeros((0, 3))


def polygon_segments(vertices_w: ArrayLike, closed: bool = True) -> FloatArray:
    """Segments (N, 2, 2) joining consecutive vertices (N, 2); closed: last back to first."""
    v = np.asarray(vertices_w, dtype=float).reshape(-1, 2)
    ends = np.roll(v, -1, axis=0) if closed else v[1:]
    starts = v if closed else v[:-1]
    return np.stack([starts, ends], axis=1)


def rectangle_segments(pose_w: Pose2D, length_m: float, width_m: float) -> FloatArray:
    """The 4 sides (4, 2, 2) in W of a rectangle centred at ``pose_w``, length along its x."""
    hl, hw = 0.5 * length_m, 0.5 * width_m
    corners = pose_w.transform([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return polygon_segments(corners)


def robot_footprint_segments(pose_w: Pose2D, length_m: float = ROBWORK3_LENGTH_M,
                             width_m: float = ROBWORK3_WIDTH_M) -> FloatArray:
    """The 4 sides (4, 2, 2) in W of a base's rectangular footprint (another robot, a car)."""
    return rectangle_segments(pose_w, length_m, width_m)


@njit(cache=True)
def _beam_interval(px: float, py: float, qx: float, qy: float, angle_min_rad: float,
                   increment_rad: float) -> tuple[float, float]:
    """The arc ``[lo, hi]``, in units of beams from beam 0 (lo in [0, 2 pi / increment)),
    between the bearings of the segment's endpoints p, q (relative to the scanner): the
    shorter arc. Its part past the full circle is the copy ``[lo - n, hi - n]``,
    n = 2 pi / increment."""
    bearing_p, bearing_q = math.atan2(py, px), math.atan2(qy, qx)
    sweep = (bearing_q - bearing_p + math.pi) % (2.0 * math.pi) - math.pi
    start = bearing_p if sweep >= 0.0 else bearing_q
    lo = ((start - angle_min_rad) % (2.0 * math.pi)) / increment_rad
    return lo, lo + abs(sweep) / increment_rad


@njit(cache=True)
def _segment_hits(ranges: FloatArray, ox: float, oy: float, dirs: FloatArray,
                  angle_min_rad: float, increment_rad: float, segments: FloatArray) -> None:
    """Lower ranges (B,) to the nearest segment hit along each beam: the exact test of the
    module docstring on the beams of each segment's arc (and its copy), one beam of margin."""
    beams = len(ranges)
    n_circle = 2.0 * math.pi / increment_rad
    for j in range(len(segments)):
        wx, wy = segments[j, 0, 0] - ox, segments[j, 0, 1] - oy            # w_j
        ex, ey = segments[j, 1, 0] - segments[j, 0, 0], segments[j, 1, 1] - segments[j, 0, 1]
        w_cross_e = wx * ey - wy * ex
        lo, hi = _beam_interval(wx, wy, wx + ex, wy + ey, angle_min_rad, increment_rad)
        for shift in (0.0, n_circle):
            first = max(math.floor(lo - shift), 0)
            last = min(math.ceil(hi - shift), beams - 1)
            for i in range(first, last + 1):
                dx, dy = dirs[i, 0], dirs[i, 1]
                denom = dx * ey - dy * ex                            # d x e
                if abs(denom) <= _PARALLEL_EPS:
                    continue
                t = w_cross_e / denom                                # (w x e) / (d x e)
                u = (wx * dy - wy * dx) / denom                      # (w x d) / (d x e)
                if t > 0.0 and 0.0 <= u <= 1.0 and t < ranges[i]:
                    ranges[i] = t


@njit(cache=True)
def _circle_hits(ranges: FloatArray, ox: float, oy: float, dirs: FloatArray,
                 circles: FloatArray) -> None:
    """Lower ranges (B,) to the nearest circle hit along each beam."""
    for m in range(len(circles)):
        wx, wy, r = circles[m, 0] - ox, circles[m, 1] - oy, circles[m, 2]
        c = wx * wx + wy * wy - r * r                     # |c_m - o|^2 - r_m^2
        for i in range(len(ranges)):
            b = dirs[i, 0] * wx + dirs[i, 1] * wy
            disc = b * b - c
            if disc < 0.0:
                continue
            root = math.sqrt(disc)
            t = b - root if b - root > 0.0 else b + root
            if t > 0.0 and t < ranges[i]:
                ranges[i] = t


@njit(cache=True)
def _fan_ranges(ox: float, oy: float, angle_min_w_rad: float, angle_increment_rad: float,
                segments: FloatArray, circles: FloatArray, ranges: FloatArray) -> None:
    """Fill in the true ranges (B,) of the fan against segments (N, 2, 2) and circles (M, 3);
    inf: no hit."""
    beams = len(ranges)
    dirs = np.empty((beams, 2))
    for i in range(beams):
        angle = angle_min_w_rad + angle_increment_rad * i
        dirs[i, 0], dirs[i, 1] = math.cos(angle), math.sin(angle)
    ranges[:] = np.inf
    _segment_hits(ranges, ox, oy, dirs, angle_min_w_rad, angle_increment_rad, segments)
    _circle_hits(ranges, ox, oy, dirs, circles)


@njit(cache=True)
def _measure(ranges: FloatArray, noise: FloatArray, uniform: FloatArray, sigma_m: float,
             dropout_probability: float, range_max_m: float) -> None:
    """Turn true ranges t_i into measured ones in place: z_i = max(0, t_i + sigma n_i), NaN
    beyond range_max (or no hit) or when u_i < p."""
    for i in range(len(ranges)):
        if ranges[i] > range_max_m or uniform[i] < dropout_probability:
            ranges[i] = np.nan
        else:
            ranges[i] = max(ranges[i] + sigma_m * noise[i], 0.0)


@njit(cache=True)
def _sweep(ox: float, oy: float, angle_min_w_rad: float, angle_increment_rad: float,
           segments: FloatArray, circles: FloatArray, noise: FloatArray, uniform: FloatArray,
           sigma_m: float, dropout_probability: float, range_max_m: float,
           ranges: FloatArray) -> None:
    """The measured ranges (B,) of one sweep: :func:`_fan_ranges`, then :func:`_measure`."""
    _fan_ranges(ox, oy, angle_min_w_rad, angle_increment_rad, segments, circles, ranges)
    _measure(ranges, noise, uniform, sigma_m, dropout_probability, range_max_m)


def cast_fan(origin_w: ArrayLike, angle_min_w_rad: float, angle_increment_rad: float,
             beams: int, segments_w: ArrayLike, circles_w: ArrayLike | None = None) -> FloatArray:
    """True range (beams,) in m of a uniform fan of beams from ``origin_w``; inf: no hit.

    Beam i points at ``angle_min_w_rad + i * angle_increment_rad`` in W.
    """
    ox, oy = np.asarray(origin_w, dtype=float).tolist()
    segs = kernel_array(segments_w, -1, 2, 2)
    circles = _NO_CIRCLES if circles_w is None else kernel_array(circles_w, -1, 3)
    ranges = np.empty(int(beams))
    _fan_ranges(ox, oy, float(angle_min_w_rad), float(angle_increment_rad), segs, circles, ranges)
    return ranges


class LaserScannerSim:
    """The robot's laser scanners: one noisy sweep of one scanner per call of :meth:`scan`."""

    def __init__(self, config: LaserConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.mounts = config.laser_mounts
        self._rng = rng
        self._mount_poses_r = tuple(mount.pose_r for mount in self.mounts)
        self._angles_rad = (config.angle_min_rad, config.angle_increment_rad)

    def sensor_pose_w(self, scanner: int, robot_pose_w: Pose2D) -> Pose2D:
        """Pose of scanner frame S in W."""
        return robot_pose_w.compose(self._mount_poses_r[scanner])

    def true_ranges(self, scanner: int, robot_pose_w: Pose2D, segments_w: ArrayLike,
                    circles_w: ArrayLike | None = None) -> FloatArray:
        """Noise-free ranges (beams,) in m, inf where nothing is hit."""
        c, pose_s = self.config, self.sensor_pose_w(scanner, robot_pose_w)
        return cast_fan((pose_s.x, pose_s.y), pose_s.theta + c.angle_min_rad,
                        c.angle_increment_rad, c.beams, segments_w, circles_w)

    def scan(self, scanner: int, robot_pose_w: Pose2D, t_s: float, segments_w: ArrayLike,
             circles_w: ArrayLike | None = None) -> LaserScan:
        """One sweep of ``scanner`` at time ``t_s`` with the robot at ``robot_pose_w``.

        ``segments_w`` (N, 2, 2): wall / obstacle segments in W, m; ``circles_w`` (M, 3):
        [x, y, radius] in W, m.
        """
        return self._sweep(scanner, robot_pose_w, float(t_s), kernel_array(segments_w, -1, 2, 2),
                           _NO_CIRCLES if circles_w is None else kernel_array(circles_w, -1, 3))

    def scan_all(self, robot_pose_w: Pose2D, t_s: float, segments_w: ArrayLike,
                 circles_w: ArrayLike | None = None) -> tuple[LaserScan, ...]:
        """One sweep of every scanner, in mount order, all stamped ``t_s``."""
        segments = kernel_array(segments_w, -1, 2, 2)
        circles = _NO_CIRCLES if circles_w is None else kernel_array(circles_w, -1, 3)
        return tuple(self._sweep(k, robot_pose_w, float(t_s), segments, circles)
                     for k in range(len(self.mounts)))

    def _sweep(self, scanner: int, robot_pose_w: Pose2D, t_s: float, segments: FloatArray,
               circles: FloatArray) -> LaserScan:
        """:meth:`scan` with the segments and circles as kernel arrays."""
        c, (angle_min_rad, increment_rad) = self.config, self._angles_rad
        pose_s = self.sensor_pose_w(scanner, robot_pose_w)
        noise = self._rng.standard_normal(c.beams)
        uniform = self._rng.random(c.beams)
        ranges = np.empty(c.beams)
        _sweep(pose_s.x, pose_s.y, pose_s.theta + angle_min_rad, increment_rad, segments, circles,
               noise, uniform, c.range_noise_m, c.dropout_probability, c.range_max_m, ranges)
        ranges.setflags(write=False)
        return LaserScan(t_s, scanner, angle_min_rad, increment_rad, ranges, c.range_max_m)
