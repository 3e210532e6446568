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
   run comes in O(1) from prefix sums of the cluster's moments (:class:`RunFits`); the squared
   distances from it add up to the smaller eigenvalue of the run's scatter, so a union whose
   mean square exceeds ``split_distance_m^2`` cannot merge and needs no residuals. A cluster
   is a few dozen points, so step 3 works in plain floats, one cluster at a time; only the dot
   products with line normals go through numpy (its matvec rounds them with a fused
   multiply-add, which plain floats cannot repeat).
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
   the line. All lines of a scan are fitted together, from sums over their runs.
5. Corners: two lines meeting at an angle (between the legs, away from the corner) in
   ``[corner_min_angle_deg, corner_max_angle_deg]`` whose intersection lies within
   ``g_k = corner_max_gap_m + corner_gap_spacings * h_k`` of each line's nearer endpoint, h_k the
   spacing of the points at that endpoint (far away, or at grazing incidence, a segment's last
   point can be several decimetres short of the true corner); the corner is the intersection
   ``A p = (rho_1, rho_2)``, ``A = [[cos a1, sin a1], [cos a2, sin a2]]``, and with
   ``d p / d rho_k = A^-1 e_k`` and ``d p / d alpha_k = -(t_k . p) A^-1 e_k`` its covariance is
   ``J blockdiag(C_1, C_2) J^T`` (the two lines' points are independent), that is
   ``sum_k (q_k^T C_k q_k) v_k v_k^T`` with ``v_k = A^-1 e_k`` and ``q_k = (-(t_k . p), 1)``.
   Lines whose endpoints' bounding boxes, grown by the larger g_k, do not overlap are skipped.
"""

from __future__ import annotations

import functools
import itertools
import math
import operator
from collections.abc import Iterable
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


Run = tuple[int, int]       # (start, end) indices of a run of points, inclusive


@functools.lru_cache(maxsize=16)
def _breakpoint_sines(increment_rad: float, lam_rad: float,
                      bridged: int) -> tuple[FloatArray, FloatArray]:
    """sin(dphi) and sin(lambda - dphi) for steps of 0..bridged beams (the same every scan)."""
    table = np.arange(bridged + 1) * increment_rad
    return _readonly(np.sin(table)), _readonly(np.sin(lam_rad - table))


def _cluster_bounds(ranges_m: FloatArray, increment_rad: float, beams: np.ndarray,
                    xy: FloatArray, config: FeatureConfig) -> list[int]:
    """Cluster c (step 2) is returns ``bounds[c]:bounds[c + 1]``, for the returns of
    ``beams`` (beam indices, ascending) with their ranges and coordinates xy (2, n) in R."""
    step = beams[1:] - beams[:-1]
    dphi = step * increment_rad
    lam = math.radians(config.breakpoint_incidence_deg)
    bridged = config.max_gap_beams + 1          # longer steps break anyway: sin of these only
    sin_dphi, sin_rest = _breakpoint_sines(increment_rad, lam, bridged)
    small = np.minimum(step, bridged)
    with np.errstate(divide="ignore", invalid="ignore"):
        d_max = np.minimum(ranges_m[:-1], ranges_m[1:]) * sin_dphi[small] / sin_rest[small]
    d_max = d_max + config.breakpoint_sigmas * config.range_noise_m
    gap_x, gap_y = xy[:, 1:] - xy[:, :-1]
    jump = np.sqrt(gap_x * gap_x + gap_y * gap_y)                   # np.linalg.norm(gap, axis=1)
    breaks = (step > bridged) | (dphi >= lam) | (jump > d_max)
    return [0, *(np.flatnonzero(breaks) + 1).tolist(), len(beams)]


def clusters(ranges_m: FloatArray, increment_rad: float, points_r: FloatArray,
             config: FeatureConfig) -> list[np.ndarray]:
    """Beam indices of each cluster of contiguous returns (step 2), in scan order."""
    beams = np.flatnonzero(np.isfinite(ranges_m))
    if len(beams) == 0:
        return []
    bounds = _cluster_bounds(ranges_m[beams], increment_rad, beams,
                             points_r.take(beams, axis=0).T, config)
    return [beams[start:end] for start, end in itertools.pairwise(bounds)]     # np.split


def _farthest(xs: list[float], ys: list[float], start: int, end: int) -> tuple[float, int]:
    """The largest distance of an inner point of run [start, end] (>= 3 points) from the chord
    through its end points, and the first point that far (the first point's distance if the
    end points coincide)."""
    x0, y0 = xs[start], ys[start]
    chord_x, chord_y = xs[end] - x0, ys[end] - y0
    length = math.hypot(chord_x, chord_y)
    inner_x, inner_y = xs[start + 1:end], ys[start + 1:end]
    if length < 1e-12:
        dist = np.hypot(np.subtract(inner_x, x0), np.subtract(inner_y, y0)).tolist()
    else:
        dist = [abs((x - x0) * chord_y - (y - y0) * chord_x) / length
                for x, y in zip(inner_x, inner_y, strict=True)]
    farthest = max(dist)
    return farthest, start + 1 + dist.index(farthest)


def _split_runs(xs: list[float], ys: list[float], runs: list[Run],
                threshold_m: float) -> list[Run]:
    """Iterative end-point fit of runs (in order) of points (xs, ys): the runs it leaves, in
    order (step 3). The split point belongs to both halves."""
    done, todo = [], list(runs)
    while todo:
        start, end = todo.pop()
        if end - start >= 2:
            farthest, k = _farthest(xs, ys, start, end)
            if farthest > threshold_m:
                todo += [(start, k), (k, end)]
                continue
        done.append((start, end))
    return sorted(done)


def split(points: FloatArray, threshold_m: float) -> list[Run]:
    """Iterative end-point fit: inclusive index runs (start, end), in order (step 3)."""
    xs, ys = points.T.tolist()
    return _split_runs(xs, ys, [(0, len(points) - 1)], threshold_m)


Line = tuple[float, float]      # (alpha rad, rho m), Hessian normal form in R


def _tls(cx: float, cy: float, sxx: float, syy: float, sxy: float) -> Line:
    """TLS line from the centroid and the central second moments, rho >= 0 (step 4)."""
    alpha = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)           # in [-pi/2, pi/2]
    rho = cx * math.cos(alpha) + cy * math.sin(alpha)
    if rho < 0.0:
        alpha, rho = alpha + math.pi, -rho
    return (alpha - 2.0 * math.pi if alpha > math.pi else alpha), rho


def _normal(line: Line) -> list[float]:
    return [math.cos(line[0]), math.sin(line[0])]


def _prefix_sums(values: Iterable[float]) -> list[float]:
    """0, then the running sums of values (in order, as numpy's cumsum)."""
    return list(itertools.accumulate(values, initial=0.0))


class RunFits:
    """The TLS line of any run of one cluster's points in O(1), from prefix sums of moments.

    The cluster is points[first..last] (all points by default); runs are in the indices of
    points (n, 2), whose coordinates xs, ys may be given as lists. The points are centred on
    the cluster's mean first, which keeps the sums well conditioned.
    """

    def __init__(self, points_r: FloatArray, first: int = 0, last: int | None = None,
                 xs: list[float] | None = None, ys: list[float] | None = None) -> None:
        self.points = points_r
        last = len(points_r) - 1 if last is None else last
        if xs is None or ys is None:
            xs, ys = points_r.T.tolist()
        xs, ys = xs[first:last + 1], ys[first:last + 1]
        n = len(xs)
        ox, oy = functools.reduce(operator.add, xs) / n, functools.reduce(operator.add, ys) / n
        dx, dy = [x - ox for x in xs], [y - oy for y in ys]
        self._origin = ox, oy                                           # points.mean(axis=0)
        self._sums = (_prefix_sums(dx), _prefix_sums(dy), _prefix_sums(map(operator.mul, dx, dx)),
                      _prefix_sums(map(operator.mul, dy, dy)),
                      _prefix_sums(map(operator.mul, dx, dy)))
        self._first = first
        self._fits: dict[Run, bool] = {}

    def _moments(self, start: int, end: int) -> tuple[int, float, float, float, float, float]:
        """Count, centroid (about the mean) and central second moments of a run."""
        n, a, b = end - start + 1, end + 1 - self._first, start - self._first
        sx, sy, sxx, syy, sxy = self._sums
        cx, cy = (sx[a] - sx[b]) / n, (sy[a] - sy[b]) / n
        return (n, cx, cy, (sxx[a] - sxx[b]) - n * cx * cx, (syy[a] - syy[b]) - n * cy * cy,
                (sxy[a] - sxy[b]) - n * cx * cy)

    def line(self, start: int, end: int) -> Line:
        """TLS line through points[start..end] (inclusive)."""
        _, cx, cy, sxx, syy, sxy = self._moments(start, end)
        ox, oy = self._origin
        return _tls(cx + ox, cy + oy, sxx, syy, sxy)

    def fits(self, start: int, end: int, threshold_m: float) -> bool:
        """Whether every point of points[start..end] is within threshold_m of their TLS line.

        The squared distances from the TLS line add up to the smaller eigenvalue of the scatter
        (from any line, to at least that), so a mean square above threshold_m^2 (with a margin
        far above round-off) settles it without the residuals. Answers are remembered.
        """
        if (start, end) not in self._fits:
            n, cx, cy, sxx, syy, sxy = self._moments(start, end)
            lam_min = 0.5 * (sxx + syy - math.hypot(sxx - syy, 2.0 * sxy))
            if lam_min > 1.0001 * n * threshold_m * threshold_m:
                self._fits[start, end] = False
            else:
                ox, oy = self._origin
                alpha, rho = _tls(cx + ox, cy + oy, sxx, syy, sxy)
                d = self.points[start:end + 1] @ [math.cos(alpha), math.sin(alpha)] - rho
                self._fits[start, end] = float(np.abs(d).max()) <= threshold_m
        return self._fits[start, end]


def merge(fits: RunFits, runs: list[Run], threshold_m: float) -> list[Run]:
    """Join adjacent runs while the line through their union fits every point (step 3)."""
    runs = list(runs)
    i = 0
    while i < len(runs) - 1:
        start, end = runs[i][0], runs[i + 1][1]
        if fits.fits(start, end, threshold_m):
            runs[i:i + 2] = [(start, end)]
            i = max(i - 1, 0)
        else:
            i += 1
    return runs


def _refinable(first: Run, second: Run) -> bool:
    """Whether two runs are adjacent, with enough points for two lines of >= 2 each."""
    (s_a, e_a), (s_b, e_b) = first, second
    return not (s_b > e_a + 1 or e_a - s_a < 1 or e_b - s_b < 1 or e_b - s_a < 3)


def _numpy_sum(values: list[float]) -> float:
    """np.add.reduce of values, in plain floats: numpy's pairwise summation (eight partial sums
    for up to 128 values, halves of a multiple of eight beyond), so the sum rounds the same."""
    n = len(values)
    if n < 8:
        total = 0.0
        for value in values:
            total += value
        return total
    if n > 128:
        half = n // 2 - (n // 2) % 8
        return _numpy_sum(values[:half]) + _numpy_sum(values[half:])
    partial, stop = values[:8], n - n % 8
    for i in range(8, stop, 8):
        partial = [a + b for a, b in zip(partial, values[i:i + 8], strict=True)]
    r0, r1, r2, r3, r4, r5, r6, r7 = partial
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for value in values[stop:]:
        total += value
    return total


def _crossover(points_r: FloatArray, start: int, end: int, line_a: Line, line_b: Line) -> int:
    """For the union [start, end] of two adjacent runs A and B of points (n, 2) and the lines
    fitted to them: the last point k of A (counted from start) minimising ``sum_{i <= k}
    d_A(i)^2 + sum_{i > k} d_B(i)^2``, each keeping >= 2 points.

    Unions are a dozen points or so: plain floats but for the dot products with the normals,
    which numpy's matvec rounds its own way (with a fused multiply-add).
    """
    (alpha_a, rho_a), (alpha_b, rho_b) = line_a, line_b
    normals = [[math.cos(alpha_a), math.sin(alpha_a)], [math.cos(alpha_b), math.sin(alpha_b)]]
    dot_a, dot_b = np.matvec(points_r[start:end + 1], np.array(normals)).tolist()
    sq_a = [(d := dot - rho_a) * d for dot in dot_a]
    sq_b = [(d := dot - rho_b) * d for dot in dot_b]
    total_b, stop = _numpy_sum(sq_b), end - start - 1
    cost = [a + (total_b - b) for a, b in zip(itertools.accumulate(sq_a[:stop]),
                                              itertools.accumulate(sq_b[:stop]), strict=True)]
    cost[0] = math.inf                                    # A keeps >= 2 points
    return cost.index(min(cost))                          # A takes the union's [:k + 1]


def refine_breaks(fits: RunFits, runs: list[Run]) -> list[Run]:
    """Move each break between adjacent runs to where the two fitted lines cross over (3b).

    For runs A = [s_a, e_a] and B = [s_b, e_b] (sharing or touching at the break), the new last
    point k of A minimises ``sum_{i <= k} d_A(i)^2 + sum_{i > k} d_B(i)^2`` over the union, so
    every point goes to one line only and no point of one leg biases the other.
    """
    runs = list(runs)
    for i in range(len(runs) - 1):
        (s_a, e_a), (s_b, e_b) = runs[i], runs[i + 1]
        if _refinable(runs[i], runs[i + 1]):
            k = _crossover(fits.points, s_a, e_b, fits.line(s_a, e_a), fits.line(s_b, e_b))
            runs[i], runs[i + 1] = (s_a, s_a + k), (s_a + k + 1, e_b)
    return runs


def _merge_and_refine(fits: RunFits, runs: list[Run], threshold_m: float,
                      max_rounds: int) -> list[Run]:
    """Merge and refine until nothing more merges (step 3)."""
    runs = refine_breaks(fits, merge(fits, runs, threshold_m))
    for _ in range(max_rounds):
        merged = merge(fits, runs, threshold_m)
        if len(merged) == len(runs):
            break
        runs = refine_breaks(fits, merged)
    return runs


def segment_clusters(points_r: FloatArray, xy: FloatArray, clusters: list[Run],
                     threshold_m: float, max_rounds: int = 4) -> list[Run]:
    """Split, then merge and refine until nothing more merges (step 3): the runs of clusters
    (start, end) (in order) of points (n, 2) (and xy, their transpose), in order.

    Each cluster is a few dozen points, so this works in plain floats, one cluster at a time
    (numpy's cost per call would dominate); only the dot products with the line normals use
    numpy, whose matvec rounds them its own way (with a fused multiply-add).
    """
    xs, ys = xy.tolist()
    segmented = []
    for first, last in clusters:
        runs = _split_runs(xs, ys, [(first, last)], threshold_m)
        if len(runs) > 1:
            runs = _merge_and_refine(RunFits(points_r, first, last, xs, ys), runs, threshold_m,
                                     max_rounds)
        segmented += runs
    return segmented


def segment_cluster(points_r: FloatArray, threshold_m: float, max_rounds: int = 4) -> list[Run]:
    """Split, then merge and refine until nothing more merges (step 3)."""
    return segment_clusters(points_r, np.array(points_r.T), [(0, len(points_r) - 1)],
                            threshold_m, max_rounds)


class _Rows:
    """Runs (start, end) of the columns of arrays, their columns concatenated."""

    def __init__(self, runs: list[Run]) -> None:
        self.n = [end - start + 1 for start, end in runs]
        self.first = list(itertools.accumulate(self.n, initial=0))[:-1]   # where each begins
        self.run = np.repeat(np.arange(len(runs)), self.n)             # the run of each
        self.columns = np.arange(len(self.run)) + np.repeat(
            [start - first for (start, _), first in zip(runs, self.first, strict=True)], self.n)

    def sums(self, values: FloatArray) -> FloatArray:
        """Sums (k, R) over each run of values (k, columns)."""
        return np.add.reduceat(values, self.first, axis=1)


def _fit_lines(xy: FloatArray, rows: _Rows) -> tuple[list[Line], FloatArray, FloatArray]:
    """The TLS lines through runs of points xy (2, n), their centroids (2, R), and their
    points about the centroids (2, columns of the runs)."""
    points = xy.take(rows.columns, axis=1)
    centroids = rows.sums(points) / rows.n
    d = points - centroids[:, rows.run]
    scatter = rows.sums(np.array([d[0] * d[0], d[1] * d[1], d[0] * d[1]])).T.tolist()
    lines = [_tls(cx, cy, sxx, syy, sxy) for (cx, cy), (sxx, syy, sxy)
             in zip(centroids.T.tolist(), scatter, strict=True)]
    return lines, centroids, d


def fit_line(points_r: FloatArray) -> Line:
    """Total-least-squares line (alpha rad, rho m), rho >= 0, through points (n >= 2, 2)."""
    (line,), _, _ = _fit_lines(np.array(points_r.T), _Rows([(0, len(points_r) - 1)]))
    return line


def _covariances(centred: FloatArray, dirs: FloatArray, rows: _Rows, alphas: FloatArray,
                 centroids: FloatArray, range_noise_m: float) -> FloatArray:
    """First-order covariances (R, 2, 2) of the TLS (alpha, rho) of runs from range noise
    (step 4), from their points about their centroids (2, R) and their beam directions
    (2, columns of the runs).

    With ``c_i = s_i - s_bar = t . (p_i - centroid)`` and ``w_i = sigma_r^2 (n . u_i)^2``, the
    sums over a_i and b_i reduce to ``S_ss = sum c_i^2`` and ``W_k = sum w_i c_i^k`` per line.
    """
    cos_a, sin_a = np.cos(alphas), np.sin(alphas)
    s_bar = centroids[1] * cos_a - centroids[0] * sin_a
    cos_a, sin_a = cos_a[rows.run], sin_a[rows.run]
    c = centred[1] * cos_a - centred[0] * sin_a
    w = range_noise_m * (dirs[0] * cos_a + dirs[1] * sin_a)
    w *= w
    wc = w * c
    s_ss, w_0, w_1, w_2 = rows.sums(np.array([c * c, w, wc, wc * c]))
    n = np.array(rows.n)
    var_alpha = w_2 / (s_ss * s_ss)                                     # sum w a^2
    cov = s_bar * var_alpha - w_1 / (n * s_ss)                          # sum w a b
    var_rho = w_0 / (n * n) - 2.0 * s_bar * w_1 / (n * s_ss) + s_bar * s_bar * var_alpha
    return np.array([var_alpha, cov, cov, var_rho]).T.reshape(-1, 2, 2)


def line_covariance(points_r: FloatArray, beam_dirs_r: FloatArray, alpha_rad: float,
                    range_noise_m: float) -> FloatArray:
    """First-order covariance (2, 2) of the TLS (alpha, rho) from range noise (step 4)."""
    centroid = points_r.mean(axis=0)
    return _covariances((points_r - centroid).T, beam_dirs_r.T, _Rows([(0, len(points_r) - 1)]),
                        np.array([alpha_rad]), centroid[:, None], range_noise_m)[0]


def _line_features(points_r: FloatArray, xy: FloatArray, dirs: FloatArray, runs: list[Run],
                   config: FeatureConfig) -> tuple[LineFeature, ...]:
    """The lines through runs of points (n, 2) (and xy (2, n), beam directions (2, n)) whose
    segments are at least min_length_m long (step 4)."""
    rows = _Rows(runs)
    lines, centroids, centred = _fit_lines(xy, rows)
    normals = np.array([_normal(line) for line in lines])
    ends = points_r.take(runs, axis=0)                                 # (R, 2 ends, 2)
    off = np.matvec(ends, normals) - np.array([rho for _, rho in lines])[:, None]
    ends = _readonly(ends - off[:, :, None] * normals[:, None, :])     # projected on the lines
    covs = _readonly(_covariances(centred, dirs.take(rows.columns, axis=1), rows,
                                  np.array([alpha for alpha, _ in lines]), centroids,
                                  config.range_noise_m))
    nearby = points_r.take([(start, start + 1, end - 1, end) for start, end in runs],
                           axis=0).tolist()
    return tuple(
        LineFeature(alpha, rho, cov, ends_k, n,
                    (math.dist(first, second), math.dist(last, last_but_one)))
        for n, (alpha, rho), cov, ends_k, end_points, (first, second, last_but_one, last)
        in zip(rows.n, lines, covs, ends, ends.tolist(), nearby, strict=True)
        if math.dist(*end_points) >= config.min_length_m)


def extract_lines(scan: LaserScan, mount: LaserMount, config: FeatureConfig,
                  points_r: FloatArray | None = None) -> tuple[LineFeature, ...]:
    """The line features (steps 1-4) of one scan, in R, in scan order; points_r is
    ``scan.points_r(mount)`` if the caller has it already."""
    beams = np.flatnonzero(np.isfinite(scan.ranges_m))
    if len(beams) == 0:
        return ()
    if points_r is None:
        points_r = scan.points_r(mount)
    points = points_r.take(beams, axis=0)                               # (n, 2), the returns
    xy = np.array(points.T)
    ranges = scan.ranges_m[beams]
    bounds = _cluster_bounds(ranges, scan.angle_increment_rad, beams, xy, config)
    clusters = [(first, stop - 1) for first, stop in itertools.pairwise(bounds)
                if stop - first >= config.min_points]
    runs = [(start, end) for start, end in segment_clusters(points, xy, clusters,
                                                            config.split_distance_m)
            if end - start + 1 >= config.min_points] if clusters else []
    if not runs:
        return ()
    dirs = (xy - [[mount.x_m], [mount.y_m]]) / ranges                  # u_i, as p_i = r_i u_i + t
    return _line_features(points, xy, dirs, runs, config)


def _allowed_gaps(line: LineFeature, config: FeatureConfig) -> tuple[float, float]:
    """How far the corner may lie from each endpoint of the line, m."""
    first, last = line.end_spacing_m
    return (config.corner_max_gap_m + config.corner_gap_spacings * first,
            config.corner_max_gap_m + config.corner_gap_spacings * last)


def _dist(p: list[float], q: list[float]) -> float:
    dx, dy = p[0] - q[0], p[1] - q[1]
    return math.sqrt(dx * dx + dy * dy)                        # np.linalg.norm(p - q)


def _nearest_ends(first: list[list[float]], second: list[list[float]]) -> tuple[float, int, int]:
    """Distance between the nearest endpoints of two segments, and which ends they are (the
    first pair of (0, 0), (0, 1), (1, 0), (1, 1) if tied)."""
    gaps = (_dist(first[0], second[0]), _dist(first[0], second[1]),
            _dist(first[1], second[0]), _dist(first[1], second[1]))
    k = 0
    for m in (1, 2, 3):
        if gaps[m] < gaps[k]:
            k = m
    return gaps[k], k >> 1, k & 1


def _reach_box(ends: list[list[float]], allowed: tuple[float, float]) -> tuple[float, ...]:
    """The endpoints' bounding box grown by the larger allowed gap (and a margin for
    round-off): the endpoints of lines whose boxes are apart are farther than their gaps."""
    (x0, y0), (x1, y1) = ends
    reach = 1.000001 * (allowed[0] if allowed[0] > allowed[1] else allowed[1])
    return ((x0 if x0 < x1 else x1) - reach, (x1 if x0 < x1 else x0) + reach,
            (y0 if y0 < y1 else y1) - reach, (y1 if y0 < y1 else y0) + reach)


def _leg_direction(ends: list[list[float]], end: int) -> tuple[float, float]:
    """Unit vector along the segment from endpoint ``end`` towards the other one."""
    (x0, y0), (x1, y1) = ends[end], ends[1 - end]
    dx, dy = x1 - x0, y1 - y0
    length = math.sqrt(dx * dx + dy * dy)
    return dx / length, dy / length


def intersect(first: LineFeature, second: LineFeature) -> tuple[FloatArray, FloatArray]:
    """Intersection point (2,) of two lines in R and its covariance (2, 2) (step 5).

    With ``v_k = A^-1 e_k`` the columns of J are ``-(t_k . p) v_k`` and ``v_k``, so the
    covariance is ``sum_k (q_k^T C_k q_k) v_k v_k^T``, ``q_k = (-(t_k . p), 1)``.
    """
    c1, s1 = math.cos(first.alpha_rad), math.sin(first.alpha_rad)
    c2, s2 = math.cos(second.alpha_rad), math.sin(second.alpha_rad)
    det = c1 * s2 - s1 * c2
    v1, v2 = (s2 / det, -c2 / det), (-s1 / det, c1 / det)               # the columns of A^-1
    px = first.rho_m * v1[0] + second.rho_m * v2[0]
    py = first.rho_m * v1[1] + second.rho_m * v2[1]
    xx = xy = yy = 0.0
    for (vx, vy), c, s, line in ((v1, c1, s1, first), (v2, c2, s2, second)):
        along = py * c - px * s                                          # t_k . p
        (var_a, cov_ar), (_, var_r) = line.cov.tolist()
        var = along * along * var_a - 2.0 * along * cov_ar + var_r       # q_k^T C_k q_k
        xx, xy, yy = xx + var * vx * vx, xy + var * vx * vy, yy + var * vy * vy
    return np.array([px, py]), np.array([[xx, xy], [xy, yy]])


def _corner(lines: tuple[LineFeature, ...] | list[LineFeature], ends: list[list[list[float]]],
            i: int, j: int, config: FeatureConfig) -> CornerFeature | None:
    """The corner between lines i and j, if they form one (step 5)."""
    first, second = lines[i], lines[j]
    gap, end_i, end_j = _nearest_ends(ends[i], ends[j])
    allowed_i = _allowed_gaps(first, config)[end_i]
    allowed_j = _allowed_gaps(second, config)[end_j]
    if gap > allowed_i + allowed_j:
        return None                                          # the segments do not nearly meet
    if abs(math.sin(first.alpha_rad - second.alpha_rad)) < 1e-6:
        return None                                          # (anti)parallel: no corner
    (xi, yi), (xj, yj) = _leg_direction(ends[i], end_i), _leg_direction(ends[j], end_j)
    angle = math.acos(max(-1.0, min(1.0, xi * xj + yi * yj)))
    if not (math.radians(config.corner_min_angle_deg) <= angle
            <= math.radians(config.corner_max_angle_deg)):
        return None
    point, cov = intersect(first, second)
    p = point.tolist()
    if _dist(p, ends[i][end_i]) > allowed_i or _dist(p, ends[j][end_j]) > allowed_j:
        return None
    return CornerFeature(_readonly(point), _readonly(cov), (i, j), angle)


def find_corners(lines: tuple[LineFeature, ...] | list[LineFeature],
                 config: FeatureConfig) -> tuple[CornerFeature, ...]:
    """Corners (step 5) between every pair of lines whose endpoints nearly meet."""
    ends = [line.endpoints_r.tolist() for line in lines]
    boxes = [_reach_box(e, _allowed_gaps(line, config)) for e, line in zip(ends, lines,
                                                                            strict=True)]
    corners = []
    for i, (x_lo, x_hi, y_lo, y_hi) in enumerate(boxes):
        for j in range(i + 1, len(lines)):
            x2_lo, x2_hi, y2_lo, y2_hi = boxes[j]
            if x2_lo > x_hi or x_lo > x2_hi or y2_lo > y_hi or y_lo > y2_hi:
                continue                                     # cheap test: far apart
            corner = _corner(lines, ends, i, j, config)
            if corner is not None:
                corners.append(corner)
    return tuple(corners)


def extract_features(scan: LaserScan, mount: LaserMount, config: FeatureConfig = FeatureConfig(),
                     points_r: FloatArray | None = None) -> ScanFeatures:
    """Lines and corners of one scan, in R; points_r is ``scan.points_r(mount)`` if the caller
    has it already."""
    lines = extract_lines(scan, mount, config, points_r)
    return ScanFeatures(scan.stamp_s, scan.scanner, lines, find_corners(lines, config))
