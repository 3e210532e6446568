"""Surface velocity under a downward camera by optic flow (phase correlation).

Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines", IEEE RAM 2018, and its
preliminary paper: the downward optic-flow sensors measure the surface velocity as the image
motion between frames minus the robot's own motion; a camera whose floor moves is above a belt.

Image shift: ``cv2.phaseCorrelate`` with a Hann window on the mean-free images finds the
correlation peak (its 5 x 5 centroid is sub-pixel but biased by up to ~0.3 px on these
textures); a few Gauss-Newton (Lucas-Kanade) steps on the overlap of the two frames then
refine the translation to a few hundredths of a pixel. Sign convention: ``(dx_px, dy_px)`` is
the motion of the image content from ``prev`` to ``following`` -- a floor feature at pixel (u, v) in
``prev`` is at (u + dx, v + dy) in ``following`` (u = column, v = row). ``response`` (0-1) is the
share of the correlation energy in the peak: near 1 for a clean single shift, low for
texture-less images, mixed motions (part floor, part belt) or shifts beyond the window.

Velocity: with s the size of a pixel on the floor (m/px) and the pixel-to-camera map of
:class:`~navstack.sensing.belt_edge.CameraModel` (``d_C = s (-dv, -du)``), the floor moved
relative to the camera by d_C in frame C during dt, so in W::

    v_floor_w = v_cam_w + R(theta_cam) d_C / dt

where v_cam_w is the velocity of the camera origin in W (the robot's velocity plus
omega x lever arm) and theta_cam the camera heading (take the middle of the interval if the
robot turns). The camera's own rotation about its centre moves the image centre by nothing,
so it does not bias the estimate (it only lowers the response).

Decision: a camera is above a moving surface if |v_floor_w| exceeds a threshold and the
response is high enough to trust the shift; otherwise the decision is "unknown".
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, Pose2D, rotate
from navstack.sensing.camera import CameraModel


@dataclass(frozen=True)
class ImageShift:
    """Image content motion from one frame to the next, px (u = column, v = row), and the
    phase-correlation response (0-1)."""

    dx_px: float
    dy_px: float
    response: float


@dataclass(frozen=True)
class OpticFlowConfig(StrictConfig):
    enabled: bool = param(True, doc="measure the surface motion under each camera (a second, "
                          "local measure: Algorithm 1 uses the encoder's speed, not the flow)")
    window: bool = param(True, doc="Hann window before the DFT")
    moving_threshold_m_s: float = param(0.03, ge=0.0, le=0.2, unit="m/s",  # belt < 0.2 m/s
                                        doc="surface speed above which the floor moves")
    min_response: float = param(0.3, ge=0.0, le=1.0,
                                doc="below this the shift is not trusted")
    refine_iterations: int = param(5, ge=0, le=50, doc="Lucas-Kanade steps after the peak")


@functools.lru_cache(maxsize=8)
def _hann(shape: tuple[int, int]) -> np.ndarray:
    return cv2.createHanningWindow((shape[1], shape[0]), cv2.CV_64F)


def _shifted(image: np.ndarray, shift_px: FloatArray) -> np.ndarray:
    """``out(u, v) = image(u + dx, v + dy)``: content moved back by the shift (bicubic)."""
    h, w = image.shape
    matrix = np.array([[1.0, 0.0, shift_px[0]], [0.0, 1.0, shift_px[1]]])
    return cv2.warpAffine(image, matrix, (w, h), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REFLECT)


def _sobel(image: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """Image derivative in grey levels per px (3 x 3 Sobel / 8)."""
    return cv2.Sobel(image, cv2.CV_32F, dx, dy, ksize=3) * np.float32(0.125)


def _standardised(values: np.ndarray) -> tuple[np.ndarray, float]:
    """(values - mean) / scale and the scale, max(std, 1e-9)."""
    scale = max(float(values.std()), 1e-9)
    return (values - values.mean()) / scale, scale


def _overlap(size: int, shift: float) -> slice:
    """Pixels u (2 px inside the border) whose u + shift is inside too (1 px margin)."""
    return slice(max(2, math.ceil(1.0 - shift)), min(size - 3, math.floor(size - 2 - shift)) + 1)


def refine_shift_px(prev: np.ndarray, following: np.ndarray, shift_px: ArrayLike,
                    iterations: int = 5, tolerance_px: float = 0.01) -> FloatArray:
    """Gauss-Newton (Lucas-Kanade) refinement of a translation on the overlap of the frames.

    Each step moves ``following`` back by the current shift, standardises both overlaps (so a change
    of gain or offset between frames does not bias it) and solves
    ``(sum g g^T) delta = sum g (prev - next_back)`` with g the gradient of ``prev``. The
    3 x 3 derivative underestimates fine texture, so the steps overshoot a little and converge
    alternating; ``tolerance_px`` stops them.
    """
    a = np.asarray(prev, dtype=np.float32)
    b = np.asarray(following, dtype=np.float32)
    h, w = a.shape
    gx, gy = _sobel(a, 1, 0), _sobel(a, 0, 1)
    shift = np.array(shift_px, dtype=float)
    fixed = None        # what depends on the window only: kept while the steps do not move it
    for _ in range(iterations):
        window = (_overlap(h, shift[1]), _overlap(w, shift[0]))
        if fixed is None or fixed[0] != window:
            patch = a[window]
            if patch.size < 16:
                break
            standardised_patch, scale = _standardised(patch)
            g = np.stack([gx[window].ravel(), gy[window].ravel()]) / scale
            fixed = (window, standardised_patch, g, g @ g.T)
        _, standardised_patch, g, normal_matrix = fixed
        error = standardised_patch - _standardised(_shifted(b, shift)[window])[0]
        delta = np.linalg.lstsq(normal_matrix, g @ error.ravel(), rcond=None)[0]
        shift += delta
        if np.abs(delta).max() < tolerance_px:
            break
    return shift


def image_shift_px(prev: np.ndarray, following: np.ndarray, window: bool = True,
                   refine_iterations: int = 5) -> ImageShift:
    """Sub-pixel translation of the content from ``prev`` to ``following``.

    ``cv2.phaseCorrelate`` (Hann window, mean-free images) finds the peak; its 5 x 5 centroid
    is biased by up to ~0.3 px on these textures, so the shift is then refined by
    :func:`refine_shift_px` (kept only if it stays within 1 px of the peak). The response is
    phase correlation's.
    """
    a = np.asarray(prev, dtype=np.float64)
    b = np.asarray(following, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 2:
        raise ValueError(f"expected two grey images of one shape, got {a.shape} and {b.shape}")
    a0, b0 = a - a.mean(), b - b.mean()
    if window:
        (dx, dy), response = cv2.phaseCorrelate(a0, b0, _hann(a.shape))
    else:
        (dx, dy), response = cv2.phaseCorrelate(a0, b0)
    coarse = np.array([dx, dy])
    shift = coarse
    if refine_iterations > 0:
        refined = refine_shift_px(a, b, coarse, refine_iterations)
        if np.all(np.isfinite(refined)) and np.abs(refined - coarse).max() <= 1.0:
            shift = refined
    return ImageShift(float(shift[0]), float(shift[1]), float(response))


def surface_velocity_w(shift: ImageShift, dt_s: float, m_per_px: float, camera_pose_w: Pose2D,
                       camera_velocity_w: ArrayLike = (0.0, 0.0)) -> FloatArray:
    """Velocity (m/s, in W) of the floor under the camera: camera velocity + image motion."""
    if not dt_s > 0.0:
        raise ValueError(f"dt_s: expected > 0, got {dt_s!r}")
    camera = CameraModel(1, m_per_px)           # only the axes and the scale matter here
    moved_c = camera.pixel_vector_to_camera([shift.dx_px, shift.dy_px])
    return np.asarray(camera_velocity_w, dtype=float) + rotate(moved_c, camera_pose_w.theta) / dt_s


@dataclass(frozen=True)
class SurfaceMotion:
    """One camera's verdict: floor velocity in W (m/s), its speed, moving (None: unknown) and
    the confidence (the phase-correlation response)."""

    velocity_w: FloatArray
    speed_m_s: float
    moving: bool | None
    confidence: float


def classify_surface(velocity_w: ArrayLike, response: float,
                     config: OpticFlowConfig = OpticFlowConfig()) -> SurfaceMotion:
    """Is the floor under this camera moving? None if the shift is not trustworthy."""
    velocity = np.asarray(velocity_w, dtype=float)
    speed = float(math.hypot(*velocity))
    moving = speed > config.moving_threshold_m_s if response >= config.min_response else None
    return SurfaceMotion(velocity, speed, moving, float(response))


class SurfaceFlowSensor:
    """Per camera: keeps the previous frame and turns each new frame into a SurfaceMotion."""

    def __init__(self, camera: CameraModel, config: OpticFlowConfig = OpticFlowConfig()) -> None:
        self.camera = camera
        self.config = config
        self._previous: tuple[float, np.ndarray] | None = None

    def reset(self) -> None:
        self._previous = None

    def update(self, stamp_s: float, pixels: np.ndarray, camera_pose_w: Pose2D,
               camera_velocity_w: ArrayLike = (0.0, 0.0)) -> SurfaceMotion | None:
        """Feed one frame (stamp, image, camera pose and velocity estimates at that time);
        None for the first frame or a non-increasing stamp."""
        previous, self._previous = self._previous, (stamp_s, np.asarray(pixels))
        if previous is None or stamp_s <= previous[0]:
            return None
        shift = image_shift_px(previous[1], pixels, self.config.window,
                               self.config.refine_iterations)
        velocity = surface_velocity_w(shift, stamp_s - previous[0], self.camera.m_per_px,
                                      camera_pose_w, camera_velocity_w)
        return classify_surface(velocity, shift.response, self.config)
