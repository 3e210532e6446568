"""The downward floor camera: image axes, textures fixed to the belt, lighting and noise."""

import math

import numpy as np
import pytest

from hrc.world.floor_camera import FloorCamera, FloorCameraConfig
from navstack.config import from_table
from navstack.errors import ConfigError
from navstack.geometry import Pose2D, Twist2D
from navstack.surface import Belt, SpeedSchedule, Surface

BELT_SPEED = 0.0789  # m/s, the factory's belt (DESIGN.md section 3)
CLEAN = FloorCameraConfig(noise_sigma_grey=0.0, vignetting=0.0, gain_range=(1.0, 1.0),
                          offset_range_grey=(0.0, 0.0))


def _surface(theta: float = 0.0, speed: float = BELT_SPEED) -> Surface:
    return Surface((Belt(Pose2D(0.0, 0.0, theta), 1.5, SpeedSchedule.constant(speed)),))


def _camera(config: FloorCameraConfig = CLEAN, surface: Surface | None = None,
            seed: int = 0) -> FloorCamera:
    return FloorCamera(config, surface or _surface(), np.random.default_rng(seed))


def test_image_shape_type_and_determinism():
    a = _camera(FloorCameraConfig(), seed=3).render(Pose2D(0.2, 0.01, 0.4), 1.0)
    b = _camera(FloorCameraConfig(), seed=3).render(Pose2D(0.2, 0.01, 0.4), 1.0)
    assert a.shape == (64, 64) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    c = _camera(FloorCameraConfig(), seed=4).render(Pose2D(0.2, 0.01, 0.4), 1.0)
    assert not np.array_equal(a, c)


def test_image_axes_row_0_is_plus_x_and_column_0_is_plus_y():
    """Belt at y_W >= 0 along x_W. A camera 5 cm below the edge sees the edge 16 px from the
    centre: on the left (columns) at heading 0, on the top (rows) at heading +pi/2."""
    camera = _camera()
    c = camera.camera.centre_px
    offset_px = 0.05 / camera.camera.m_per_px                     # 16 px
    image = camera.render(Pose2D(0.0, -0.05, 0.0), 0.0).astype(float)
    columns = image.mean(axis=0)
    edge_u = c - offset_px
    assert camera.camera_to_pixel([0.0, 0.05])[0] == pytest.approx(edge_u)
    assert columns[: int(edge_u) - 1].max() < 100 < 140 < columns[int(edge_u) + 2:].min()
    image = camera.render(Pose2D(0.0, -0.05, math.pi / 2), 0.0).astype(float)
    rows = image.mean(axis=1)                                     # +x_C = +y_W: the top rows
    assert rows[: int(edge_u) - 1].max() < 100 < 140 < rows[int(edge_u) + 2:].min()


def test_pixel_camera_mapping_round_trip():
    camera = _camera()
    uv = np.array([[0.0, 0.0], [63.0, 10.0], [31.5, 31.5]])
    xy = camera.pixel_to_camera(uv)
    assert xy[2] == pytest.approx([0.0, 0.0])
    assert xy[0] == pytest.approx([0.1 - 0.5 * 0.2 / 64] * 2)       # top-left: +x_C, +y_C
    assert camera.camera_to_pixel(xy) == pytest.approx(uv)


def test_belt_is_darker_with_a_sharp_boundary():
    camera = _camera(FloorCameraConfig())
    floor = camera.render(Pose2D(0.0, -0.5, 0.3), 0.0).astype(float)
    belt = camera.render(Pose2D(0.0, 0.5, 0.3), 0.0).astype(float)
    assert floor.mean() - belt.mean() > 60.0                      # grey levels
    edge = camera.render(Pose2D(0.0, 0.0, 0.0), 0.0).astype(float)   # edge on column 31.5
    profile = edge.mean(axis=0)                                    # belt: the left columns
    assert profile[:30].max() < profile[34:].min() - 60.0          # a step of ~4 px (blur)


def test_belt_texture_moves_with_the_belt_and_the_floor_stays():
    camera = _camera(surface=_surface(theta=0.6))
    belt = camera.surface.belts[0]
    on_belt = Pose2D(*belt.frame_w.transform([0.3, 0.7]), 1.1)
    t0, t1 = 2.0, 2.0 + 1.0 / 6.0
    travelled = belt.speed.distance_at(t1) - belt.speed.distance_at(t0)
    back = on_belt.position - travelled * belt.direction_w
    now = camera.render(on_belt, t1).astype(int)
    before_from_behind = camera.render(Pose2D(*back, on_belt.theta), t0).astype(int)
    assert np.abs(now - before_from_behind).max() <= 1               # grey levels (rounding)
    assert np.abs(now - camera.render(on_belt, t0).astype(int)).mean() > 5.0
    on_floor = Pose2D(*belt.frame_w.transform([0.3, -0.4]), 1.1)
    assert np.array_equal(camera.render(on_floor, t0), camera.render(on_floor, t1))


def test_lighting_and_noise_vary_per_image_within_their_ranges():
    config = FloorCameraConfig(gain_range=(0.8, 1.2), offset_range_grey=(-5.0, 5.0))
    camera = _camera(config)
    pose = Pose2D(0.0, -0.5, 0.0)
    means = [camera.render(pose, 0.0).astype(float).mean() for _ in range(20)]
    clean_mean = _camera().render(pose, 0.0).astype(float).mean()
    assert np.std(means) > 3.0
    assert 0.8 * 0.9 * clean_mean - 5.5 < min(means) <= max(means) < 1.2 * clean_mean + 5.5


def test_motion_blur_smooths_along_the_motion():
    sharp = _camera().render(Pose2D(0.0, -0.5, 0.0), 0.0).astype(float)
    config = FloorCameraConfig(noise_sigma_grey=0.0, vignetting=0.0, gain_range=(1.0, 1.0),
                               offset_range_grey=(0.0, 0.0), exposure_s=0.02)
    blurred = _camera(config).render(Pose2D(0.0, -0.5, 0.0), 0.0, Twist2D(1.0, 0.0, 0.0))
    # x_C = +x_W is along the image columns' direction (rows change): compare row gradients
    grad_sharp = np.abs(np.diff(sharp, axis=0)).mean()
    grad_blurred = np.abs(np.diff(blurred.astype(float), axis=0)).mean()
    assert grad_blurred < 0.7 * grad_sharp


def test_mounts_near_the_corners_and_capture_one_image_each():
    camera = _camera()
    robot = Pose2D(1.0, 2.0, math.pi / 2)
    poses = camera.camera_poses_w(robot)
    assert len(poses) == 4
    assert poses[0].x == pytest.approx(1.0 - 0.22) and poses[0].y == pytest.approx(2.45)
    assert all(p.theta == pytest.approx(robot.theta) for p in poses)
    images = camera.capture(robot, 3.0, Twist2D(0.1, 0.0, 0.2))
    assert [im.camera for im in images] == [0, 1, 2, 3]
    assert all(im.stamp_s == 3.0 and im.pixels.shape == (64, 64) for im in images)
    assert camera.config.period_s == pytest.approx(1.0 / 6.0)
    only = camera.capture(robot, 3.0, wanted=lambda i: i in (1, 3))
    assert [im.camera for im in only] == [1, 3]


def test_config_is_strict():
    with pytest.raises(ConfigError, match="gain_range"):
        FloorCameraConfig(gain_range=(1.2, 0.8))
    with pytest.raises(ConfigError, match="field_of_view_m"):
        FloorCameraConfig(field_of_view_m=0.0)
    with pytest.raises(ConfigError, match=r"unknown key 'camera\.fov'"):
        from_table(FloorCameraConfig, {"fov": 0.2}, prefix="camera.")
    loaded = from_table(FloorCameraConfig, {"mounts_r": [[0.4, 0.2], [-0.4, -0.2]]})
    assert loaded.mount_poses_r[1] == Pose2D(-0.4, -0.2, 0.0)


def test_a_pickled_camera_renders_the_same_images_and_pickles_small():
    import pickle

    camera = _camera(FloorCameraConfig(), seed=3)
    blob = pickle.dumps(camera)
    copy = pickle.loads(blob)
    for t_s, pose in ((1.0, Pose2D(0.2, 0.01, 0.4)), (7.5, Pose2D(-0.3, 0.6, -1.2))):
        assert np.array_equal(camera.render(pose, t_s), copy.render(pose, t_s))
    assert np.shares_memory(copy.floor_tile, copy._floor_extended)
    extensions = camera._floor_extended.nbytes + camera._belt_extended.nbytes
    assert len(blob) < 0.5 * extensions
