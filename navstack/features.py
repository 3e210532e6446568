"""Line and corner features from one laser scan: split-and-merge with total-least-squares lines.

Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines", IEEE RAM 2018, "Localization
and Car Tracking": the feature-based EKF localises against line segments and corners extracted
from the two S300 scans. Algorithm (Nguyen et al., "A comparison of line extraction algorithms
using 2D laser rangefinder", IROS 2005: split-and-merge; Borges & Aldon, J. Intell. Robot. Syst.
2004: adaptive breakpoints; Arras & Siegwart, SPIE 1997: line covariance):

1. Points in R: ``p_i = R(yaw) r_i (cos phi_i, sin phi_i) + t_mount`` for the beams with a
   return; u_i is the beam direction in R.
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
   runs). Runs shorter than ``min_points`` or ``min_length_m`` are dropped. The TLS line of any
   run comes in O(1) from prefix sums of the cluster's moments (:class:`RunFits`).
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
   var(rho) = sigma^2 / n + s_bar^2 var(alpha), cov = s_bar var(alpha)). The endpoints are the
   first and last points projected onto the line.
5. Corners: two lines meeting at an angle (between the legs, away from the corner) in
   ``[corner_min_angle_deg, corner_max_angle_deg]`` whose intersection lies within
   ``g_k = corner_max_gap_m + corner_gap_spacings * h_k`` of each line's nearer endpoint, h_k the
   spacing of the points at that endpoint (far away, or at grazing incidence, a segment's last
   point can be several decimetres short of the true corner); the corner is the intersection
   ``A p = (rho_1, rho_2)``, ``A = [[cos a1, sin a1], [cos a2, sin a2]]``, and with
   ``d p / d rho_k = A^-1 e_k`` and ``d p / d alpha_k = -(t_k . p) A^-1 e_k`` its covariance is
   ``J blockdiag(C_1, C_2) J^T`` (the two lines' points are independent).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray
from navstack.sensing.laser import LaserMount, LaserScan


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


def clusters(ranges_m: FloatArray, increment_rad: float, points_r: FloatArray,
             config: FeatureConfig) -> list[np.ndarray]:
    """Beam indices of each cluster of contiguous returns (step 2), in scan order."""
    idx = np.flatnonzero(np.isfinite(ranges_m))
    if len(idx) == 0:
        return []
    step = np.diff(idx)
    dphi = step * increment_rad
    lam = math.radians(config.breakpoint_incidence_deg)
    r_near = np.minimum(ranges_m[idx[:-1]], ranges_m[idx[1:]])
    with np.errstate(divide="ignore", invalid="ignore"):
        d_max = r_near * np.sin(dphi) / np.sin(lam - dphi)
    d_max = d_max + config.breakpoint_sigmas * config.range_noise_m
    jump = np.linalg.norm(points_r[idx[1:]] - points_r[idx[:-1]], axis=1)
    breaks = (step > config.max_gap_beams + 1) | (dphi >= lam) | (jump > d_max)
    bounds = [0, *(np.flatnonzero(breaks) + 1).tolist(), len(idx)]
    return [idx[start:end] for start, end in itertools.pairwise(bounds)]     # np.split


def _chord_distances(points: FloatArray) -> FloatArray:
    """Distance of each point (n, 2) from the chord through the first and last point."""
    rel = points - points[0]
    chord_x, chord_y = rel[-1].tolist()
    length = math.hypot(chord_x, chord_y)
    if length < 1e-12:
        return np.hypot(rel[:, 0], rel[:, 1])
    return np.abs(rel[:, 0] * chord_y - rel[:, 1] * chord_x) / length


def split(points: FloatArray, threshold_m: float) -> list[tuple[int, int]]:
    """Iterative end-point fit: inclusive index runs (start, end), in order (step 3)."""
    runs, stack = [], [(0, len(points) - 1)]
    while stack:
        start, end = stack.pop()
        if end - start >= 2:
            dist = _chord_distances(points[start:end + 1])
            k = int(dist[1:-1].argmax()) + 1
            if dist[k] > threshold_m:
                stack += [(start + k, end), (start, start + k)]
                continue
        runs.append((start, end))
    return runs


Line = tuple[float, float]      # (alpha rad, rho m), Hessian normal form in R


def _tls(cx: float, cy: float, sxx: float, syy: float, sxy: float) -> Line:
    """TLS line from the centroid and the central second moments, rho >= 0 (step 4)."""
    alpha = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)           # in [-pi/2, pi/2]
    rho = cx * math.cos(alpha) + cy * math.sin(alpha)
    if rho < 0.0:
        alpha, rho = alpha + math.pi, -rho
    return (alpha - 2.0 * math.pi if alpha > math.pi else alpha), rho


def fit_line(points_r: FloatArray) -> Line:
    """Total-least-squares line (alpha rad, rho m), rho >= 0, through points (n >= 2, 2)."""
    c = points_r.sum(axis=0) / len(points_r)
    d = points_r - c
    (sxx, sxy), (_, syy) = (d.T @ d).tolist()
    return _tls(float(c[0]), float(c[1]), sxx, syy, sxy)


def _residuals(points_r: FloatArray, line: Line) -> FloatArray:
    """Signed distances of points (n, 2) from a line."""
    alpha, rho = line
    return points_r @ np.array([math.cos(alpha), math.sin(alpha)]) - rho


class RunFits:
    """The TLS line of any run of one cluster's points in O(1), from prefix sums of moments.

    The points are centred on their mean first, which keeps the sums well conditioned.
    """

    def __init__(self, points_r: FloatArray) -> None:
        self.points = points_r
        origin = points_r.mean(axis=0)
        self._origin = origin.tolist()
        d = points_r - origin
        moments = np.zeros((len(d) + 1, 5))       # a zero row, then x, y, xx, yy, xy per point
        moments[1:, :2] = d
        moments[1:, 2:4] = d * d
        moments[1:, 4] = d[:, 0] * d[:, 1]
        self._cum = moments.cumsum(axis=0)

    def line(self, start: int, end: int) -> Line:
        """TLS line through points[start..end] (inclusive)."""
        n = end - start + 1
        sx, sy, sxx, syy, sxy = (self._cum[end + 1] - self._cum[start]).tolist()
        cx, cy = sx / n, sy / n
        ox, oy = self._origin
        return _tls(cx + ox, cy + oy, sxx - n * cx * cx, syy - n * cy * cy, sxy - n * cx * cy)

    def residuals(self, line: Line, start: int, end: int) -> FloatArray:
        return _residuals(self.points[start:end + 1], line)

    def max_residual(self, start: int, end: int) -> float:
        """Largest distance of points[start..end] from their own TLS line."""
        return float(np.maximum.reduce(np.abs(self.residuals(self.line(start, end), start, end))))


def merge(fits: RunFits, runs: list[tuple[int, int]],
          threshold_m: float) -> list[tuple[int, int]]:
    """Join adjacent runs while the line through their union fits every point (step 3)."""
    runs = list(runs)
    i = 0
    while i < len(runs) - 1:
        start, end = runs[i][0], runs[i + 1][1]
        if fits.max_residual(start, end) <= threshold_m:
            runs[i:i + 2] = [(start, end)]
            i = max(i - 1, 0)
        else:
            i += 1
    return runs


def refine_breaks(fits: RunFits, runs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Move each break between adjacent runs to where the two fitted lines cross over (3b).

    For runs A = [s_a, e_a] and B = [s_b, e_b] (sharing or touching at the break), the new last
    point k of A minimises ``sum_{i <= k} d_A(i)^2 + sum_{i > k} d_B(i)^2`` over the union, so
    every point goes to one line only and no point of one leg biases the other.
    """
    runs = list(runs)
    for i in range(len(runs) - 1):
        (s_a, e_a), (s_b, e_b) = runs[i], runs[i + 1]
        if s_b > e_a + 1 or e_a - s_a < 1 or e_b - s_b < 1 or e_b - s_a < 3:
            continue            # not adjacent, or too few points for two lines of >= 2
        d_a = fits.residuals(fits.line(s_a, e_a), s_a, e_b) ** 2
        d_b = fits.residuals(fits.line(s_b, e_b), s_a, e_b) ** 2
        cost = d_a.cumsum() + (np.add.reduce(d_b) - d_b.cumsum())   # A takes the union's [:k + 1]
        k = int(cost[1:-2].argmin()) + 1                            # each keeps >= 2 points
        runs[i], runs[i + 1] = (s_a, s_a + k), (s_a + k + 1, e_b)
    return runs


def segment_cluster(points_r: FloatArray, threshold_m: float,
                    max_rounds: int = 4) -> list[tuple[int, int]]:
    """Split, then merge and refine until nothing more merges (step 3)."""
    runs = split(points_r, threshold_m)
    if len(runs) == 1:
        return runs
    fits = RunFits(points_r)
    runs = refine_breaks(fits, merge(fits, runs, threshold_m))
    for _ in range(max_rounds):
        merged = merge(fits, runs, threshold_m)
        if len(merged) == len(runs):
            break
        runs = refine_breaks(fits, merged)
    return runs


def line_covariance(points_r: FloatArray, beam_dirs_r: FloatArray, alpha_rad: float,
                    range_noise_m: float) -> FloatArray:
    """First-order covariance (2, 2) of the TLS (alpha, rho) from range noise (step 4)."""
    cos_a, sin_a = math.cos(alpha_rad), math.sin(alpha_rad)
    s = points_r @ np.array([-sin_a, cos_a])
    s_bar = float(np.add.reduce(s)) / len(s)                  # s.mean()
    centred = s - s_bar
    a = -centred / float(centred @ centred)
    b = 1.0 / len(s) + s_bar * a
    var = (range_noise_m * (beam_dirs_r @ np.array([cos_a, sin_a]))) ** 2
    ab = np.array([a, b])
    return (ab * var) @ ab.T


def _line_feature(points_r: FloatArray, dirs_r: FloatArray,
                  config: FeatureConfig) -> LineFeature | None:
    """The line through points (n, 2), or None if its segment is shorter than min_length_m."""
    alpha, rho = fit_line(points_r)
    normal = np.array([math.cos(alpha), math.sin(alpha)])
    ends = points_r[[0, -1]]
    ends = ends - (ends @ normal - rho)[:, None] * normal
    if math.dist(*ends.tolist()) < config.min_length_m:
        return None
    cov = line_covariance(points_r, dirs_r, alpha, config.range_noise_m)
    first, second, last_but_one, last = points_r[[0, 1, -2, -1]].tolist()
    spacing = (math.dist(first, second), math.dist(last, last_but_one))
    return LineFeature(alpha, rho, _readonly(cov), _readonly(ends), len(points_r), spacing)


def extract_lines(scan: LaserScan, mount: LaserMount,
                  config: FeatureConfig) -> tuple[LineFeature, ...]:
    """The line features (steps 1-4) of one scan, in R, in scan order."""
    points_r = scan.points_r(mount)
    phi_r = scan.angles_rad + mount.yaw_rad
    dirs_r = np.stack([np.cos(phi_r), np.sin(phi_r)], axis=1)
    lines = []
    for beams in clusters(scan.ranges_m, scan.angle_increment_rad, points_r, config):
        if len(beams) < config.min_points:
            continue
        pts, dirs = points_r[beams], dirs_r[beams]
        for start, end in segment_cluster(pts, config.split_distance_m):
            if end - start + 1 < config.min_points:
                continue
            line = _line_feature(pts[start:end + 1], dirs[start:end + 1], config)
            if line is not None:
                lines.append(line)
    return tuple(lines)


def intersect(first: LineFeature, second: LineFeature) -> tuple[FloatArray, FloatArray]:
    """Intersection point (2,) of two lines in R and its covariance (2, 2) (step 5)."""
    a1, a2 = first.alpha_rad, second.alpha_rad
    A = np.array([[math.cos(a1), math.sin(a1)], [math.cos(a2), math.sin(a2)]])
    A_inv = np.linalg.inv(A)
    p = A_inv @ np.array([first.rho_m, second.rho_m])
    along = [float(p @ [-math.sin(a), math.cos(a)]) for a in (a1, a2)]
    # columns: -along_1 A^-1 e_1, A^-1 e_1, -along_2 A^-1 e_2, A^-1 e_2
    J = A_inv[:, [0, 0, 1, 1]] * np.array([-along[0], 1.0, -along[1], 1.0])
    C = np.zeros((4, 4))
    C[:2, :2], C[2:, 2:] = first.cov, second.cov
    return p, J @ C @ J.T


def _leg_direction(line: LineFeature, end: int) -> FloatArray:
    """Unit vector along the segment from endpoint ``end`` towards the other one."""
    d = line.endpoints_r[1 - end] - line.endpoints_r[end]
    return d / math.sqrt(d @ d)                                # np.linalg.norm(d)


def _allowed_gap(line: LineFeature, end: int, config: FeatureConfig) -> float:
    """How far the corner may lie from this endpoint of the line, m."""
    return config.corner_max_gap_m + config.corner_gap_spacings * line.end_spacing_m[end]


def _corner_pair(first: LineFeature, second: LineFeature, end_i: int, end_j: int,
                 config: FeatureConfig) -> tuple[FloatArray, FloatArray, float] | None:
    """Point, covariance and leg angle if two lines meeting at these endpoints form a corner."""
    if abs(math.sin(first.alpha_rad - second.alpha_rad)) < 1e-6:
        return None                                              # (anti)parallel: no corner
    cos_angle = float(_leg_direction(first, end_i) @ _leg_direction(second, end_j))
    angle = math.acos(max(-1.0, min(1.0, cos_angle)))
    if not (math.radians(config.corner_min_angle_deg) <= angle
            <= math.radians(config.corner_max_angle_deg)):
        return None
    point, cov = intersect(first, second)
    p = point.tolist()
    if (math.dist(p, first.endpoints_r[end_i].tolist()) > _allowed_gap(first, end_i, config)
            or math.dist(p, second.endpoints_r[end_j].tolist())
            > _allowed_gap(second, end_j, config)):
        return None
    return point, cov, angle


def find_corners(lines: tuple[LineFeature, ...] | list[LineFeature],
                 config: FeatureConfig) -> tuple[CornerFeature, ...]:
    """Corners (step 5) between every pair of lines whose endpoints nearly meet."""
    if len(lines) < 2:
        return ()
    n = len(lines)
    ends = np.stack([line.endpoints_r for line in lines])              # (L, 2 ends, 2)
    gaps = np.linalg.norm(ends[:, None, :, None, :] - ends[None, :, None, :, :], axis=-1)
    nearest = gaps.reshape(n, n, 4).argmin(axis=2)                     # (L, L): end_i * 2 + end_j
    end_i, end_j = np.divmod(nearest, 2)
    allowed = (config.corner_max_gap_m                                 # _allowed_gap, (L, 2 ends)
               + config.corner_gap_spacings * np.array([line.end_spacing_m for line in lines]))
    rows, cols = np.indices((n, n))
    reach = allowed[rows, end_i] + allowed[cols, end_j]
    close = np.triu(gaps.reshape(n, n, 4)[rows, cols, nearest] <= reach, k=1)
    corners = []
    for i, j in zip(*np.nonzero(close), strict=True):
        found = _corner_pair(lines[i], lines[j], int(end_i[i, j]), int(end_j[i, j]), config)
        if found is not None:
            point, cov, angle = found
            corners.append(CornerFeature(_readonly(point), _readonly(cov), (int(i), int(j)),
                                         angle))
    return tuple(corners)


def extract_features(scan: LaserScan, mount: LaserMount,
                     config: FeatureConfig = FeatureConfig()) -> ScanFeatures:
    """Lines and corners of one scan, in R."""
    lines = extract_lines(scan, mount, config)
    return ScanFeatures(scan.stamp_s, scan.scanner, lines, find_corners(lines, config))
