"""A square downward-facing floor camera: pixels <-> camera frame C.

Shared by the simulator's renderer, belt-edge detection and optic flow. The camera
frame C has the pose of the mount in W (x_C forward, y_C left, like R). The image is the floor
seen from above, not mirrored: pixel (u, v) = (column, row), pixel centres at integer
coordinates, centre c = (N - 1) / 2, and with s = field of view / N (m per px)::

    x_C = (c - v) s        row 0 is the +x_C edge of the image (up = forward)
    y_C = (c - u) s        column 0 is the +y_C edge (left = left)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from navstack.geometry import FloatArray

# Rob@Work 3 optic-flow cameras, one near each corner of the base, in R (m): FL, FR, BL, BR
CORNER_MOUNTS_R = ((0.45, 0.22), (0.45, -0.22), (-0.45, 0.22), (-0.45, -0.22))


@dataclass(frozen=True)
class CameraModel:
    """A square downward camera: ``image_px`` x ``image_px`` pixels over ``field_of_view_m``."""

    image_px: int = 64
    field_of_view_m: float = 0.2

    @property
    def m_per_px(self) -> float:
        return self.field_of_view_m / self.image_px

    @property
    def centre_px(self) -> float:
        return 0.5 * (self.image_px - 1)

    def pixel_to_camera(self, uv_px: ArrayLike) -> FloatArray:
        """Pixel coordinates (..., 2) as (u = column, v = row) -> points (..., 2) in C, m."""
        uv = np.asarray(uv_px, dtype=float)
        c, s = self.centre_px, self.m_per_px
        return np.stack([(c - uv[..., 1]) * s, (c - uv[..., 0]) * s], axis=-1)

    def camera_to_pixel(self, xy_c: ArrayLike) -> FloatArray:
        """Points (..., 2) in C, m -> pixel coordinates (..., 2) as (u, v)."""
        xy = np.asarray(xy_c, dtype=float)
        c, s = self.centre_px, self.m_per_px
        return np.stack([c - xy[..., 1] / s, c - xy[..., 0] / s], axis=-1)

    def pixel_vector_to_camera(self, duv_px: ArrayLike) -> FloatArray:
        """A displacement (du, dv) in px -> the same displacement in C, m."""
        duv = np.asarray(duv_px, dtype=float)
        return np.stack([-duv[..., 1], -duv[..., 0]], axis=-1) * self.m_per_px

    def camera_vector_to_pixel(self, dxy_c: ArrayLike) -> FloatArray:
        """A displacement in C, m -> (du, dv) in px."""
        dxy = np.asarray(dxy_c, dtype=float)
        return np.stack([-dxy[..., 1], -dxy[..., 0]], axis=-1) / self.m_per_px
