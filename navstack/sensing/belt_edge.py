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
(votes >= fraction x N), orientation gate ``|a - a_expected| <= tolerance`` (modulo pi), greedy
merging of near-duplicates (strongest first), and a sub-pixel refinement: a weighted principal
axis fit of the pixels within a band around the Hough line, weight = (grad I . n)^2, so the
fitted line runs through the centre of the intensity step.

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
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D, rotate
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
    """Angle in the image of a line with direction ``direction_w`` (e.g. a belt's travel)."""
    du, dv = camera.camera_vector_to_pixel(rotate(direction_w, -camera_pose_w.theta))
    return canonical_line(math.atan2(dv, du), 0.0, 0).angle_rad


def image_line_to_world(line: ImageLine, camera: CameraModel,
                        camera_pose_w: Pose2D) -> tuple[FloatArray, FloatArray]:
    """(point, unit direction) in W of an image line; the point is the one nearest the camera."""
    point_c = camera.pixel_to_camera(line.foot_px(camera))
    direction_c = camera.pixel_vector_to_camera(line.direction_px) / camera.m_per_px
    return camera_pose_w.transform(point_c), rotate(direction_c, camera_pose_w.theta)


@dataclass(frozen=True)
class EdgeDetectorConfig(StrictConfig):
    blur_sigma_px: float = param(1.0, ge=0.0, le=10.0, unit="px", doc="Gaussian pre-blur")
    canny_low: float = param(40.0, gt=0.0, doc="Canny hysteresis low threshold (L2 Sobel)")
    canny_high: float = param(100.0, gt=0.0, doc="Canny hysteresis high threshold")
    hough_rho_px: float = param(1.0, gt=0.0, le=5.0, unit="px")
    hough_theta_deg: float = param(1.0, gt=0.0, le=10.0, unit="deg")
    min_votes_fraction: float = param(0.4, gt=0.0, le=2.0,
                                      doc="Hough threshold as a fraction of the image side")
    merge_angle_deg: float = param(8.0, ge=0.0, le=90.0, unit="deg")
    merge_offset_px: float = param(4.0, ge=0.0, unit="px")
    refine_band_px: float = param(3.0, ge=0.0, unit="px",
                                  doc="half-width of the band of the sub-pixel fit; 0: no fit")
    refine_iterations: int = param(2, ge=0, le=10)
    max_lines: int = param(4, ge=1, doc="at most this many lines per image, strongest first")

    def validate(self) -> None:
        if self.canny_low > self.canny_high:
            raise ConfigError("canny_low: expected <= canny_high")


def _hough_candidates(edges: np.ndarray, config: EdgeDetectorConfig,
                      centre_px: float) -> list[ImageLine]:
    threshold = max(1, round(config.min_votes_fraction * edges.shape[0]))
    found = cv2.HoughLinesWithAccumulator(edges, config.hough_rho_px,
                                          math.radians(config.hough_theta_deg), threshold)
    if found is None:
        return []
    lines = []
    for rho, theta, votes in found.reshape(-1, 3):
        # Hough: u cos(theta) + v sin(theta) = rho; our normal (-sin a, cos a) = (cos, sin)
        offset = float(rho) - centre_px * (math.cos(theta) + math.sin(theta))
        lines.append(canonical_line(float(theta) - 0.5 * math.pi, offset, int(votes)))
    return sorted(lines, key=lambda line: -line.votes)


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


def _refine(line: ImageLine, grad: tuple[np.ndarray, np.ndarray], uv: FloatArray,
            centre_px: float, band_px: float) -> ImageLine:
    """Weighted principal-axis fit of the pixels near ``line`` (weight: gradient along n)."""
    n = line.normal_px
    distance = (uv - centre_px) @ n - line.offset_px
    near = np.abs(distance) <= band_px
    weight = (grad[0][near] * n[0] + grad[1][near] * n[1]) ** 2
    total = float(weight.sum())
    if total <= 0.0 or int(near.sum()) < 3:
        return line
    points = uv[near]
    mean = weight @ points / total
    centred = points - mean
    scatter = (centred * weight[:, None]).T @ centred
    eigenvalues, eigenvectors = np.linalg.eigh(scatter)
    du, dv = eigenvectors[:, int(np.argmax(eigenvalues))]
    angle = math.atan2(dv, du)
    normal = np.array([-math.sin(angle), math.cos(angle)])
    return canonical_line(angle, float((mean - centre_px) @ normal), line.votes)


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

    lines = _merge([ln for ln in _hough_candidates(edges, config, centre) if in_gate(ln)],
                   config)[:config.max_lines]
    if config.refine_band_px > 0.0 and config.refine_iterations > 0 and lines:
        grey = image.astype(np.float32)
        grad = (cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3).ravel(),
                cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3).ravel())
        v, u = np.mgrid[0:image.shape[0], 0:image.shape[1]]
        uv = np.stack([u.ravel(), v.ravel()], axis=-1).astype(float)
        for _ in range(config.refine_iterations):
            lines = [_refine(ln, grad, uv, centre, config.refine_band_px) for ln in lines]
        lines = _merge([ln for ln in lines if in_gate(ln)], config)
    return lines


@dataclass(frozen=True)
class BeltEdgeConfig(StrictConfig):
    map_sigma_m: float = param(0.05, gt=0.0, le=10.0, unit="m",
                               doc="initial (static map) uncertainty of each edge's offset")
    line_sigma_px: float = param(0.5, gt=0.0, unit="px",
                                 doc="noise of a detected line's offset in the image")
    gate_sigmas: float = param(3.0, gt=0.0, doc="innovation gate in standard deviations")
    min_gate_m: float = param(0.02, ge=0.0, unit="m", doc="the gate is never narrower")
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
    """Estimate of one belt's edge lines alpha_b and beta_b as offsets along the map's y_B."""

    EDGES: tuple[EdgeName, EdgeName] = ("alpha", "beta")

    def __init__(self, belt_map: Belt, config: BeltEdgeConfig = BeltEdgeConfig()) -> None:
        self.belt_map = belt_map
        self.config = config
        self.offset_y_m = np.array([0.0, belt_map.width_m])
        self.variance_m2 = np.full(2, config.map_sigma_m ** 2)
        self.update_count = np.zeros(2, dtype=int)
        self._normal_w = rotate([0.0, 1.0], belt_map.frame_w.theta)
        self._estimated: tuple[list[float], Belt] | None = None   # (offsets, belt) last built

    @property
    def sigma_m(self) -> FloatArray:
        return np.sqrt(self.variance_m2)

    @property
    def normal_w(self) -> FloatArray:
        """Unit vector of the map's y_B axis in W (from alpha towards beta)."""
        return self._normal_w.copy()

    def estimated_belt(self) -> Belt:
        """The belt as currently estimated: frame B on the estimated alpha, estimated width."""
        offsets = self.offset_y_m.tolist()
        if self._estimated is not None and self._estimated[0] == offsets:   # asked every cycle
            return self._estimated[1]
        b = self.belt_map
        frame = b.frame_w.compose(Pose2D(0.0, offsets[0], 0.0))
        width = max(offsets[1] - offsets[0], 1e-6)
        belt = Belt(frame, width, b.speed, b.start_m, b.end_m, b.name)
        self._estimated = (offsets, belt)
        return belt

    def expected_angle_img(self, camera: CameraModel, camera_pose_w: Pose2D) -> float:
        return expected_image_angle(self.belt_map.direction_w, camera_pose_w, camera)

    def measure(self, line: ImageLine, camera: CameraModel, camera_pose_w: Pose2D,
                camera_pose_cov: ArrayLike | None = None) -> tuple[float, float, float]:
        """(z = y_B of the line at the camera in m, its variance R in m^2, angle error in rad)."""
        point_w, direction_w = image_line_to_world(line, camera, camera_pose_w)
        n = self.normal_w
        z = float(n @ (point_w - self.belt_map.frame_w.position))
        angle_error = math.asin(float(np.clip(direction_w @ n, -1.0, 1.0)))
        variance = (self.config.line_sigma_px * camera.m_per_px) ** 2
        if camera_pose_cov is not None:
            q = point_w - camera_pose_w.position
            jacobian = np.array([n[0], n[1], n @ np.array([-q[1], q[0]])])
            variance += float(jacobian @ np.asarray(camera_pose_cov, dtype=float) @ jacobian)
        return z, variance, angle_error

    def update_from_image(self, line: ImageLine, camera: CameraModel, camera_pose_w: Pose2D,
                          camera_pose_cov: ArrayLike | None = None) -> EdgeUpdate | None:
        """Fuse one detected line; None if it fails the orientation gate or both edge gates.

        ``camera_pose_cov``: 3x3 covariance of the camera pose (x, y, theta) in W.
        """
        z, r, angle_error = self.measure(line, camera, camera_pose_w, camera_pose_cov)
        if abs(angle_error) > math.radians(self.config.angle_tolerance_deg):
            return None
        innovation = z - self.offset_y_m
        gate = np.maximum(self.config.gate_sigmas * np.sqrt(self.variance_m2 + r),
                          self.config.min_gate_m)
        passing = np.abs(innovation) <= gate
        if not passing.any():
            return None
        i = int(np.argmin(np.where(passing, np.abs(innovation), np.inf)))
        gain = self.variance_m2[i] / (self.variance_m2[i] + r)
        self.offset_y_m[i] += gain * innovation[i]
        self.variance_m2[i] *= 1.0 - gain
        self.update_count[i] += 1
        return EdgeUpdate(self.EDGES[i], z, float(innovation[i]), math.sqrt(r),
                          float(math.sqrt(self.variance_m2[i])))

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
        half_diagonal = camera.field_of_view_m / math.sqrt(2.0)
        r_max = ((self.config.line_sigma_px * camera.m_per_px) ** 2
                 + (1.0 + half_diagonal ** 2) * largest_pose_variance)
        origin = self.belt_map.frame_w
        offset_w = np.array((camera_pose_w.x - origin.x, camera_pose_w.y - origin.y))
        y_camera = float(self._normal_w.dot(offset_w))    # numpy's dot: it rounds with FMA
        for offset, variance in zip(self.offset_y_m.tolist(), self.variance_m2.tolist(),
                                    strict=True):         # two edges: plain floats
            gate = max(self.config.gate_sigmas * math.sqrt(variance + r_max),
                       self.config.min_gate_m)
            if abs(y_camera - offset) <= half_diagonal + 2.0 * gate:
                return True
        return False

    def observe(self, pixels: np.ndarray, camera: CameraModel, camera_pose_w: Pose2D,
                camera_pose_cov: ArrayLike | None = None,
                detector: EdgeDetectorConfig = EdgeDetectorConfig()) -> list[EdgeUpdate]:
        """Detect the edge lines in one image (orientation gate from the pose) and fuse each."""
        lines = detect_edge_lines(pixels, self.expected_angle_img(camera, camera_pose_w),
                                  math.radians(self.config.angle_tolerance_deg), detector)
        updates = (self.update_from_image(ln, camera, camera_pose_w, camera_pose_cov)
                   for ln in lines)
        return [u for u in updates if u is not None]
