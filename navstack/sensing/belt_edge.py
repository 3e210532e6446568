"""Belt edges in downward camera images, and the belt-boundary estimator they update.

Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines", IEEE RAM 2018, section
"Sensing the Assembly Line": the four downward optic-flow cameras also deliver grey images;
belt edges are found in them with Canny edge detection and a Hough transform, lines whose
orientation differs from the belt's expected orientation (known from the pose estimate) are
rejected, and every accepted line updates the robot's estimate of the belt boundary
(alpha_b, beta_b).

The camera model (pixel <-> camera frame) is :mod:`navstack.sensing.camera`.

An image line is ``ImageLine(angle_rad, offset_px, votes)``: direction d = (cos a, sin a) in
(u, v) with a in [-pi/2, pi/2), normal n = (-sin a, cos a), and the line is
``{p : n . (p - c) = offset_px}``.

Detection (:func:`detect_edge_lines`): Gaussian pre-blur, Canny, standard Hough transform
(OpenCV's, votes > fraction x N; the votes are counted only in the angle bins the gate can
pass), orientation gate ``|a - a_expected| <= tolerance`` (modulo pi), greedy merging of
near-duplicates (strongest first), and a sub-pixel refinement: a weighted principal axis fit
of the pixels within a band around the Hough line, weight = (grad I . n)^2, so the fitted line
runs through the centre of the intensity step.

Estimator (:class:`BeltEdgeEstimator`): in the map's belt frame B the edges are the lines
``y_B = y_alpha`` and ``y_B = y_beta`` (map: 0 and width), each with a variance P (initially
sigma_map^2); the orientation is the map's. A detected line gives the measurement z = y_B of
the line's point nearest the camera, z = n_B . (p_cam + q_W) - n_B . o_B, where q_W is that
point relative to the camera. Its variance is::

    R = (sigma_px s)^2 + J Sigma_cam J^T,     J = dz/d(x, y, theta)_cam = [n_B^T, n_B . perp(q_W)]

The line is assigned to the nearer predicted edge if the innovation passes the gate
``|z - y| <= k sqrt(P + R)``, then a scalar Kalman update:
``K = P / (P + R); y += K (z - y); P = (1 - K) P``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D, rotate, rotate_xy
from navstack.sensing.camera import CameraModel
from navstack.surface import Belt

EdgeName = Literal["alpha", "beta"]


@dataclass(frozen=True)
class ImageLine:
    """A line in an image: direction angle a in [-pi/2, pi/2) of (cos a, sin a) in (u, v),
    signed offset in px of the line from the image centre along n = (-sin a, cos a), and the
    Hough votes that supported it."""

    angle_rad: float
    offset_px: float
    votes: int

    @property
    def direction_px(self) -> FloatArray:
        return np.array([math.cos(self.angle_rad), math.sin(self.angle_rad)])

    @property
    def normal_px(self) -> FloatArray:
        return np.array([-math.sin(self.angle_rad), math.cos(self.angle_rad)])

    def foot_px(self, camera: CameraModel) -> FloatArray:
        """The point (u, v) of the line nearest the image centre."""
        return camera.centre_px + self.offset_px * self.normal_px


def canonical_line(angle_rad: float, offset_px: float, votes: int) -> ImageLine:
    """The same undirected line with its angle in [-pi/2, pi/2) (the offset flips with it)."""
    turns = math.floor((angle_rad + 0.5 * math.pi) / math.pi)
    sign = -1.0 if turns % 2 else 1.0
    return ImageLine(angle_rad - turns * math.pi, sign * offset_px, votes)


def line_angle_difference(a_rad: float, b_rad: float) -> float:
    """Difference of two undirected line angles, wrapped to [-pi/2, pi/2)."""
    return (a_rad - b_rad + 0.5 * math.pi) % math.pi - 0.5 * math.pi


def expected_image_angle(direction_w: ArrayLike, camera_pose_w: Pose2D,
                         camera: CameraModel) -> float:
    """Angle in the image of a line with direction ``direction_w`` (e.g. a belt's travel):
    the direction rotated into C, then (du, dv) = (-y_C, -x_C) / s (plain floats)."""
    dx_w, dy_w = np.asarray(direction_w, dtype=float).tolist()
    x_c, y_c = rotate_xy(dx_w, dy_w, -camera_pose_w.theta)
    m_per_px = camera.m_per_px
    return canonical_line(math.atan2(-x_c / m_per_px, -y_c / m_per_px), 0.0, 0).angle_rad


def _line_in_world(line: ImageLine, camera: CameraModel,
                   camera_pose_w: Pose2D) -> tuple[float, float, float, float]:
    """(x, y, dx, dy) in W of an image line: the point nearest the camera and the unit
    direction, in plain floats (see :func:`image_line_to_world`)."""
    sin_a, cos_a = math.sin(line.angle_rad), math.cos(line.angle_rad)
    c, s = camera.centre_px, camera.m_per_px
    u, v = c + line.offset_px * -sin_a, c + line.offset_px * cos_a     # the foot, px
    x_c, y_c = (c - v) * s, (c - u) * s                                 # pixel -> C
    dx_c, dy_c = (-sin_a * s) / s, (-cos_a * s) / s                     # (du, dv) -> C
    cos_t, sin_t = math.cos(camera_pose_w.theta), math.sin(camera_pose_w.theta)
    return (cos_t * x_c - sin_t * y_c + camera_pose_w.x, sin_t * x_c + cos_t * y_c
            + camera_pose_w.y, cos_t * dx_c - sin_t * dy_c, sin_t * dx_c + cos_t * dy_c)


def image_line_to_world(line: ImageLine, camera: CameraModel,
                        camera_pose_w: Pose2D) -> tuple[FloatArray, FloatArray]:
    """(point, unit direction) in W of an image line; the point is the one nearest the camera."""
    x, y, dx, dy = _line_in_world(line, camera, camera_pose_w)
    return np.array([x, y]), np.array([dx, dy])


@dataclass(frozen=True)
class EdgeDetectorConfig(StrictConfig):
    blur_sigma_px: float = param(1.0, ge=0.0, le=10.0, unit="px", doc="Gaussian pre-blur")
    # the largest L2 Sobel gradient of an 8-bit image is 4 * 255 * sqrt(2) ~ 1443
    canny_low: float = param(40.0, gt=0.0, le=1500.0,
                             doc="Canny hysteresis low threshold (L2 Sobel)")
    canny_high: float = param(100.0, gt=0.0, le=1500.0, doc="Canny hysteresis high threshold")
    hough_rho_px: float = param(1.0, gt=0.0, le=5.0, unit="px")
    hough_theta_deg: float = param(1.0, gt=0.0, le=10.0, unit="deg")
    min_votes_fraction: float = param(0.4, gt=0.0, le=2.0,
                                      doc="Hough threshold as a fraction of the image side")
    merge_angle_deg: float = param(8.0, ge=0.0, le=90.0, unit="deg")
    merge_offset_px: float = param(4.0, ge=0.0, le=100.0, unit="px")  # > the 64 px image
    refine_band_px: float = param(3.0, ge=0.0, le=100.0, unit="px",  # > the 64 px image
                                  doc="half-width of the band of the sub-pixel fit; 0: no fit")
    refine_iterations: int = param(2, ge=0, le=10)
    max_lines: int = param(4, ge=1, le=100,  # a 0.2 m view holds a few belt edges, not 100
                           doc="at most this many lines per image, strongest first")

    def validate(self) -> None:
        if self.canny_low > self.canny_high:
            raise ConfigError("canny_low: expected <= canny_high")


@njit(cache=True)
def _hough_tables(n_angles: int, theta_rad: float,
                  rho_px: float) -> tuple[np.ndarray, np.ndarray]:
    """sin theta_n / rho and cos theta_n / rho in float32, theta_n accumulated in float32 by
    steps of theta (as OpenCV's ``HoughLines`` does)."""
    irho = np.float32(1.0) / np.float32(rho_px)
    tab_sin, tab_cos = np.empty(n_angles, np.float32), np.empty(n_angles, np.float32)
    angle, step = np.float32(0.0), np.float32(theta_rad)
    for n in range(n_angles):
        tab_sin[n] = np.float32(math.sin(np.float64(angle)) * np.float64(irho))
        tab_cos[n] = np.float32(math.cos(np.float64(angle)) * np.float64(irho))
        angle = np.float32(angle + step)
    return tab_sin, tab_cos


@njit(cache=True)
def _hough_votes(edges: np.ndarray, bins: np.ndarray, tab_sin: np.ndarray, tab_cos: np.ndarray,
                 n_rho: int) -> np.ndarray:
    """Votes (row k: angle bin bins[k], column r + 1), plus a row of zeros at the end: every
    edge pixel (u, v) votes for r = round(u cos theta_n / rho + v sin theta_n / rho)."""
    votes = np.zeros((len(bins) + 1, n_rho + 2), np.int32)
    half = (n_rho - 1) // 2
    for v in range(edges.shape[0]):
        for u in range(edges.shape[1]):
            if edges[v, u] != 0:
                fu, fv = np.float32(u), np.float32(v)
                for k in range(len(bins)):
                    n = bins[k]
                    r = int(np.rint(np.float32(np.float32(fu * tab_cos[n])
                                               + np.float32(fv * tab_sin[n]))))
                    votes[k, r + half + 1] += 1
    return votes


@njit(cache=True)
def _hough_lines(edges: np.ndarray, rho_px: float, theta_rad: float, threshold: int,
                 wanted: np.ndarray) -> np.ndarray:
    """OpenCV's standard Hough transform (``cv2.HoughLinesWithAccumulator``: the same float32
    arithmetic, the same lines), reporting only the angle bins ``wanted[n]`` (theta_n =
    n theta): rows (rho, theta, votes), by votes (most first) then bin.

    Votes are counted in the bins wanted and their neighbours; a line is a local maximum of
    the votes over its four neighbours in (theta, r) (zero beyond the range) with more than
    ``threshold`` votes, at rho = (r - (N_rho - 1) / 2) rho.
    """
    n_angles = wanted.shape[0]
    n_rho = int(np.rint(np.float32(2 * (edges.shape[0] + edges.shape[1]) + 1)
                        / np.float32(rho_px)))
    row_of = np.full(n_angles + 2, -1, np.int64)       # bin n (padded: n + 1) -> votes row
    bins = np.empty(n_angles, np.int64)
    count = 0
    for n in range(n_angles):
        if wanted[n] or (n > 0 and wanted[n - 1]) or (n + 1 < n_angles and wanted[n + 1]):
            bins[count], row_of[n + 1] = n, count
            count += 1
    tab_sin, tab_cos = _hough_tables(n_angles, theta_rad, rho_px)
    votes = _hough_votes(edges, bins[:count], tab_sin, tab_cos, n_rho)
    found = np.empty((count * n_rho, 3), np.int64)      # (sort key, bin, r)
    m = 0
    for k in range(count):
        n = bins[k]
        if not wanted[n]:
            continue
        below, above = row_of[n], row_of[n + 2]         # -1: the row of zeros
        for r in range(1, n_rho + 1):
            a = votes[k, r]
            if (a > threshold and a > votes[k, r - 1] and a >= votes[k, r + 1]
                    and a > votes[below, r] and a >= votes[above, r]):
                found[m, 0] = -np.int64(a) * (1 << 32) + (n + 1) * (n_rho + 2) + r
                found[m, 1], found[m, 2] = n, r - 1
                m += 1
    order = np.argsort(found[:m, 0])
    lines = np.empty((m, 3), np.float32)
    half = np.float32(n_rho - 1) * np.float32(0.5)
    for q in range(m):
        n, r = found[order[q], 1], found[order[q], 2]
        lines[q, 0] = (np.float32(r) - half) * np.float32(rho_px)
        lines[q, 1] = np.float32(n) * np.float32(theta_rad)
        lines[q, 2] = votes[row_of[n + 1], r + 1]
    return lines


def _hough_bins(config: EdgeDetectorConfig, expected_angle_img_rad: float,
                tolerance_rad: float) -> np.ndarray:
    """Which Hough angle bins can hold a line within the orientation gate (one bin to spare:
    the gate itself is applied to the lines found)."""
    theta = float(np.float32(math.radians(config.hough_theta_deg)))
    n_angles = math.floor(math.pi / theta) + 1          # OpenCV's count over [0, pi)
    if n_angles > 1 and abs(math.pi - (n_angles - 1) * theta) < 0.5 * theta:
        n_angles -= 1
    bins = np.arange(n_angles) * theta - 0.5 * math.pi  # the line angle of each bin
    off = (bins - expected_angle_img_rad + 0.5 * math.pi) % math.pi - 0.5 * math.pi
    return np.abs(off) <= tolerance_rad + theta


def _hough_candidates(edges: np.ndarray, config: EdgeDetectorConfig, centre_px: float,
                      wanted: np.ndarray) -> list[ImageLine]:
    threshold = max(1, round(config.min_votes_fraction * edges.shape[0]))
    found = _hough_lines(edges, config.hough_rho_px, math.radians(config.hough_theta_deg),
                         threshold, wanted)
    lines = []
    for rho, theta, votes in found.tolist():
        # Hough: u cos(theta) + v sin(theta) = rho; our normal (-sin a, cos a) = (cos, sin)
        offset = rho - centre_px * (math.cos(theta) + math.sin(theta))
        lines.append(canonical_line(theta - 0.5 * math.pi, offset, int(votes)))
    return lines


def _same_line(a: ImageLine, b: ImageLine, config: EdgeDetectorConfig) -> bool:
    d_angle = line_angle_difference(a.angle_rad, b.angle_rad)
    flipped = abs(a.angle_rad - b.angle_rad) > 0.5 * math.pi
    b_offset = -b.offset_px if flipped else b.offset_px
    return (abs(d_angle) <= math.radians(config.merge_angle_deg)
            and abs(a.offset_px - b_offset) <= config.merge_offset_px)


def _merge(lines: list[ImageLine], config: EdgeDetectorConfig) -> list[ImageLine]:
    kept: list[ImageLine] = []
    for line in lines:
        if not any(_same_line(k, line, config) for k in kept):
            kept.append(line)
    return kept


@njit(cache=True)
def _principal_axis_fit(grad_u: np.ndarray, grad_v: np.ndarray, size_px: int, centre_px: float,
                        normal_u: float, normal_v: float, offset_px: float,
                        band_px: float) -> tuple[bool, float, float, float]:
    """(ok, weighted mean u, v, angle of the principal axis) of the pixels (u, v) within
    ``band_px`` of the line ``n . (p - c) = offset``, weight w = (grad I . n)^2 (``grad_*``:
    row-major, size^2); not ok if the weights sum to 0 or fewer than 3 pixels are near.

    From the weighted moments in one pass: the mean m = sum w p / sum w and the scatter
    S = sum w (p - m)(p - m)^T = sum w p p^T - (sum w) m m^T, whose principal axis (the
    eigenvector of its larger eigenvalue) has the angle 0.5 atan2(2 S_uv, S_uu - S_vv).
    """
    total = sum_u = sum_v = sum_uu = sum_uv = sum_vv = 0.0
    near = 0
    for v in range(size_px):
        for u in range(size_px):
            if abs((u - centre_px) * normal_u + (v - centre_px) * normal_v
                   - offset_px) <= band_px:
                k = v * size_px + u
                weight = (grad_u[k] * normal_u + grad_v[k] * normal_v) ** 2
                total += weight
                sum_u += weight * u
                sum_v += weight * v
                sum_uu += weight * u * u
                sum_uv += weight * u * v
                sum_vv += weight * v * v
                near += 1
    if total <= 0.0 or near < 3:
        return False, 0.0, 0.0, 0.0
    mean_u, mean_v = sum_u / total, sum_v / total
    s_uu, s_uv, s_vv = sum_uu - sum_u * mean_u, sum_uv - sum_u * mean_v, sum_vv - sum_v * mean_v
    return True, mean_u, mean_v, 0.5 * math.atan2(2.0 * s_uv, s_uu - s_vv)


def _refine(line: ImageLine, grad: tuple[np.ndarray, np.ndarray], size_px: int,
            centre_px: float, band_px: float) -> ImageLine:
    """Weighted principal-axis fit of the pixels near ``line`` (weight: gradient along n)."""
    normal_u, normal_v = -math.sin(line.angle_rad), math.cos(line.angle_rad)
    ok, mean_u, mean_v, angle = _principal_axis_fit(grad[0], grad[1], size_px, centre_px,
                                                    normal_u, normal_v, line.offset_px,
                                                    band_px)
    if not ok:
        return line
    offset = (mean_u - centre_px) * -math.sin(angle) + (mean_v - centre_px) * math.cos(angle)
    return canonical_line(angle, offset, line.votes)


def detect_edge_lines(pixels: np.ndarray, expected_angle_img_rad: float, tolerance_rad: float,
                      config: EdgeDetectorConfig = EdgeDetectorConfig()) -> list[ImageLine]:
    """Straight intensity edges in a grey image whose orientation is within ``tolerance_rad``
    of ``expected_angle_img_rad`` (undirected, modulo pi), strongest first, sub-pixel."""
    image = np.asarray(pixels)
    if image.ndim != 2 or image.shape[0] != image.shape[1]:
        raise ValueError(f"expected a square grey image, got shape {image.shape}")
    image = image.astype(np.uint8, copy=False)
    if config.blur_sigma_px > 0.0:
        image = cv2.GaussianBlur(image, (0, 0), config.blur_sigma_px)
    edges = cv2.Canny(image, config.canny_low, config.canny_high, L2gradient=True)
    centre = 0.5 * (image.shape[0] - 1)

    def in_gate(line: ImageLine) -> bool:
        return abs(line_angle_difference(line.angle_rad, expected_angle_img_rad)) <= tolerance_rad

    wanted = _hough_bins(config, expected_angle_img_rad, tolerance_rad)
    lines = _merge([ln for ln in _hough_candidates(edges, config, centre, wanted)
                    if in_gate(ln)], config)[:config.max_lines]
    if config.refine_band_px > 0.0 and config.refine_iterations > 0 and lines:
        grey = image.astype(np.float32)
        grad = (cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3).ravel(),
                cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3).ravel())
        for _ in range(config.refine_iterations):
            lines = [_refine(ln, grad, image.shape[0], centre, config.refine_band_px)
                     for ln in lines]
        lines = _merge([ln for ln in lines if in_gate(ln)], config)
    return lines


@dataclass(frozen=True)
class BeltEdgeConfig(StrictConfig):
    map_sigma_m: float = param(0.05, gt=0.0, le=10.0, unit="m",
                               doc="initial (static map) uncertainty of each edge's offset")
    line_sigma_px: float = param(0.5, gt=0.0, le=10.0, unit="px",  # 10 px ~ 3 cm on the floor
                                 doc="noise of a detected line's offset in the image")
    gate_sigmas: float = param(3.0, gt=0.0, le=20.0,  # a 20-sigma gate accepts anything
                               doc="innovation gate in standard deviations")
    min_gate_m: float = param(0.02, ge=0.0, le=1.0, unit="m",  # 5 camera views (0.2 m) wide
                              doc="the gate is never narrower")
    angle_tolerance_deg: float = param(10.0, gt=0.0, le=90.0, unit="deg",
                                       doc="orientation gate around the expected belt angle")


@dataclass(frozen=True)
class EdgeUpdate:
    """One accepted measurement: which edge, the measured offset y_B (m), innovation, sigmas."""

    edge: EdgeName
    measured_y_m: float
    innovation_m: float
    measurement_sigma_m: float
    posterior_sigma_m: float


class BeltEdgeEstimator:
    """Estimate of one belt's edge lines alpha_b and beta_b as offsets along the map's y_B.

    ``offset_y_m`` and ``variance_m2`` change only in :meth:`update_from_image`, which counts
    each change in ``revision`` (what is derived from them is kept until it moves on).
    """

    EDGES: tuple[EdgeName, EdgeName] = ("alpha", "beta")

    def __init__(self, belt_map: Belt, config: BeltEdgeConfig = BeltEdgeConfig()) -> None:
        self.belt_map = belt_map
        self.config = config
        self.offset_y_m = np.array([0.0, belt_map.width_m])
        self.variance_m2 = np.full(2, config.map_sigma_m ** 2)
        self.update_count = np.zeros(2, dtype=int)
        self._normal_w = rotate([0.0, 1.0], belt_map.frame_w.theta)
        self._normal_xy: tuple[float, float] = tuple(self._normal_w.tolist())
        self._direction_w = tuple(belt_map.direction_w.tolist())
        self.revision = 0           # accepted updates so far
        self._estimated: tuple[int, Belt] | None = None   # (revision, belt) last built
        self._reach_cache: tuple[tuple, tuple[tuple[float, float], ...]] | None = None

    @property
    def sigma_m(self) -> FloatArray:
        return np.sqrt(self.variance_m2)

    @property
    def normal_w(self) -> FloatArray:
        """Unit vector of the map's y_B axis in W (from alpha towards beta)."""
        return self._normal_w.copy()

    def estimated_belt(self) -> Belt:
        """The belt as currently estimated: frame B on the estimated alpha, estimated width."""
        if self._estimated is not None and self._estimated[0] == self.revision:   # every cycle
            return self._estimated[1]
        offsets = self.offset_y_m.tolist()
        b = self.belt_map
        frame = b.frame_w.compose(Pose2D(0.0, offsets[0], 0.0))
        width = max(offsets[1] - offsets[0], 1e-6)
        belt = Belt(frame, width, b.speed, b.start_m, b.end_m, b.name)
        self._estimated = (self.revision, belt)
        return belt

    def expected_angle_img(self, camera: CameraModel, camera_pose_w: Pose2D) -> float:
        return expected_image_angle(self._direction_w, camera_pose_w, camera)

    def measure(self, line: ImageLine, camera: CameraModel, camera_pose_w: Pose2D,
                camera_pose_cov: ArrayLike | None = None) -> tuple[float, float, float]:
        """(z = y_B of the line at the camera in m, its variance R in m^2, angle error in rad)."""
        x, y, dx, dy = _line_in_world(line, camera, camera_pose_w)
        n_x, n_y = self._normal_xy
        origin = self.belt_map.frame_w
        z = n_x * (x - origin.x) + n_y * (y - origin.y)
        angle_error = math.asin(min(max(dx * n_x + dy * n_y, -1.0), 1.0))
        variance = (self.config.line_sigma_px * camera.m_per_px) ** 2
        if camera_pose_cov is not None:
            q_x, q_y = x - camera_pose_w.x, y - camera_pose_w.y
            jacobian = (n_x, n_y, n_x * -q_y + n_y * q_x)
            cov = np.asarray(camera_pose_cov, dtype=float).tolist()
            variance += sum(jacobian[i] * cov[i][j] * jacobian[j]
                            for i in range(3) for j in range(3))
        return z, variance, angle_error

    def update_from_image(self, line: ImageLine, camera: CameraModel, camera_pose_w: Pose2D,
                          camera_pose_cov: ArrayLike | None = None) -> EdgeUpdate | None:
        """Fuse one detected line; None if it fails the orientation gate or both edge gates.

        ``camera_pose_cov``: 3x3 covariance of the camera pose (x, y, theta) in W.
        """
        z, r, angle_error = self.measure(line, camera, camera_pose_w, camera_pose_cov)
        if abs(angle_error) > math.radians(self.config.angle_tolerance_deg):
            return None
        c = self.config
        nearest, innovation = -1, math.inf       # the edge of smallest |innovation| in its gate
        for k, (offset, variance) in enumerate(zip(self.offset_y_m.tolist(),
                                                   self.variance_m2.tolist(), strict=True)):
            gate = max(c.gate_sigmas * math.sqrt(variance + r), c.min_gate_m)
            if abs(z - offset) <= gate and abs(z - offset) < abs(innovation):
                nearest, innovation = k, z - offset
        if nearest < 0:
            return None
        i = nearest
        gain = float(self.variance_m2[i]) / (float(self.variance_m2[i]) + r)
        self.offset_y_m[i] += gain * innovation
        self.variance_m2[i] *= 1.0 - gain
        self.update_count[i] += 1
        self.revision += 1
        return EdgeUpdate(self.EDGES[i], z, innovation, math.sqrt(r),
                          math.sqrt(float(self.variance_m2[i])))

    def could_update(self, camera: CameraModel, camera_pose_w: Pose2D,
                     largest_pose_variance: float = 0.0) -> bool:
        """Whether an image taken at ``camera_pose_w`` could pass an edge gate at all.

        A line seen in the image passes within the half-diagonal r of the image centre, so
        its measurement z lies within r of the camera's own y_B; z must then be within the
        gate of an edge, with R at its largest for such a line (|J|^2 <= 1 + r^2). Another
        camera's update in the same frame moves an offset by at most its own gate, so two
        gates are allowed: a frame for which this is False cannot change the estimate.
        ``largest_pose_variance``: the largest eigenvalue of the camera pose covariance.
        """
        return self.could_update_xy(camera, camera_pose_w.x, camera_pose_w.y,
                                    largest_pose_variance)

    def could_update_xy(self, camera: CameraModel, x_w: float, y_w: float,
                        largest_pose_variance: float = 0.0) -> bool:
        """:meth:`could_update` of a camera at (x_w, y_w) in W (its heading does not matter)."""
        origin = self.belt_map.frame_w
        n_x, n_y = self._normal_xy                        # y_B of the camera: n_B . (p - o_B)
        y_camera = n_x * (x_w - origin.x) + n_y * (y_w - origin.y)
        return any(abs(y_camera - offset) <= reach
                   for offset, reach in self._reaches(camera, largest_pose_variance))

    def _reaches(self, camera: CameraModel,
                 largest_pose_variance: float) -> tuple[tuple[float, float], ...]:
        """Per edge (offset, r + 2 gate) of :meth:`could_update`, rebuilt when they change."""
        key = (self.revision, camera, largest_pose_variance)
        if self._reach_cache is not None and self._reach_cache[0] == key:
            return self._reach_cache[1]
        half_diagonal = camera.field_of_view_m / math.sqrt(2.0)
        r_max = ((self.config.line_sigma_px * camera.m_per_px) ** 2
                 + (1.0 + half_diagonal ** 2) * largest_pose_variance)
        reaches = tuple((offset, half_diagonal + 2.0 * max(
            self.config.gate_sigmas * math.sqrt(variance + r_max), self.config.min_gate_m))
            for offset, variance in zip(self.offset_y_m.tolist(), self.variance_m2.tolist(),
                                        strict=True))
        self._reach_cache = (key, reaches)
        return reaches

    def observe(self, pixels: np.ndarray, camera: CameraModel, camera_pose_w: Pose2D,
                camera_pose_cov: ArrayLike | None = None,
                detector: EdgeDetectorConfig = EdgeDetectorConfig()) -> list[EdgeUpdate]:
        """Detect the edge lines in one image (orientation gate from the pose) and fuse each."""
        lines = detect_edge_lines(pixels, self.expected_angle_img(camera, camera_pose_w),
                                  math.radians(self.config.angle_tolerance_deg), detector)
        updates = (self.update_from_image(ln, camera, camera_pose_w, camera_pose_cov)
                   for ln in lines)
        return [u for u in updates if u is not None]
