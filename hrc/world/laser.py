"""Simulated planar laser scanners (SICK S300-like) by vectorised ray casting.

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
over all segments and circles. Circles are tested against every beam as a (beams x circles)
array. Segments first go through a broad phase: a segment can only be crossed by the beams
inside the arc between its endpoint bearings, so the test above runs on the flat list of
(beam, segment) candidates of all segments at once (one beam of margin per side), and
``minimum.at`` keeps the nearest hit per beam. In a workstation most segments subtend a few
degrees, so this is ~5x less work than all beams x all segments (same result).
The measured range is::

    z_i = max(0, t_i + sigma_r n_i),   n_i ~ N(0, 1)
    z_i = NaN   if t_i > range_max (or no hit),   or with probability p_dropout

Every sweep draws 2 x beams random numbers from the generator passed in (the noise, then the
dropouts), whatever the scene, so a run is the same for a seed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navstack.geometry import FloatArray, Pose2D
from navstack.sensing.laser import LaserConfig, LaserScan

ROBWORK3_LENGTH_M = 1.03
ROBWORK3_WIDTH_M = 0.57
_PARALLEL_EPS = 1e-12
IntArray = NDArray[np.int64]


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


def _beam_intervals(p_s: FloatArray, q_s: FloatArray, angle_min_rad: float,
                    increment_rad: float, beams: int) -> tuple[IntArray, IntArray]:
    """Per segment, first and last beam index (2N,) that can cross it; last < first: none.

    The segment subtends the shorter arc between its endpoint bearings. In units of beams from
    beam 0 the arc is ``[lo, hi]`` with ``lo`` in ``[0, 2 pi / increment)``; its part past the
    full circle is the copy ``[lo - n, hi - n]``, n = 2 pi / increment. One beam of margin on
    each side; the exact test follows.
    """
    bearing_p = np.arctan2(p_s[:, 1], p_s[:, 0])
    bearing_q = np.arctan2(q_s[:, 1], q_s[:, 0])
    sweep = np.mod(bearing_q - bearing_p + np.pi, 2.0 * np.pi) - np.pi
    start = np.where(sweep >= 0.0, bearing_p, bearing_q)
    lo = np.mod(start - angle_min_rad, 2.0 * np.pi) / increment_rad
    hi = lo + np.abs(sweep) / increment_rad
    n_circle = 2.0 * np.pi / increment_rad
    first = np.floor(np.concatenate([lo, lo - n_circle])).astype(np.int64)
    last = np.ceil(np.concatenate([hi, hi - n_circle])).astype(np.int64)
    return np.maximum(first, 0), np.minimum(last, beams - 1)


def _segment_hits(origin_w: FloatArray, dirs_w: FloatArray, angle_min_rad: float,
                  increment_rad: float, segments_w: FloatArray) -> FloatArray:
    """Distance along each beam (B,) of a uniform fan to the nearest segment, inf if none."""
    beams = len(dirs_w)
    ranges = np.full(beams, np.inf)
    if len(segments_w) == 0:
        return ranges
    starts = segments_w[:, 0, :]
    p = starts - origin_w                                    # w_j, (N, 2)
    e = segments_w[:, 1, :] - starts                         # e_j
    first, last = _beam_intervals(p, p + e, angle_min_rad, increment_rad, beams)
    counts = np.maximum(last - first + 1, 0)
    # the candidates' segment columns in one repeat (each segment once per copy of its
    # interval), w x e of each segment computed once
    ex, ey, wx, wy = e[:, 0], e[:, 1], p[:, 0], p[:, 1]
    per_segment = np.array([ex, ey, wx, wy, wx * ey - wy * ex])
    ex, ey, wx, wy, w_cross_e = np.repeat(np.concatenate([per_segment, per_segment], axis=1),
                                          counts, axis=1)   # (K,) each
    beam = np.arange(len(ex)) + np.repeat(first - (np.cumsum(counts) - counts), counts)
    dx, dy = dirs_w.T.take(beam, axis=1)
    denom = dx * ey - dy * ex                                # d x e
    with np.errstate(divide="ignore", invalid="ignore"):
        t = w_cross_e / denom                                # (w x e) / (d x e)
        u = (wx * dy - wy * dx) / denom                      # (w x d) / (d x e)
    hit = (np.abs(denom) > _PARALLEL_EPS) & (t > 0.0) & (u >= 0.0) & (u <= 1.0)
    np.minimum.at(ranges, beam[hit], t[hit])
    return ranges


def _circle_hits(origin_w: FloatArray, dirs_w: FloatArray, circles_w: FloatArray) -> FloatArray:
    """Distance along each beam (B,) to the nearest circle, inf if none."""
    if len(circles_w) == 0:
        return np.full(len(dirs_w), np.inf)
    w = circles_w[:, :2] - origin_w                          # (M, 2)
    b = dirs_w @ w.T                                         # (B, M)
    disc = b * b - (np.einsum("mk,mk->m", w, w) - circles_w[:, 2] ** 2)
    root = np.sqrt(np.maximum(disc, 0.0))
    near, far = b - root, b + root
    t = np.where(near > 0.0, near, far)
    return np.where((disc >= 0.0) & (t > 0.0), t, np.inf).min(axis=1)


def cast_fan(origin_w: ArrayLike, angle_min_w_rad: float, angle_increment_rad: float,
             beams: int, segments_w: ArrayLike, circles_w: ArrayLike | None = None) -> FloatArray:
    """True range (beams,) in m of a uniform fan of beams from ``origin_w``; inf: no hit.

    Beam i points at ``angle_min_w_rad + i * angle_increment_rad`` in W.
    """
    o = np.asarray(origin_w, dtype=float)
    angles = angle_min_w_rad + angle_increment_rad * np.arange(beams)
    dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    segs = np.asarray(segments_w, dtype=float).reshape(-1, 2, 2)
    circles = np.zeros((0, 3)) if circles_w is None else np.asarray(circles_w, float).reshape(-1, 3)
    return np.minimum(_segment_hits(o, dirs, angle_min_w_rad, angle_increment_rad, segs),
                      _circle_hits(o, dirs, circles))


class LaserScannerSim:
    """The robot's laser scanners: one noisy sweep of one scanner per call of :meth:`scan`."""

    def __init__(self, config: LaserConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.mounts = config.laser_mounts
        self._rng = rng

    def sensor_pose_w(self, scanner: int, robot_pose_w: Pose2D) -> Pose2D:
        """Pose of scanner frame S in W."""
        return robot_pose_w.compose(self.mounts[scanner].pose_r)

    def true_ranges(self, scanner: int, robot_pose_w: Pose2D, segments_w: ArrayLike,
                    circles_w: ArrayLike | None = None) -> FloatArray:
        """Noise-free ranges (beams,) in m, inf where nothing is hit."""
        c, pose_s = self.config, self.sensor_pose_w(scanner, robot_pose_w)
        return cast_fan(pose_s.position, pose_s.theta + c.angle_min_rad, c.angle_increment_rad,
                        c.beams, segments_w, circles_w)

    def scan(self, scanner: int, robot_pose_w: Pose2D, t_s: float, segments_w: ArrayLike,
             circles_w: ArrayLike | None = None) -> LaserScan:
        """One sweep of ``scanner`` at time ``t_s`` with the robot at ``robot_pose_w``.

        ``segments_w`` (N, 2, 2): wall / obstacle segments in W, m; ``circles_w`` (M, 3):
        [x, y, radius] in W, m.
        """
        c = self.config
        true = self.true_ranges(scanner, robot_pose_w, segments_w, circles_w)
        noise = self._rng.standard_normal(c.beams)
        dropped = self._rng.random(c.beams) < c.dropout_probability
        with np.errstate(invalid="ignore"):
            ranges = np.maximum(true + c.range_noise_m * noise, 0.0)
        ranges[(true > c.range_max_m) | dropped] = np.nan
        ranges.setflags(write=False)
        return LaserScan(float(t_s), scanner, c.angle_min_rad, c.angle_increment_rad, ranges,
                         c.range_max_m)

    def scan_all(self, robot_pose_w: Pose2D, t_s: float, segments_w: ArrayLike,
                 circles_w: ArrayLike | None = None) -> tuple[LaserScan, ...]:
        """One sweep of every scanner, in mount order, all stamped ``t_s``."""
        return tuple(self.scan(k, robot_pose_w, t_s, segments_w, circles_w)
                     for k in range(len(self.mounts)))
