"""Optic flow of downward floor images: image shift, surface velocity in W, moving or not."""

import math

import numpy as np
import pytest

from hrc.world.floor_camera import FloorCamera, FloorCameraConfig
from navstack.geometry import Pose2D, rotate
from navstack.sensing.camera import CameraModel
from navstack.sensing.optic_flow import (
    ImageShift,
    OpticFlowConfig,
    SurfaceFlowSensor,
    classify_surface,
    image_shift_px,
    surface_velocity_w,
)
from navstack.surface import Belt, SpeedSchedule, Surface

BELT_SPEED = 0.0789  # m/s, the factory's belt (DESIGN.md section 3)
BELT = Belt(Pose2D(0.0, 0.0, 0.3), 1.5, SpeedSchedule.constant(BELT_SPEED))
DT = 1.0 / 6.0       # s, the PX4Flow image rate
ON_BELT, ON_FLOOR = 0.7, -0.5   # y_B of the test cameras


@pytest.fixture(scope="module")
def camera() -> FloorCamera:
    return FloorCamera(FloorCameraConfig(), Surface((BELT,)), np.random.default_rng(1))


def _pose(x_b: float, y_b: float, theta: float) -> Pose2D:
    x, y = BELT.frame_w.transform([x_b, y_b])
    return Pose2D(float(x), float(y), theta)


def _moved_so_content_shifts(pose: Pose2D, shift_px: np.ndarray, model: CameraModel) -> Pose2D:
    """The camera pose whose image content is that of ``pose`` moved by ``shift_px``."""
    floor_moved_c = model.pixel_vector_to_camera(shift_px)          # floor relative to camera
    step_w = rotate(floor_moved_c, pose.theta)
    return Pose2D(pose.x - step_w[0], pose.y - step_w[1], pose.theta)


def test_sign_convention_content_motion_from_prev_to_next():
    rng = np.random.default_rng(0)
    big = rng.uniform(0, 255, (80, 80)).astype(np.uint8)
    prev = big[8:72, 8:72]
    nxt = big[8 - 2:72 - 2, 8 - 3:72 - 3]      # content moved right 3 (u), down 2 (v)
    shift = image_shift_px(prev, nxt)
    assert (shift.dx_px, shift.dy_px) == pytest.approx((3.0, 2.0), abs=0.05)
    assert shift.response > 0.8


def test_integer_shifts_of_one_rendered_image_are_exact():
    config = FloorCameraConfig(image_px=96, field_of_view_m=0.3)    # same 3.125 mm per px
    big = FloorCamera(config, Surface((BELT,)), np.random.default_rng(2)).render(
        _pose(0.0, ON_FLOOR, 0.4), 0.0)
    errors = []
    for du, dv in ((0, 0), (3, 0), (0, -5), (7, 4), (-12, 9)):
        prev = big[16:80, 16:80]
        nxt = big[16 - dv:80 - dv, 16 - du:80 - du]
        shift = image_shift_px(prev, nxt)
        errors.append(math.hypot(shift.dx_px - du, shift.dy_px - dv))
    assert max(errors) < 0.05                                        # px


def test_sub_pixel_shifts_of_independently_rendered_frames(camera):
    """Camera moved by known sub-pixel amounts: new noise, lighting and texture sampling."""
    rng = np.random.default_rng(3)
    errors = []
    for k in range(24):
        pose = _pose(rng.uniform(-2.0, 2.0), ON_BELT if k % 2 else ON_FLOOR,
                     rng.uniform(-math.pi, math.pi))
        true_shift = rng.uniform(-6.0, 6.0, 2)
        if k < 4:
            true_shift = np.round(true_shift)                        # some integer shifts
        moved = _moved_so_content_shifts(pose, true_shift, camera.camera)
        shift = image_shift_px(camera.render(pose, 0.0), camera.render(moved, 0.0))
        errors.append(float(np.hypot(shift.dx_px - true_shift[0], shift.dy_px - true_shift[1])))
        assert shift.response > 0.5
    assert np.median(errors) < 0.1 and max(errors) < 0.2             # px


def test_belt_velocity_seen_by_a_static_camera(camera):
    errors_mm_s = []
    for k in range(6):
        pose = _pose(0.4 * k, ON_BELT, 0.5 * k)
        shift = image_shift_px(camera.render(pose, 10.0 + k), camera.render(pose, 10.0 + k + DT))
        velocity = surface_velocity_w(shift, DT, camera.camera.m_per_px, pose, (0.0, 0.0))
        errors_mm_s.append(1000 * float(np.linalg.norm(velocity - BELT.velocity_w(10.0))))
    assert max(errors_mm_s) < 3.0                                    # mm/s of 78.9 mm/s


def test_moving_camera_subtracts_its_own_motion(camera):
    """The robot drives over the belt and over the floor: v_floor = v_cam + image motion."""
    sensor = SurfaceFlowSensor(camera.camera)
    v_cam = np.array([0.05, -0.12])                                  # m/s in W
    for y_b, expected in ((ON_BELT, BELT.velocity_w(0.0)), (ON_FLOOR, np.zeros(2))):
        sensor.reset()
        start = _pose(0.0, y_b, 0.8)
        results = []
        for k in range(3):
            t = k * DT
            pose = Pose2D(start.x + v_cam[0] * t, start.y + v_cam[1] * t, start.theta)
            results.append(sensor.update(t, camera.render(pose, t), pose, v_cam))
        assert results[0] is None
        for motion in results[1:]:
            assert 1000 * np.linalg.norm(motion.velocity_w - expected) < 3.0    # mm/s
        assert results[-1].moving is (y_b == ON_BELT)


def test_decision_uses_threshold_and_confidence():
    config = OpticFlowConfig(moving_threshold_m_s=0.03, min_response=0.3)
    assert classify_surface([0.0789, 0.0], 0.9, config).moving is True
    assert classify_surface([0.01, -0.01], 0.9, config).moving is False
    unknown = classify_surface([0.0789, 0.0], 0.1, config)
    assert unknown.moving is None and unknown.confidence == 0.1
    assert unknown.speed_m_s == pytest.approx(0.0789)


def test_featureless_frames_have_low_response():
    rng = np.random.default_rng(4)
    responses = []
    for _ in range(5):
        a, b = (np.clip(128 + rng.normal(0.0, 2.0, (64, 64)), 0, 255).astype(np.uint8)
                for _ in range(2))
        responses.append(image_shift_px(a, b).response)
    assert max(responses) < OpticFlowConfig().min_response


def test_belt_beyond_the_flow_range_is_unknown_not_wrong(camera):
    pose = _pose(0.0, ON_BELT, 0.3)
    shift = image_shift_px(camera.render(pose, 0.0), camera.render(pose, 4.0))   # 0.32 m apart
    assert shift.response < OpticFlowConfig().min_response


def test_surface_velocity_rotates_the_image_motion_into_w():
    shift = ImageShift(dx_px=0.0, dy_px=-4.0, response=1.0)          # content moved up: +x_C
    v = surface_velocity_w(shift, 0.5, 0.003125, Pose2D(0.0, 0.0, math.pi / 2), (0.01, 0.0))
    assert v == pytest.approx([0.01, 0.025])                        # +x_C = +y_W at pi/2
    with pytest.raises(ValueError):
        surface_velocity_w(shift, 0.0, 0.003125, Pose2D())
