"""The floor camera's fast paths against plain references: texture sampling on the tile
repeated past its end (the texels of a wrapping warp), and the belt's coverage blend."""

import math

import cv2
import numpy as np
import pytest

from hrc.world.floor_camera import FloorCamera, FloorCameraConfig, _blend_belt
from navstack.geometry import Pose2D
from navstack.surface import Belt, SpeedSchedule, Surface


def _camera(config: FloorCameraConfig | None = None) -> FloorCamera:
    config = config or FloorCameraConfig()
    belt = Belt(Pose2D(0.0, 0.0, 0.3), 1.5, SpeedSchedule.constant(0.0789), -3.0, 3.0)
    return FloorCamera(config, Surface((belt,)), np.random.default_rng(0))


def _periodic_bilinear(tile: np.ndarray, matrix: np.ndarray, n: int) -> np.ndarray:
    """Bilinear interpolation of a periodic tile at (column, row) = matrix (u, v, 1)."""
    v, u = np.mgrid[0:n, 0:n].astype(float)
    x = matrix[0, 0] * u + matrix[0, 1] * v + matrix[0, 2]
    y = matrix[1, 0] * u + matrix[1, 1] * v + matrix[1, 2]
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    rows, cols = tile.shape
    i0, j0 = x0.astype(int) % cols, y0.astype(int) % rows
    i1, j1 = (i0 + 1) % cols, (j0 + 1) % rows
    t = tile.astype(float)
    top = (1 - fx) * t[j0, i0] + fx * t[j0, i1]
    return (1 - fy) * top + fy * ((1 - fx) * t[j1, i0] + fx * t[j1, i1])


@pytest.mark.parametrize("tile_px", [1024, 64])
def test_sampling_is_the_periodic_bilinear_texture_wherever_the_view_falls(tile_px):
    """Views over the tile's edges, at any heading: the extended tile (or, for a tile smaller
    than the view, the per-pixel wrap) gives the periodic texture, and the same as OpenCV's
    wrapping warp of the tile itself up to float32 coordinates."""
    camera = _camera(FloorCameraConfig(texture_tile_px=tile_px, slat_pitch_m=0.04))
    n = camera._fine.image_px
    texel = camera.config.texture_m_per_px
    rng = np.random.default_rng(1)
    for _ in range(40):
        pose = Pose2D(*rng.uniform(-3.0, 3.0, 2), rng.uniform(-math.pi, math.pi))
        fine_to_w = camera._fine_to_w(pose)
        got = camera._sample(camera.floor_tile, camera._floor_extended, fine_to_w)
        matrix = fine_to_w / texel
        matrix[:, 2] = np.mod(matrix[:, 2], tile_px)
        assert np.abs(got - _periodic_bilinear(camera.floor_tile, matrix, n)).max() < 0.02
        wrapped = cv2.warpAffine(camera.floor_tile, matrix, (n, n),
                                 flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                 borderMode=cv2.BORDER_WRAP)
        assert np.abs(got - wrapped).max() < 0.02          # grey levels


def test_fine_to_w_is_the_camera_model():
    camera = _camera()
    pose = Pose2D(0.4, -0.2, 0.7)
    fine = camera._fine
    uv = np.array([[0.0, 0.0], [fine.image_px - 1, 0.0], [3.0, 17.0]])
    expected = pose.transform(fine.pixel_to_camera(uv))
    got = (camera._fine_to_w(pose) @ np.column_stack([uv, np.ones(3)]).T).T
    assert got == pytest.approx(expected, abs=1e-12)


def test_belt_blend_is_the_coverage_weighted_mix():
    """image + c (grey - image), c the product of the four boundary ramps clip(0.5 + d / h)."""
    rng = np.random.default_rng(2)
    n, h = 40, 0.01
    image = (100 + 50 * rng.random((n, n))).astype(np.float32)
    grey = (30 + 50 * rng.random((n, n))).astype(np.float32)
    fine_to_b = np.array([[h * 0.8, h * 0.6, -0.1], [-h * 0.6, h * 0.8, -0.05]])
    width, start, end = 0.2, -0.05, 0.15
    v, u = np.mgrid[0:n, 0:n].astype(float)
    x_b = fine_to_b[0, 0] * u + fine_to_b[0, 1] * v + fine_to_b[0, 2]
    y_b = fine_to_b[1, 0] * u + fine_to_b[1, 1] * v + fine_to_b[1, 2]

    def ramp(d):
        return np.clip(0.5 + d / h, 0.0, 1.0)

    cover = ramp(y_b) * ramp(width - y_b) * ramp(x_b - start) * ramp(end - x_b)
    expected = image + cover * (grey.astype(float) - image)
    assert 0 < (cover > 0).mean() < 1 and 0 < (cover < 1).mean() < 1
    blended = image.copy()
    _blend_belt(blended, grey, fine_to_b, width, start, end, h)
    assert np.abs(blended - expected).max() < 1e-4
    assert np.array_equal(blended[cover == 0], image[cover == 0])
    unbounded = image.copy()
    _blend_belt(unbounded, grey, fine_to_b, width, -math.inf, math.inf, h)
    cover = ramp(y_b) * ramp(width - y_b)
    assert np.abs(unbounded - (image + cover * (grey.astype(float) - image))).max() < 1e-4


def test_a_belt_outside_the_view_is_skipped_and_one_inside_is_not():
    camera = _camera()
    belt = camera.surface.belts[0]
    far = camera._fine_to_b(belt, camera._fine_to_w(Pose2D(*belt.frame_w.transform([0, -1]), 0)))
    near = camera._fine_to_b(belt, camera._fine_to_w(Pose2D(*belt.frame_w.transform([0, 0]), 0)))
    assert not camera._may_cover(belt, far)
    assert camera._may_cover(belt, near)
