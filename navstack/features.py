"""Line and corner features from one laser scan: split-and-merge with total-least-squares lines.

Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines", IEEE RAM 2018, "Localization
and Car Tracking": the feature-based EKF localises against line segments and corners extracted
from the two S300 scans. Algorithm (Nguyen et al., "A comparison of line extraction algorithms
using 2D laser rangefinder", IROS 2005: split-and-merge; Borges & Aldon, J. Intell. Robot. Syst.
2004: adaptive breakpoints; Arras & Siegwart, SPIE 1997: line covariance):

1. Points in R: ``p_i = R(yaw) r_i (cos phi_i, sin phi_i) + t_mount`` for the beams with a
   return (:func:`navstack.sensing.laser.returns_r`); u_i is the beam direction in R.
2. Clusters: consecutive returns are split where more than ``max_gap_beams`` beams are missing
   or where the jump exceeds the adaptive breakpoint distance::

       |p_j - p_i| > min(r_i, r_j) sin(dphi) / sin(lambda - dphi) + k sigma_r

   with dphi the angle between the two beams and lambda the shallowest incidence still
   taken as one surface.
3. Split (iterative end-point fit): a run of points is split at the point farthest from the
   chord joining its end points while that distance exceeds ``split_distance_m`` (the split
   point belongs to both halves). Merge: adjacent runs of a cluster are joined while the
   total-least-squares line through their union stays within ``split_distance_m`` of every
   point. Refine: each break between adjacent runs moves to where the squared residuals of
   the two fitted lines cross over, so each point belongs to one line only; merge and refine
   repeat until nothing more merges (a break found off the corner can leave one leg in two
   runs). Runs shorter than ``min_points`` or ``min_length_m`` are dropped.
4. Line fit (orthogonal regression) in Hessian normal form ``x cos alpha + y sin alpha = rho``,
   rho >= 0: with the centroid c and scatter S of the points::

       alpha = atan2(-2 S_xy, S_yy - S_xx) / 2,     rho = c_x cos alpha + c_y sin alpha

   Covariance to first order in the range noise: point i moves off the line by
   ``e_i = sigma_r (n . u_i) n_i`` (n the line normal, n_i ~ N(0, 1)), and with
   ``s_i = t . p_i`` its position along the line (t = (-sin alpha, cos alpha))::

       d alpha = sum a_i e_i,  a_i = -(s_i - s_bar) / sum (s_k - s_bar)^2
       d rho   = sum b_i e_i,  b_i = 1 / n + s_bar a_i
       cov     = sum sigma_r^2 (n . u_i)^2 [a_i, b_i]^T [a_i, b_i]

   (for equal sigmas this is the familiar var(alpha) = sigma^2 / S_ss,
   var(rho) = sigma^2 / n + s_bar^2 var(alpha), cov = s_bar var(alpha)). With
   ``c_i = s_i - s_bar``, ``S_ss = sum c_i^2`` and ``W_k = sum sigma_r^2 (n . u_i)^2 c_i^k`` the
   sums are three per line::

       var(alpha) = W_2 / S_ss^2,   cov = s_bar var(alpha) - W_1 / (n S_ss),
       var(rho)   = W_0 / n^2 - 2 s_bar W_1 / (n S_ss) + s_bar^2 var(alpha)

   (u_i = (p_i - t_mount) / r_i). The endpoints are the first and last points projected onto
   the line.
5. Corners: two lines meeting at an angle (between the legs, away from the corner) in
   ``[corner_min_angle_deg, corner_max_angle_deg]`` whose intersection lies within
   ``g_k = corner_max_gap_m + corner_gap_spacings * h_k`` of each line's nearer endpoint, h_k the
   spacing of the points at that endpoint (far away, or at grazing incidence, a segment's last
   point can be several decimetres short of the true corner); the corner is the intersection
   ``A p = (rho_1, rho_2)``, ``A = [[cos a1, sin a1], [cos a2, sin a2]]``, and with
   ``d p / d rho_k = A^-1 e_k`` and ``d p / d alpha_k = -(t_k . p) A^-1 e_k`` its covariance is
   ``J blockdiag(C_1, C_2) J^T`` (the two lines' points are independent), that is
   ``sum_k (q_k^T C_k q_k) v_k v_k^T`` with ``v_k = A^-1 e_k`` and ``q_k = (-(t_k . p), 1)``.

Steps 2-4 are one compiled loop nest (numba), :func:`_scan_lines`, over a scan's returns and
their points from step 1; it returns the lines as arrays, and step 5 is another one,
:func:`_corners`, over those; :func:`scan_features` runs steps 1-5, a kernel that other
kernels call too (the EKF's, :meth:`navstack.localization.BeltEkf.fuse_laser_scan`).
:func:`feature_arrays` gives the features as its arrays, :func:`extract_features` as frozen
feature values.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, kernel_array
from navstack.sensing.laser import LaserMount, LaserScan, returns_r


@dataclass(frozen=True)
class FeatureConfig(StrictConfig):
    range_noise_m: float = param(0.01, ge=0.0, le=1.0, unit="m",
                                 doc="1-sigma range noise of the scanner (covariances, breaks)")
    max_gap_beams: int = param(2, ge=0, le=100,
                               doc="missing beams (dropouts) bridged inside one cluster")
    breakpoint_incidence_deg: float = param(10.0, gt=0.0, lt=90.0, unit="deg",
                                            doc="lambda: shallowest incidence on one surface")
    breakpoint_sigmas: float = param(3.0, ge=0.0, le=100.0,
                                     doc="k: range-noise sigmas added to the break distance")
    split_distance_m: float = param(0.05, gt=0.0, le=10.0, unit="m",
                                    doc="split while a point is farther from the chord")
    min_points: int = param(8, ge=2, le=100000, doc="fewest points of a line")
    min_length_m: float = param(0.3, ge=0.0, le=100.0, unit="m", doc="shortest line")
    corner_max_gap_m: float = param(0.2, gt=0.0, le=10.0, unit="m",
                                    doc="largest distance from a line's end to the corner ...")
    corner_gap_spacings: float = param(2.0, ge=0.0, le=100.0,
                                       doc="... plus this many point spacings at that end")
    corner_min_angle_deg: float = param(60.0, ge=0.0, le=180.0, unit="deg",
                                        doc="smallest angle between a corner's two legs")
    corner_max_angle_deg: float = param(120.0, ge=0.0, le=180.0, unit="deg",
                                        doc="largest angle between a corner's two legs")

    def validate(self) -> None:
        if self.corner_min_angle_deg > self.corner_max_angle_deg:
            raise ConfigError("corner_min_angle_deg: expected <= corner_max_angle_deg")


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class LineFeature:
    """A line ``x cos alpha + y sin alpha = rho`` in R (rho >= 0) and the segment seen on it."""

    alpha_rad: float
    rho_m: float
    cov: np.ndarray          # (2, 2) covariance of (alpha rad, rho m)
    endpoints_r: np.ndarray  # (2, 2) first and last point (scan order), projected on the line, m
    n_points: int
    end_spacing_m: tuple[float, float] = (0.0, 0.0)  # from each endpoint to the next point in

    @property
    def normal_r(self) -> FloatArray:
        return np.array([math.cos(self.alpha_rad), math.sin(self.alpha_rad)])

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.endpoints_r[1] - self.endpoints_r[0]))


@dataclass(frozen=True, eq=False)
class CornerFeature:
    """The intersection of two extracted lines, in R."""

    point_r: np.ndarray      # (2,) m
    cov: np.ndarray          # (2, 2) m^2
    lines: tuple[int, int]   # indices into the scan's lines
    angle_rad: float         # angle between the two legs, away from the corner


@dataclass(frozen=True, eq=False)
class ScanFeatures:
    """Everything extracted from one scan; features are in R at the scan's stamp."""

    stamp_s: float
    scanner: int
    lines: tuple[LineFeature, ...]
    corners: tuple[CornerFeature, ...]


Run = tuple[int, int]       # (start, end) indices of a run of points, inclusive
IntArray = np.ndarray       # int64 indices


class FeatureArrays(NamedTuple):
    """The features of one scan in R as arrays, L lines and C corners (the rows of
    :class:`LineFeature` and :class:`CornerFeature`)."""

    lines: FloatArray               # (L, 2) alpha rad, rho m
    line_covs: FloatArray           # (L, 2, 2)
    endpoints_r: FloatArray         # (L, 2, 2) m
    end_spacing_m: FloatArray       # (L, 2)
    n_points: IntArray              # (L,)
    corner_lines: IntArray          # (C, 2) indices into the lines
    corner_points_r: FloatArray     # (C, 2) m
    corner_covs: FloatArray         # (C, 2, 2) m^2
    corner_angles_rad: FloatArray   # (C,)


# the parameters of scan_features, from kernel_parameters(config)
KernelParameters = tuple[int, float, float, float, int, float, float, float, float, float, float]


@njit(cache=True)
def _distance(p: FloatArray, q: FloatArray) -> float:
    """|p - q| of two points (2,)."""
    return math.sqrt((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2)


@njit(cache=True)
def _cluster_bounds(beams: IntArray, ranges_m: FloatArray, points: FloatArray,
                    increment_rad: float, bridged: int, lam_rad: float,
                    margin_m: float) -> IntArray:
    """Cluster c (step 2) is returns ``bounds[c]:bounds[c + 1]``, of the returns of ``beams``
    (beam indices, ascending) with their ranges and points (n, 2) in R; steps of more than
    ``bridged`` beams break, and so do jumps beyond the adaptive breakpoint distance."""
    dphi = np.arange(bridged + 1) * increment_rad                    # steps of 0..bridged beams
    ratio = np.sin(dphi) / np.sin(lam_rad - dphi)                   # sin(dphi) / sin(lambda - dphi)
    n = len(beams)
    bounds = np.empty(max(n, 1) + 1, np.int64)     # no returns: one empty cluster
    bounds[0], count = 0, 1
    for i in range(n - 1):
        step = beams[i + 1] - beams[i]
        if (step > bridged or dphi[step] >= lam_rad
                or _distance(points[i], points[i + 1])
                > min(ranges_m[i], ranges_m[i + 1]) * ratio[step] + margin_m):
            bounds[count] = i + 1
            count += 1
    bounds[count] = n
    return bounds[:count + 1]


@njit(cache=True)
def _farthest(run: FloatArray) -> tuple[float, int]:
    """The largest distance of an inner point of a run (>= 3 points) from the chord through its
    end points, and the first point that far (distances from the first point if the end
    points coincide)."""
    chord_x, chord_y = run[-1, 0] - run[0, 0], run[-1, 1] - run[0, 1]
    length = math.hypot(chord_x, chord_y)
    farthest, k = -1.0, 1
    for i in range(1, len(run) - 1):
        dx, dy = run[i, 0] - run[0, 0], run[i, 1] - run[0, 1]
        dist = abs(dx * chord_y - dy * chord_x) / length if length >= 1e-12 else math.hypot(dx, dy)
        if dist > farthest:
            farthest, k = dist, i
    return farthest, k


@njit(cache=True)
def _split(points: FloatArray, threshold_m: float, starts: IntArray, ends: IntArray) -> int:
    """Iterative end-point fit of all points (step 3): writes the runs, in order, to starts
    and ends and returns their number. The split point belongs to both halves."""
    stack = np.empty((len(points), 2), np.int64)     # runs to do, the next one on top
    stack[0, 0], stack[0, 1], top, count = 0, len(points) - 1, 1, 0
    while top > 0:
        top -= 1
        start, end = stack[top, 0], stack[top, 1]
        if end - start >= 2:
            farthest, k = _farthest(points[start:end + 1])
            if farthest > threshold_m:
                stack[top, 0], stack[top, 1] = start + k, end
                stack[top + 1, 0], stack[top + 1, 1] = start, start + k
                top += 2
                continue
        starts[count], ends[count] = start, end
        count += 1
    return count


@njit(cache=True)
def _fit(run: FloatArray) -> tuple[float, float, float, float]:
    """TLS line (alpha, rho), rho >= 0, through the points (n >= 2, 2) of a run (step 4), and
    their centroid."""
    n = len(run)
    sum_x = sum_y = 0.0
    for i in range(n):
        sum_x, sum_y = sum_x + run[i, 0], sum_y + run[i, 1]
    cx, cy = sum_x / n, sum_y / n
    sxx = syy = sxy = 0.0
    for i in range(n):
        dx, dy = run[i, 0] - cx, run[i, 1] - cy
        sxx, syy, sxy = sxx + dx * dx, syy + dy * dy, sxy + dx * dy
    alpha = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)           # in [-pi/2, pi/2]
    rho = cx * math.cos(alpha) + cy * math.sin(alpha)
    if rho < 0.0:
        alpha, rho = alpha + math.pi, -rho
    return (alpha - 2.0 * math.pi if alpha > math.pi else alpha), rho, cx, cy


@njit(cache=True)
def _fits(run: FloatArray, threshold_m: float) -> bool:
    """Whether every point of a run is within threshold_m of their TLS line."""
    alpha, rho, _, _ = _fit(run)
    c, s = math.cos(alpha), math.sin(alpha)
    i = 0                                   # up to the first point farther away
    while i < len(run) and abs(run[i, 0] * c + run[i, 1] * s - rho) <= threshold_m:
        i += 1
    return i == len(run)


@njit(cache=True)
def _merge(points: FloatArray, starts: IntArray, ends: IntArray, count: int,
           threshold_m: float) -> int:
    """Join adjacent runs while the line through their union fits every point (step 3), in
    place; returns the number of runs left."""
    i = 0
    while i < count - 1:
        if _fits(points[starts[i]:ends[i + 1] + 1], threshold_m):
            ends[i:count - 1] = ends[i + 1:count].copy()
            starts[i + 1:count - 1] = starts[i + 2:count].copy()
            count -= 1
            i = max(i - 1, 0)
        else:
            i += 1
    return count


@njit(cache=True)
def _crossover(union: FloatArray, line_a: tuple[float, float], line_b: tuple[float, float]) -> int:
    """For the union of two adjacent runs A and B and the lines fitted to them: the last point
    k of A minimising ``sum_{i <= k} d_A(i)^2 + sum_{i > k} d_B(i)^2``, each keeping >= 2
    points."""
    ca, sa, rho_a = math.cos(line_a[0]), math.sin(line_a[0]), line_a[1]
    cb, sb, rho_b = math.cos(line_b[0]), math.sin(line_b[0]), line_b[1]
    total_b = 0.0
    for i in range(len(union)):
        total_b += (union[i, 0] * cb + union[i, 1] * sb - rho_b) ** 2
    best, k_best, sum_a, sum_b = math.inf, 1, 0.0, 0.0
    for k in range(len(union) - 2):               # B keeps points k + 1.. (>= 2 of them)
        sum_a += (union[k, 0] * ca + union[k, 1] * sa - rho_a) ** 2
        sum_b += (union[k, 0] * cb + union[k, 1] * sb - rho_b) ** 2
        if k >= 1 and sum_a + (total_b - sum_b) < best:     # A keeps >= 2 points
            best, k_best = sum_a + (total_b - sum_b), k
    return k_best


@njit(cache=True)
def _refine(points: FloatArray, starts: IntArray, ends: IntArray, count: int) -> None:
    """Move each break between adjacent runs to where the two fitted lines cross over (3b), in
    place: for runs A = [s_a, e_a] and B = [s_b, e_b] (sharing or touching at the break), the
    new last point of A minimises the squared residuals over the union (:func:`_crossover`),
    so every point goes to one line only and no point of one leg biases the other. Runs that
    are apart, or with too few points for two lines of >= 2 each, stay."""
    for i in range(count - 1):
        s_a, e_a, s_b, e_b = starts[i], ends[i], starts[i + 1], ends[i + 1]
        if s_b > e_a + 1 or e_a - s_a < 1 or e_b - s_b < 1 or e_b - s_a < 3:
            continue
        alpha_a, rho_a, _, _ = _fit(points[s_a:e_a + 1])
        alpha_b, rho_b, _, _ = _fit(points[s_b:e_b + 1])
        k = _crossover(points[s_a:e_b + 1], (alpha_a, rho_a), (alpha_b, rho_b))
        ends[i], starts[i + 1] = s_a + k, s_a + k + 1


@njit(cache=True)
def _segment(points: FloatArray, threshold_m: float, starts: IntArray, ends: IntArray) -> int:
    """Split, then merge and refine until nothing more merges (step 3): writes the runs of
    all points (one cluster), in order, to starts and ends and returns their number."""
    count = _merge(points, starts, ends, _split(points, threshold_m, starts, ends), threshold_m)
    while True:
        _refine(points, starts, ends, count)
        merged = _merge(points, starts, ends, count, threshold_m)
        if merged == count:
            return count
        count = merged


@njit(cache=True)
def _segment_clusters(points: FloatArray, firsts: IntArray, lasts: IntArray,
                      threshold_m: float) -> tuple[IntArray, IntArray]:
    """The runs (starts, ends) of the clusters points[firsts[c]..lasts[c]] (step 3), in order."""
    starts, ends = np.empty(len(points), np.int64), np.empty(len(points), np.int64)
    count = 0
    for c in range(len(firsts)):
        added = _segment(points[firsts[c]:lasts[c] + 1], threshold_m, starts[count:], ends[count:])
        starts[count:count + added] += firsts[c]
        ends[count:count + added] += firsts[c]
        count += added
    return starts[:count], ends[:count]


@njit(cache=True)
def _covariance(run: FloatArray, dirs: FloatArray, alpha: float, cx: float, cy: float,
                range_noise_m: float, cov: FloatArray) -> None:
    """First-order covariance of the TLS (alpha, rho) of a run from range noise (step 4),
    written to cov (2, 2), from its centroid (cx, cy) and its beam directions (n, 2).

    With ``c_i = s_i - s_bar = t . (p_i - centroid)`` and ``w_i = sigma_r^2 (n . u_i)^2``, the
    sums over a_i and b_i reduce to ``S_ss = sum c_i^2`` and ``W_k = sum w_i c_i^k``.
    """
    cos_a, sin_a = math.cos(alpha), math.sin(alpha)
    s_bar = cy * cos_a - cx * sin_a
    s_ss = w_0 = w_1 = w_2 = 0.0
    for i in range(len(run)):
        c = (run[i, 1] - cy) * cos_a - (run[i, 0] - cx) * sin_a
        w = (range_noise_m * (dirs[i, 0] * cos_a + dirs[i, 1] * sin_a)) ** 2
        s_ss, w_0, w_1, w_2 = s_ss + c * c, w_0 + w, w_1 + w * c, w_2 + w * c * c
    n = len(run)
    var_alpha = w_2 / (s_ss * s_ss)                                       # sum w a^2
    cov[0, 0] = var_alpha
    cov[0, 1] = cov[1, 0] = s_bar * var_alpha - w_1 / (n * s_ss)          # sum w a b
    cov[1, 1] = w_0 / (n * n) - 2.0 * s_bar * w_1 / (n * s_ss) + s_bar * s_bar * var_alpha


@njit(cache=True)
def _project(point: FloatArray, alpha: float, rho: float, out: FloatArray) -> None:
    """A point (2,) projected onto the line (alpha, rho), written to out (2,)."""
    c, s = math.cos(alpha), math.sin(alpha)
    off = point[0] * c + point[1] * s - rho
    out[0], out[1] = point[0] - off * c, point[1] - off * s


@njit(cache=True)
def _line_arrays(points: FloatArray, dirs: FloatArray, starts: IntArray, ends: IntArray,
                 range_noise_m: float, min_length_m: float) -> tuple[
                     FloatArray, FloatArray, FloatArray, FloatArray, IntArray]:
    """The lines through runs of points with beam directions dirs (step 4) whose segments are
    at least min_length_m long: (alpha, rho) (L, 2), covariances (L, 2, 2), endpoints
    (L, 2, 2), the spacing at each end (L, 2) and the number of points (L,)."""
    size = len(starts)
    lines, covs, segments = np.empty((size, 2)), np.empty((size, 2, 2)), np.empty((size, 2, 2))
    spacing, n_points = np.empty((size, 2)), np.empty(size, np.int64)
    count = 0
    for k in range(size):
        run = points[starts[k]:ends[k] + 1]
        alpha, rho, cx, cy = _fit(run)
        _project(run[0], alpha, rho, segments[count, 0])
        _project(run[-1], alpha, rho, segments[count, 1])
        if _distance(segments[count, 0], segments[count, 1]) < min_length_m:
            continue
        lines[count, 0], lines[count, 1] = alpha, rho
        _covariance(run, dirs[starts[k]:ends[k] + 1], alpha, cx, cy, range_noise_m, covs[count])
        spacing[count, 0] = _distance(run[0], run[1])
        spacing[count, 1] = _distance(run[-2], run[-1])
        n_points[count] = len(run)
        count += 1
    return lines[:count], covs[:count], segments[:count], spacing[:count], n_points[:count]


@njit(cache=True)
def _scan_lines(beams: IntArray, ranges: FloatArray, points: FloatArray, mount_x_m: float,
                mount_y_m: float, increment_rad: float, bridged: int, lam_rad: float,
                margin_m: float, threshold_m: float, min_points: int, range_noise_m: float,
                min_length_m: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray,
                                              IntArray]:
    """The lines of one scan (steps 2-4, as :func:`_line_arrays`), in scan order, from its
    returns: their beam indices (ascending), ranges and points (n, 2) in R."""
    bounds = _cluster_bounds(beams, ranges, points, increment_rad, bridged, lam_rad, margin_m)
    big = np.flatnonzero(bounds[1:] - bounds[:-1] >= min_points)
    starts, ends = _segment_clusters(points, bounds[big], bounds[big + 1] - 1, threshold_m)
    long = np.flatnonzero(ends - starts + 1 >= min_points)
    dirs = np.empty_like(points)                                      # u_i = (p_i - t) / r_i
    dirs[:, 0] = (points[:, 0] - mount_x_m) / ranges
    dirs[:, 1] = (points[:, 1] - mount_y_m) / ranges
    return _line_arrays(points, dirs, starts[long], ends[long], range_noise_m, min_length_m)


@njit(cache=True)
def _intersect(alpha_1: float, rho_1: float, cov_1: FloatArray, alpha_2: float, rho_2: float,
               cov_2: FloatArray, point: FloatArray, cov: FloatArray) -> None:
    """Intersection of two lines (step 5), written to point (2,), and its covariance, to
    cov (2, 2): with ``v_k = A^-1 e_k`` the columns of J are ``-(t_k . p) v_k`` and ``v_k``,
    so the covariance is ``sum_k (q_k^T C_k q_k) v_k v_k^T``, ``q_k = (-(t_k . p), 1)``."""
    c1, s1, c2, s2 = math.cos(alpha_1), math.sin(alpha_1), math.cos(alpha_2), math.sin(alpha_2)
    det = c1 * s2 - s1 * c2
    v1x, v1y, v2x, v2y = s2 / det, -c2 / det, -s1 / det, c1 / det     # the columns of A^-1
    px, py = rho_1 * v1x + rho_2 * v2x, rho_1 * v1y + rho_2 * v2y
    along_1, along_2 = py * c1 - px * s1, py * c2 - px * s2           # t_k . p
    var_1 = along_1 * along_1 * cov_1[0, 0] - 2.0 * along_1 * cov_1[0, 1] + cov_1[1, 1]
    var_2 = along_2 * along_2 * cov_2[0, 0] - 2.0 * along_2 * cov_2[0, 1] + cov_2[1, 1]
    point[0], point[1] = px, py
    cov[0, 0] = var_1 * v1x * v1x + var_2 * v2x * v2x
    cov[0, 1] = cov[1, 0] = var_1 * v1x * v1y + var_2 * v2x * v2y
    cov[1, 1] = var_1 * v1y * v1y + var_2 * v2y * v2y


@njit(cache=True)
def _nearest_ends(first: FloatArray, second: FloatArray) -> tuple[float, int, int]:
    """Distance between the nearest endpoints of two segments (2, 2), and which ends they are
    (the first pair of (0, 0), (0, 1), (1, 0), (1, 1) if tied)."""
    gap, end_1, end_2 = math.inf, 0, 0
    for a in range(2):
        for b in range(2):
            d = _distance(first[a], second[b])
            if d < gap:
                gap, end_1, end_2 = d, a, b
    return gap, end_1, end_2


@njit(cache=True)
def _leg_angle(first: FloatArray, end_1: int, second: FloatArray, end_2: int) -> float:
    """Angle between two segments (2, 2) leaving their endpoints end_1 and end_2."""
    x1, y1 = first[1 - end_1, 0] - first[end_1, 0], first[1 - end_1, 1] - first[end_1, 1]
    x2, y2 = second[1 - end_2, 0] - second[end_2, 0], second[1 - end_2, 1] - second[end_2, 1]
    cosine = (x1 * x2 + y1 * y2) / (math.hypot(x1, y1) * math.hypot(x2, y2))
    return math.acos(max(-1.0, min(1.0, cosine)))


@njit(cache=True)
def _corners(lines: FloatArray, covs: FloatArray, segments: FloatArray, spacing: FloatArray,
             max_gap_m: float, gap_spacings: float, min_angle_rad: float,
             max_angle_rad: float) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Corners (step 5) between the lines as :func:`_line_arrays` gives them: the pairs of
    lines (C, 2), the points (C, 2), their covariances (C, 2, 2) and angles (C,)."""
    size = len(lines) * (len(lines) - 1) // 2
    pairs, angles = np.empty((size, 2), np.int64), np.empty(size)
    points, corner_covs = np.empty((size, 2)), np.empty((size, 2, 2))
    count = 0
    for i in range(len(lines)):
        for j in range(i + 1, len(lines)):
            gap, end_i, end_j = _nearest_ends(segments[i], segments[j])
            allowed_i = max_gap_m + gap_spacings * spacing[i, end_i]
            allowed_j = max_gap_m + gap_spacings * spacing[j, end_j]
            if gap > allowed_i + allowed_j or abs(math.sin(lines[i, 0] - lines[j, 0])) < 1e-6:
                continue                         # the segments do not nearly meet, or parallel
            angle = _leg_angle(segments[i], end_i, segments[j], end_j)
            if not min_angle_rad <= angle <= max_angle_rad:
                continue
            _intersect(lines[i, 0], lines[i, 1], covs[i], lines[j, 0], lines[j, 1], covs[j],
                       points[count], corner_covs[count])
            if (_distance(points[count], segments[i, end_i]) <= allowed_i
                    and _distance(points[count], segments[j, end_j]) <= allowed_j):
                pairs[count, 0], pairs[count, 1], angles[count] = i, j, angle
                count += 1
    return pairs[:count], points[:count], corner_covs[:count], angles[:count]


@njit(cache=True)
def scan_features(ranges_m: FloatArray, directions_r: FloatArray, mount_x_m: float,
                  mount_y_m: float, increment_rad: float, parameters: KernelParameters
                  ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, IntArray, IntArray,
                             FloatArray, FloatArray, FloatArray]:
    """The features of one scan (steps 1-5) as the fields of :class:`FeatureArrays`, from its
    ranges (n_beams,) (NaN: no return), the beams' directions (n_beams, 2) in R, the mount's
    position, the angle between beams and the config's :func:`kernel_parameters`."""
    (bridged, lam_rad, margin_m, threshold_m, min_points, range_noise_m, min_length_m,
     corner_max_gap_m, corner_gap_spacings, corner_min_angle_rad, corner_max_angle_rad,
     ) = parameters
    beams, points = returns_r(ranges_m, directions_r, mount_x_m, mount_y_m)
    lines, covs, segments, spacing, n_points = _scan_lines(
        beams, ranges_m[beams], points, mount_x_m, mount_y_m, increment_rad, bridged, lam_rad,
        margin_m, threshold_m, min_points, range_noise_m, min_length_m)
    pairs, corner_points, corner_covs, angles = _corners(
        lines, covs, segments, spacing, corner_max_gap_m, corner_gap_spacings,
        corner_min_angle_rad, corner_max_angle_rad)
    return lines, covs, segments, spacing, n_points, pairs, corner_points, corner_covs, angles


def _breakpoint_parameters(config: FeatureConfig) -> tuple[int, float, float]:
    """The bridged beam step, lambda (rad) and the noise margin (m) of the breakpoints."""
    return (config.max_gap_beams + 1, math.radians(config.breakpoint_incidence_deg),
            config.breakpoint_sigmas * config.range_noise_m)


def clusters(ranges_m: FloatArray, increment_rad: float, points_r: FloatArray,
             config: FeatureConfig) -> list[np.ndarray]:
    """Beam indices of each cluster of contiguous returns (step 2), in scan order."""
    beams = np.flatnonzero(np.isfinite(ranges_m))
    bounds = _cluster_bounds(beams, ranges_m[beams], kernel_array(points_r[beams], -1, 2),
                             increment_rad, *_breakpoint_parameters(config))
    return [beams[start:stop] for start, stop in itertools.pairwise(bounds) if stop > start]


def split(points: FloatArray, threshold_m: float) -> list[Run]:
    """Iterative end-point fit: inclusive index runs (start, end), in order (step 3)."""
    starts, ends = np.empty(len(points), np.int64), np.empty(len(points), np.int64)
    count = _split(kernel_array(points, -1, 2), threshold_m, starts, ends)
    return list(zip(starts[:count].tolist(), ends[:count].tolist(), strict=True))


def segment_clusters(points_r: FloatArray, clusters: list[Run], threshold_m: float) -> list[Run]:
    """Split, then merge and refine until nothing more merges (step 3): the runs of clusters
    (first, last) (in order) of points (n, 2), in order."""
    firsts, lasts = np.array(clusters, np.int64).reshape(-1, 2).T
    starts, ends = _segment_clusters(kernel_array(points_r, -1, 2), np.ascontiguousarray(firsts),
                                     np.ascontiguousarray(lasts), threshold_m)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def fit_line(points_r: FloatArray) -> tuple[float, float]:
    """Total-least-squares line (alpha rad, rho m), rho >= 0, through points (n >= 2, 2)."""
    alpha, rho, _, _ = _fit(kernel_array(points_r, -1, 2))
    return alpha, rho


def line_covariance(points_r: FloatArray, beam_dirs_r: FloatArray, alpha_rad: float,
                    range_noise_m: float) -> FloatArray:
    """First-order covariance (2, 2) of the TLS (alpha, rho) from range noise (step 4)."""
    cov = np.empty((2, 2))
    cx, cy = points_r.mean(axis=0)
    _covariance(kernel_array(points_r, -1, 2), kernel_array(beam_dirs_r, -1, 2), alpha_rad,
                cx, cy, range_noise_m, cov)
    return cov


def intersect(first: LineFeature, second: LineFeature) -> tuple[FloatArray, FloatArray]:
    """Intersection point (2,) of two lines in R and its covariance (2, 2) (step 5)."""
    point, cov = np.empty(2), np.empty((2, 2))
    _intersect(first.alpha_rad, first.rho_m, kernel_array(first.cov, 2, 2), second.alpha_rad,
               second.rho_m, kernel_array(second.cov, 2, 2), point, cov)
    return point, cov


def _line_features(lines: FloatArray, covs: FloatArray, segments: FloatArray,
                   spacing: FloatArray, n_points: IntArray) -> tuple[LineFeature, ...]:
    """The line features of the arrays of :func:`_line_arrays` (made read-only)."""
    return tuple(LineFeature(alpha, rho, cov, ends, n, (first, last))
                 for (alpha, rho), cov, ends, n, (first, last)
                 in zip(lines.tolist(), _readonly(covs), _readonly(segments), n_points.tolist(),
                        spacing.tolist(), strict=True))


def _corner_parameters(config: FeatureConfig) -> tuple[float, float, float, float]:
    """The largest gap (m), the spacings added to it and the angle range (rad) of corners."""
    return (config.corner_max_gap_m, config.corner_gap_spacings,
            math.radians(config.corner_min_angle_deg), math.radians(config.corner_max_angle_deg))


def _corner_features(pairs: IntArray, points: FloatArray, corner_covs: FloatArray,
                     angles: FloatArray) -> tuple[CornerFeature, ...]:
    """The corner features of the arrays of :func:`_corners` (made read-only)."""
    return tuple(CornerFeature(point, cov, (i, j), angle)
                 for point, cov, (i, j), angle
                 in zip(_readonly(points), _readonly(corner_covs), pairs.tolist(),
                        angles.tolist(), strict=True))


def find_corners(lines: tuple[LineFeature, ...] | list[LineFeature],
                 config: FeatureConfig) -> tuple[CornerFeature, ...]:
    """Corners (step 5) between every pair of lines whose endpoints nearly meet."""
    arrays = [np.array([[line.alpha_rad, line.rho_m] for line in lines]).reshape(-1, 2),
              np.array([line.cov for line in lines], float).reshape(-1, 2, 2),
              np.array([line.endpoints_r for line in lines], float).reshape(-1, 2, 2),
              np.array([line.end_spacing_m for line in lines], float).reshape(-1, 2)]
    return _corner_features(*_corners(*arrays, *_corner_parameters(config)))


def kernel_parameters(config: FeatureConfig) -> KernelParameters:
    """The parameters of :func:`scan_features` from the config."""
    return (*_breakpoint_parameters(config), config.split_distance_m, config.min_points,
            config.range_noise_m, config.min_length_m, *_corner_parameters(config))


def feature_arrays(scan: LaserScan, mount: LaserMount,
                   config: FeatureConfig = FeatureConfig()) -> FeatureArrays:
    """Lines and corners of one scan from the scanner on ``mount``, in R, as arrays."""
    return FeatureArrays(*scan_features(scan.ranges_m, scan.directions_r(mount), mount.x_m,
                                        mount.y_m, scan.angle_increment_rad,
                                        kernel_parameters(config)))


def extract_features(scan: LaserScan, mount: LaserMount,
                     config: FeatureConfig = FeatureConfig()) -> ScanFeatures:
    """Lines and corners of one scan, in R (:func:`feature_arrays` as feature values)."""
    found = feature_arrays(scan, mount, config)
    return ScanFeatures(scan.stamp_s, scan.scanner,
                        _line_features(*found[:5]), _corner_features(*found[5:]))
