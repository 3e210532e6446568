"""What a downward-facing optic-flow camera (PX4Flow-like) sees of the floor.

Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines", IEEE RAM 2018: four PX4Flow
sensors face down, one near each corner of the base, 64 x 64 px grey images at 6 Hz; belt
edges are detected in them (Canny + Hough) and a preliminary paper measured the surface
velocity by optic flow.

Field of view. The real lens sees about 1 cm of floor, so an edge is in view only while a
camera passes within 5 mm of it. The simulated camera sees a 0.20 m square by default
(3.1 mm per px at 64 px), chosen for three reasons: an edge stays in view while the camera is
within 0.10 m of it, i.e. for several 6 Hz frames when the base crosses an edge at 0.1-0.3 m/s,
so every static/dynamic transition yields at least one belt-line update (the paper: median 1.5,
at least one in every trial); 3.1 mm per px still locates an edge to a fraction of a
millimetre with a sub-pixel line fit; and the belt's own motion between frames
(78.9 mm/s / 6 Hz = 13 mm = 4.2 px) stays well inside the range of phase correlation on a
64 px window (shifts up to ~16 px = 50 mm per frame, relative speeds up to ~0.3 m/s). A wider
view (0.5 m) would coarsen the image to 7.8 mm per px, show several slats and both floors at
once, and its 4x larger patch would not extend the flow range in m/s.

Camera model: see :class:`navstack.sensing.camera.CameraModel`. Frame C has the pose of the
mount in W (mounts keep the robot's heading); the image is the floor seen from above, row 0 at
the +x_C edge and column 0 at the +y_C edge, so ``x_C = (c - row) s`` and ``y_C = (c - col) s``
with c = (N - 1) / 2 and s = field of view / N.

Rendering, per image: the floor is sampled on a grid ``supersample`` times finer than the
pixels (plus a margin for the blur); the static floor shows a concrete-like texture
T_f(x_W, y_W); belt b shows its slatted texture (darker, with dark seams across the travel)
fixed to the belt surface, T_b(x_B - d_b(t), y_B) with d_b(t) = ``schedule.distance_at(t)``, so
it moves with the belt. The belt's coverage of a sample is a linear ramp one sample wide
across each boundary (an exact box filter for straight edges), so the edge position is
rendered without quantisation; the belt is blended over the floor, ``T += c_b (T_b - T)``, by a
compiled loop over the samples (a belt whose strip misses the view is skipped). Then::

    I = clip(g V(r) A[G_sigma * T] + o + N(0, sigma_n^2))   rounded to uint8

with G_sigma the lens blur (applied before the pixels integrate, so no aliasing), A the mean
over each pixel's samples, a per-image gain g and offset o drawn uniformly from their ranges
(auto-exposure, lighting), a fixed radial vignetting V(r) = 1 - k (r / r_corner)^2, and
Gaussian pixel noise. With ``exposure_s > 0`` the samples are averaged over the exposure
(motion blur), the camera moving with the given twist. Textures are periodic tiles drawn once
from the generator passed in (band-limited 1/f noise by FFT); texture coordinates are affine in
the pixel coordinates, so each tile is sampled by one ``cv2.warpAffine`` (bilinear), on a copy
of the tile repeated past its end so that a view never wraps (wrapping per pixel is slow).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D, Twist2D, rotation
from navstack.sensing.camera import CORNER_MOUNTS_R, CameraModel
from navstack.sensing.messages import FloorImage
from navstack.surface import Belt, Surface


@dataclass(frozen=True)
class FloorCameraConfig(StrictConfig):
    image_px: int = param(64, ge=8, le=1024, unit="px", doc="square image side")
    field_of_view_m: float = param(0.20, gt=0.0, le=2.0, unit="m", doc="square floor patch side")
    rate_hz: float = param(6.0, gt=0.0, le=1000.0, unit="Hz")
    noise_sigma_grey: float = param(2.0, ge=0.0, le=100.0, unit="grey levels")
    blur_sigma_px: float = param(0.6, ge=0.0, le=10.0, unit="px", doc="optical blur")
    exposure_s: float = param(0.0, ge=0.0, le=1.0, unit="s", doc="motion blur; 0: none")
    motion_blur_samples: int = param(5, ge=2, le=64)
    gain_range: tuple[float, float] = param((0.9, 1.1), gt=0.0, le=10.0,
                                            doc="per-image illumination gain, uniform")
    offset_range_grey: tuple[float, float] = param((-8.0, 8.0), ge=-255.0, le=255.0,
                                                   unit="grey levels")
    vignetting: float = param(0.1, ge=0.0, lt=1.0, doc="darkening at the image corners")
    supersample: int = param(3, ge=1, le=8, doc="floor samples per pixel along each axis")
    mounts_r: tuple[tuple[float, float], ...] = param(CORNER_MOUNTS_R, unit="m",  # <= 3 m base
                                                      ge=-1.5, le=1.5, doc="camera positions in R")
    texture_m_per_px: float = param(0.001, gt=0.0, le=0.05, unit="m")
    texture_tile_px: int = param(1024, ge=64, le=8192, doc="side of the periodic texture tiles")
    floor_grey: float = param(165.0, ge=0.0, le=255.0, unit="grey levels")
    floor_texture_grey: float = param(16.0, ge=0.0, le=128.0, unit="grey levels", doc="std")
    belt_grey: float = param(70.0, ge=0.0, le=255.0, unit="grey levels")
    belt_texture_grey: float = param(10.0, ge=0.0, le=128.0, unit="grey levels", doc="std")
    slat_pitch_m: float = param(0.08, gt=0.0, le=1.0, unit="m",  # conveyor slats: cm to dm
                                doc="belt slats across the travel")
    slat_grey_sigma: float = param(6.0, ge=0.0, le=128.0, unit="grey levels",
                                   doc="brightness spread between slats")
    seam_width_m: float = param(0.004, ge=0.0, le=0.1, unit="m")  # a seam, not a gap
    seam_darkening_grey: float = param(60.0, ge=0.0, le=255.0, unit="grey levels")

    def validate(self) -> None:
        for key in ("gain_range", "offset_range_grey"):
            low, high = getattr(self, key)
            if low > high:
                raise ConfigError(f"{key}: expected [low, high] with low <= high")
        if self.seam_width_m >= self.slat_pitch_m:
            raise ConfigError("seam_width_m: expected < slat_pitch_m")
        if self.slat_pitch_m > self.texture_tile_px * self.texture_m_per_px:
            raise ConfigError("slat_pitch_m: expected <= texture_tile_px * texture_m_per_px")

    @property
    def camera(self) -> CameraModel:
        return CameraModel(self.image_px, self.field_of_view_m)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def mount_poses_r(self) -> tuple[Pose2D, ...]:
        return tuple(Pose2D(x, y, 0.0) for x, y in self.mounts_r)


def band_limited_noise(rng: np.random.Generator, size_px: int, m_per_px: float,
                       finest_m: float, coarsest_m: float, exponent: float) -> FloatArray:
    """Periodic noise tile (size, size), zero mean, unit std: amplitude ~ f^-exponent between
    1/coarsest_m and a Gaussian roll-off at 1/finest_m (cycles per m)."""
    radius = np.hypot(np.fft.fftfreq(size_px, d=m_per_px)[:, None],
                      np.fft.rfftfreq(size_px, d=m_per_px)[None, :])
    amplitude = np.maximum(radius, 1.0 / coarsest_m) ** -exponent
    amplitude *= np.exp(-(radius * finest_m) ** 2)
    amplitude[0, 0] = 0.0
    spectrum = np.fft.rfft2(rng.standard_normal((size_px, size_px))) * amplitude
    tile = np.fft.irfft2(spectrum, s=(size_px, size_px))
    return (tile - tile.mean()) / tile.std()


def floor_texture(config: FloorCameraConfig, rng: np.random.Generator) -> np.ndarray:
    """Concrete-like static floor: rows along y_W, columns along x_W, grey levels (float32)."""
    c = config
    tile = band_limited_noise(rng, c.texture_tile_px, c.texture_m_per_px, 0.003, 0.05, 1.0)
    return (c.floor_grey + c.floor_texture_grey * tile).astype(np.float32)


def belt_texture(config: FloorCameraConfig, rng: np.random.Generator) -> np.ndarray:
    """Darker slatted belt surface: rows along y_B, columns along x_B (travel), float32.

    The slat pitch is rounded so a whole number of slats fills the tile (it stays periodic).
    """
    c = config
    size = c.texture_tile_px
    n_slats = max(1, round(size * c.texture_m_per_px / c.slat_pitch_m))
    pitch_px = size / n_slats
    x = np.arange(size) + 0.5
    slat_grey = rng.normal(0.0, c.slat_grey_sigma, n_slats)[(x // pitch_px).astype(int)]
    to_seam = np.abs((x + 0.5 * pitch_px) % pitch_px - 0.5 * pitch_px)   # px to nearest seam
    half_seam = 0.5 * c.seam_width_m / c.texture_m_per_px
    seam = np.clip(half_seam - to_seam + 0.5, 0.0, 1.0)
    profile = slat_grey - c.seam_darkening_grey * seam
    tile = band_limited_noise(rng, size, c.texture_m_per_px, 0.002, 0.03, 0.5)
    return (c.belt_grey + c.belt_texture_grey * tile + profile[None, :]).astype(np.float32)


@njit(cache=True)
def _coverage(distance_inside_m: float, inverse_sample_m: float) -> float:
    """Fraction of a sample of width h inside a boundary at signed distance d:
    ``clip(0.5 + d / h, 0, 1)`` (an unbounded side, d = inf, covers it wholly)."""
    return min(max(0.5 + distance_inside_m * inverse_sample_m, 0.0), 1.0)


@njit(cache=True)
def _blend_belt(image: np.ndarray, grey: np.ndarray, fine_to_b: np.ndarray, width_m: float,
                start_m: float, end_m: float, sample_m: float) -> None:
    """``image += c (grey - image)`` at every supersampled pixel (u, v), c the belt's coverage
    of the sample at (x_B, y_B) = fine_to_b (u, v, 1): the product of the four boundary ramps
    ``0 <= y_B <= width``, ``start <= x_B <= end``."""
    inverse_h = 1.0 / sample_m
    for v in range(image.shape[0]):
        for u in range(image.shape[1]):
            x_b = fine_to_b[0, 0] * u + fine_to_b[0, 1] * v + fine_to_b[0, 2]
            y_b = fine_to_b[1, 0] * u + fine_to_b[1, 1] * v + fine_to_b[1, 2]
            across = _coverage(y_b, inverse_h) * _coverage(width_m - y_b, inverse_h)
            along = _coverage(x_b - start_m, inverse_h) * _coverage(end_m - x_b, inverse_h)
            image[v, u] += across * along * (grey[v, u] - image[v, u])   # c = 0: unchanged


class FloorCamera:
    """Renders the images of downward cameras over a :class:`Surface` (the true one)."""

    def __init__(self, config: FloorCameraConfig, surface: Surface,
                 rng: np.random.Generator) -> None:
        self.config = config
        self.surface = surface
        self.rng = rng
        self.camera = config.camera
        self.floor_tile = floor_texture(config, rng)
        self.belt_tile = belt_texture(config, rng)
        self.belt_tile_shift_m = (rng.uniform(0.0, config.texture_tile_px, (len(surface.belts), 2))
                                  * config.texture_m_per_px)
        # the lens blur needs the floor around the view: render a margin, crop after the blur
        margin_px = math.ceil(3.0 * config.blur_sigma_px)
        self._margin_fine = margin_px * config.supersample
        view_px = config.image_px + 2 * margin_px
        self._fine = CameraModel(view_px * config.supersample,
                                 config.field_of_view_m * view_px / config.image_px)
        # each tile repeated past its end, far enough that the texels of one view lie inside
        # it without wrapping (see _sample): the view spans at most sqrt(2) times its side
        reach = math.sqrt(2.0) * (self._fine.image_px - 1) * self._fine.m_per_px
        self._pad_px = 2 * math.ceil(reach / config.texture_m_per_px) + 4
        self._extend_tiles()
        self._vignette = self._vignetting()
        self._mount_poses_r = config.mount_poses_r

    def _extend_tiles(self) -> None:
        pad, size = self._pad_px, self.config.texture_tile_px
        self._floor_extended = np.pad(self.floor_tile, ((0, pad), (0, pad)), mode="wrap")
        self._belt_extended = np.pad(self.belt_tile, ((0, pad), (0, pad)), mode="wrap")
        self.floor_tile = self._floor_extended[:size, :size]   # the tiles: views of them
        self.belt_tile = self._belt_extended[:size, :size]

    def __getstate__(self) -> dict:
        """For pickle (a factory checkpoint): the tiles without their extensions, which are
        rebuilt from them on loading (they are most of the camera's memory)."""
        state = self.__dict__.copy()
        del state["_floor_extended"], state["_belt_extended"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._extend_tiles()

    def _vignetting(self) -> np.ndarray:
        n = self.config.image_px
        c = 0.5 * (n - 1)
        rows, cols = np.mgrid[0:n, 0:n]
        r2 = ((rows - c) ** 2 + (cols - c) ** 2) / (2.0 * max(c, 0.5) ** 2)
        return (1.0 - self.config.vignetting * r2).astype(np.float32)

    def pixel_to_camera(self, uv_px: FloatArray) -> FloatArray:
        """Pixel (column u, row v) -> point in C (m); see the module docstring for the axes."""
        return self.camera.pixel_to_camera(uv_px)

    def camera_to_pixel(self, xy_c: FloatArray) -> FloatArray:
        return self.camera.camera_to_pixel(xy_c)

    def camera_poses_w(self, robot_pose_w: Pose2D) -> tuple[Pose2D, ...]:
        """Poses in W of the camera frames C of all mounts."""
        return tuple(robot_pose_w.compose(m) for m in self._mount_poses_r)

    def _fine_to_w(self, camera_pose_w: Pose2D) -> FloatArray:
        """2x3 affine map: supersampled pixel (u, v, 1) -> point in W (m).

        In C the pixel is at ``((c - v) s, (c - u) s)`` (module docstring); rotated by theta
        into W and shifted by the camera position.
        """
        c, s = self._fine.centre_px, self._fine.m_per_px
        cos, sin = math.cos(camera_pose_w.theta), math.sin(camera_pose_w.theta)
        return np.array([[sin * s, -cos * s, camera_pose_w.x + (cos - sin) * (c * s)],
                         [-cos * s, -sin * s, camera_pose_w.y + (sin + cos) * (c * s)]])

    def _sample(self, tile: np.ndarray, extended: np.ndarray,
                fine_to_m: FloatArray) -> np.ndarray:
        """The tile (one texel = texture_m_per_px) sampled where ``fine_to_m`` maps each
        supersampled pixel (bilinear, periodic); ``extended``: the tile repeated past its end.

        The map's offset is taken modulo the tile, and the view then spans the texels
        [low, high] along each axis. If low >= 1 the extended tile holds them all (the view
        may run over the tile's far edge); if low < 1 the offset moves on by one tile. Only
        if even that does not fit (a tile smaller than the view) is the tile wrapped pixel
        by pixel (``BORDER_WRAP``: the same texels, more slowly).
        """
        size = self.config.texture_tile_px
        matrix = fine_to_m / self.config.texture_m_per_px
        matrix[:, 2] = np.mod(matrix[:, 2], size)
        n = self._fine.image_px
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        low = matrix[:, 2] + (n - 1) * np.minimum(matrix[:, :2], 0.0).sum(axis=1)
        shift = np.where(low < 1.0, float(size), 0.0)
        high = matrix[:, 2] + shift + (n - 1) * np.maximum(matrix[:, :2], 0.0).sum(axis=1)
        if (low + shift).min() >= 1.0 and high.max() + 2.0 < min(extended.shape):
            matrix[:, 2] += shift
            return cv2.warpAffine(extended, matrix, (n, n), flags=flags,
                                  borderMode=cv2.BORDER_REPLICATE)
        return cv2.warpAffine(np.ascontiguousarray(tile), matrix, (n, n), flags=flags,
                              borderMode=cv2.BORDER_WRAP)

    def _fine_to_b(self, belt: Belt, fine_to_w: FloatArray) -> FloatArray:
        """2x3 affine map: supersampled pixel (u, v, 1) -> point in the belt's frame B (m)."""
        frame = belt.frame_w
        shifted = fine_to_w.copy()
        shifted[:, 2] -= (frame.x, frame.y)
        return rotation(-frame.theta) @ shifted

    def _may_cover(self, belt: Belt, fine_to_b: FloatArray) -> bool:
        """Whether the belt may cover a sample: the view's corners (B is affine in (u, v)) are
        not all beyond one boundary by half a sample."""
        last = self._fine.image_px - 1
        corners = fine_to_b @ np.array([[0.0, last, 0.0, last], [0.0, 0.0, last, last],
                                        [1.0, 1.0, 1.0, 1.0]])
        (x_low, y_low), (x_high, y_high) = corners.min(axis=1), corners.max(axis=1)
        half = 0.5 * self._fine.m_per_px
        return (y_high > -half and y_low < belt.width_m + half
                and x_high > belt.start_m - half and x_low < belt.end_m + half)

    def _render_fine(self, camera_pose_w: Pose2D, t_s: float) -> np.ndarray:
        """Grey levels at the supersampled points, before blur, lighting and noise."""
        fine_to_w = self._fine_to_w(camera_pose_w)
        image = self._sample(self.floor_tile, self._floor_extended, fine_to_w)
        for i, belt in enumerate(self.surface.belts):
            fine_to_b = self._fine_to_b(belt, fine_to_w)
            if not self._may_cover(belt, fine_to_b):
                continue
            fine_to_tex = fine_to_b.copy()
            fine_to_tex[:, 2] += self.belt_tile_shift_m[i] - [belt.speed.distance_at(t_s), 0.0]
            grey = self._sample(self.belt_tile, self._belt_extended, fine_to_tex)
            _blend_belt(image, grey, fine_to_b, belt.width_m, belt.start_m, belt.end_m,
                        self._fine.m_per_px)
        return image

    def _exposure(self, camera_pose_w: Pose2D, t_s: float,
                  camera_twist_w: Twist2D | None) -> np.ndarray:
        c = self.config
        if c.exposure_s <= 0.0:
            return self._render_fine(camera_pose_w, t_s)
        twist = camera_twist_w or Twist2D()
        total = np.zeros((self._fine.image_px,) * 2, dtype=np.float32)
        for tau in np.linspace(-0.5 * c.exposure_s, 0.5 * c.exposure_s, c.motion_blur_samples):
            pose = Pose2D(camera_pose_w.x + twist.vx * tau, camera_pose_w.y + twist.vy * tau,
                          camera_pose_w.theta + twist.omega * tau)
            total += self._render_fine(pose, t_s + tau)
        return total / c.motion_blur_samples

    def render(self, camera_pose_w: Pose2D, t_s: float,
               camera_twist_w: Twist2D | None = None) -> np.ndarray:
        """The (image_px, image_px) uint8 image of camera frame C at ``camera_pose_w``, time t_s.

        ``camera_twist_w`` (velocity of C's origin in W and yaw rate) only matters for motion
        blur; the image is stamped at the middle of the exposure.
        """
        c = self.config
        n = c.image_px
        image = self._exposure(camera_pose_w, t_s, camera_twist_w)
        if c.blur_sigma_px > 0.0:   # the lens blurs before the pixels integrate (no aliasing)
            image = cv2.GaussianBlur(image, (0, 0), c.blur_sigma_px * c.supersample)
        m = self._margin_fine
        image = cv2.resize(image[m:image.shape[0] - m, m:image.shape[1] - m], (n, n),
                           interpolation=cv2.INTER_AREA)
        gain = self.rng.uniform(*c.gain_range)
        offset = self.rng.uniform(*c.offset_range_grey)
        image = gain * self._vignette * image + offset
        if c.noise_sigma_grey > 0.0:
            image = image + self.rng.normal(0.0, c.noise_sigma_grey, image.shape)
        return np.clip(np.rint(image), 0, 255).astype(np.uint8)

    def capture(self, robot_pose_w: Pose2D, t_s: float, robot_twist_w: Twist2D | None = None,
                wanted: Callable[[int], bool] | None = None) -> tuple[FloorImage, ...]:
        """One image from every mount (or those ``wanted(i)`` asks for); ``robot_twist_w``:
        base velocity in W (for motion blur)."""
        images = []
        for i, mount in enumerate(self._mount_poses_r):
            if wanted is not None and not wanted(i):
                continue
            pose = robot_pose_w.compose(mount)
            twist = None
            if robot_twist_w is not None:
                rx, ry = pose.x - robot_pose_w.x, pose.y - robot_pose_w.y
                w = robot_twist_w.omega
                twist = Twist2D(robot_twist_w.vx - w * ry, robot_twist_w.vy + w * rx, w)
            images.append(FloorImage(t_s, i, self.render(pose, t_s, twist)))
        return tuple(images)
