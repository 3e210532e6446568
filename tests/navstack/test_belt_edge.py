"""Belt edges in rendered floor images (Canny + Hough, orientation gate) and the edge estimator."""

import math

import numpy as np
import pytest

from hrc.world.floor_camera import FloorCamera, FloorCameraConfig
from navstack.errors import ConfigError
from navstack.geometry import Pose2D
from navstack.sensing.belt_edge import (
    BeltEdgeConfig,
    BeltEdgeEstimator,
    EdgeDetectorConfig,
    ImageLine,
    canonical_line,
    detect_edge_lines,
    expected_image_angle,
    image_line_to_world,
    line_angle_difference,
)
from navstack.sensing.camera import CameraModel
from navstack.surface import Belt, SpeedSchedule, Surface

BELT = Belt(Pose2D(0.2, -0.1, 0.25), 1.2, SpeedSchedule.constant(0.0789))
TOLERANCE = math.radians(10.0)


@pytest.fixture(scope="module")
def camera() -> FloorCamera:
    return FloorCamera(FloorCameraConfig(), Surface((BELT,)), np.random.default_rng(3))


def _pose_at(x_b: float, y_b: float, theta: float, belt: Belt = BELT) -> Pose2D:
    x, y = belt.frame_w.transform([x_b, y_b])
    return Pose2D(float(x), float(y), theta)


def _lateral_and_angle_error(line: ImageLine, model: CameraModel, pose: Pose2D,
                             true_y_b: float) -> tuple[float, float]:
    """(|y_B error| of the detected line at the camera in mm, |orientation error| in deg)."""
    point_w, direction_w = image_line_to_world(line, model, pose)
    y_b = BELT.to_belt_frame(point_w)[1]
    normal = np.array([-BELT.direction_w[1], BELT.direction_w[0]])
    return 1000 * abs(y_b - true_y_b), math.degrees(abs(math.asin(direction_w @ normal)))


def test_camera_model_axes_and_line_conventions():
    model = CameraModel(64, 0.2)
    assert model.m_per_px == pytest.approx(0.003125)
    # +x_C (forward) is up in the image (-v), +y_C (left) is left (-u)
    assert model.camera_vector_to_pixel([0.003125, 0.0]) == pytest.approx([0.0, -1.0])
    assert model.camera_vector_to_pixel([0.0, 0.003125]) == pytest.approx([-1.0, 0.0])
    flipped = canonical_line(math.radians(100.0), 5.0, 1)
    assert math.degrees(flipped.angle_rad) == pytest.approx(-80.0)
    assert flipped.offset_px == pytest.approx(-5.0)
    assert math.degrees(line_angle_difference(math.radians(89), math.radians(-89))) == (
        pytest.approx(-2.0))
    # a belt along x_W seen by a camera at heading 0 runs vertically in the image (along v)
    angle = expected_image_angle([1.0, 0.0], Pose2D(), model)
    assert abs(line_angle_difference(angle, math.pi / 2)) < 1e-12


def test_detected_edges_are_within_a_millimetre_and_half_a_degree(camera):
    rng = np.random.default_rng(11)
    position_mm, angle_deg, missed = [], [], 0
    for k in range(40):
        true_y = BELT.width_m if k % 2 else 0.0                      # beta, alpha
        pose = _pose_at(rng.uniform(-3.0, 3.0), true_y + rng.uniform(-0.07, 0.07),
                        rng.uniform(-math.pi, math.pi))
        image = camera.render(pose, rng.uniform(0.0, 100.0))
        lines = detect_edge_lines(image, expected_image_angle(BELT.direction_w, pose,
                                                              camera.camera), TOLERANCE)
        if not lines:
            missed += 1
            continue
        assert len(lines) == 1                                       # duplicates merged
        error_mm, error_deg = _lateral_and_angle_error(lines[0], camera.camera, pose, true_y)
        position_mm.append(error_mm)
        angle_deg.append(error_deg)
    assert missed == 0
    assert np.median(position_mm) < 0.5 and max(position_mm) < 2.0   # mm, pixel = 3.1 mm
    assert np.median(angle_deg) < 0.3 and max(angle_deg) < 1.0       # deg


def test_no_line_on_plain_floor_or_inside_the_belt(camera):
    rng = np.random.default_rng(12)
    for k in range(20):
        y_b = rng.uniform(-0.8, -0.12) if k % 2 else rng.uniform(0.12, BELT.width_m - 0.12)
        pose = _pose_at(rng.uniform(-3.0, 3.0), y_b, rng.uniform(-math.pi, math.pi))
        image = camera.render(pose, rng.uniform(0.0, 100.0))
        expected = expected_image_angle(BELT.direction_w, pose, camera.camera)
        assert detect_edge_lines(image, expected, TOLERANCE) == []


def test_slat_seams_across_the_travel_are_found_but_rejected_by_the_gate(camera):
    rng = np.random.default_rng(15)
    seen = 0
    for _ in range(10):
        pose = _pose_at(rng.uniform(-3.0, 3.0), rng.uniform(0.12, 1.08),
                        rng.uniform(-math.pi, math.pi))
        image = camera.render(pose, rng.uniform(0.0, 100.0))
        expected = expected_image_angle(BELT.direction_w, pose, camera.camera)
        seen += bool(detect_edge_lines(image, expected + math.pi / 2, TOLERANCE))
        assert detect_edge_lines(image, expected, TOLERANCE) == []
    assert seen >= 3                                     # the seams are lines, often found


def test_edge_at_the_wrong_orientation_is_rejected(camera):
    pose = _pose_at(1.0, 0.03, 1.0)
    image = camera.render(pose, 0.0)
    true_angle = expected_image_angle(BELT.direction_w, pose, camera.camera)
    assert len(detect_edge_lines(image, true_angle, TOLERANCE)) == 1
    assert detect_edge_lines(image, true_angle + math.radians(30.0), TOLERANCE) == []
    assert detect_edge_lines(image, true_angle - math.radians(15.0), TOLERANCE) == []


def test_detector_config_is_strict():
    with pytest.raises(ConfigError, match="canny_low"):
        EdgeDetectorConfig(canny_low=200.0, canny_high=100.0)
    with pytest.raises(ConfigError, match="map_sigma_m"):
        BeltEdgeConfig(map_sigma_m=0.0)


def _shifted_map(alpha_error_m: float, beta_error_m: float) -> Belt:
    """The static map's belt: edges off the truth by the given errors along y_B."""
    frame = BELT.frame_w.compose(Pose2D(0.0, -alpha_error_m, 0.0))
    return Belt(frame, BELT.width_m + alpha_error_m - beta_error_m, BELT.speed)


def test_estimator_converges_from_a_5_cm_map_error_in_one_update(camera):
    belt_map = _shifted_map(0.05, -0.05)
    estimator = BeltEdgeEstimator(belt_map)
    rng = np.random.default_rng(13)
    sigma_xy, sigma_theta = 0.002, 0.002                 # the pose estimate's uncertainty
    cov = np.diag([sigma_xy ** 2, sigma_xy ** 2, sigma_theta ** 2])
    for k, true_y in enumerate((0.0, BELT.width_m)):
        true_pose = _pose_at(0.5 + k, true_y + 0.03, 0.7 + k)
        estimate = Pose2D(true_pose.x + rng.normal(0, sigma_xy),
                          true_pose.y + rng.normal(0, sigma_xy),
                          true_pose.theta + rng.normal(0, sigma_theta))
        updates = estimator.observe(camera.render(true_pose, 5.0), camera.camera, estimate, cov)
        assert [u.edge for u in updates] == [("alpha", "beta")[k]]
        assert abs(updates[0].innovation_m) == pytest.approx(0.05, abs=0.01)
    truth_in_map = belt_map.to_belt_frame(np.array(BELT.edge_lines_w()[0][0]))[1]
    errors_m = np.abs(estimator.offset_y_m - [truth_in_map, truth_in_map + BELT.width_m])
    assert errors_m.max() < 0.01                          # m, from 0.05
    assert np.all(estimator.sigma_m < 0.005)
    assert estimator.update_count.tolist() == [1, 1]
    belt = estimator.estimated_belt()
    assert abs(belt.width_m - BELT.width_m) < 0.01
    assert np.linalg.norm(belt.frame_w.position - BELT.frame_w.position) < 0.01


def test_estimator_averages_several_noisy_updates():
    model = CameraModel()
    belt_map = _shifted_map(0.05, 0.0)
    estimator = BeltEdgeEstimator(belt_map, BeltEdgeConfig(line_sigma_px=2.0))
    rng = np.random.default_rng(14)
    sigma_xy = 0.004
    cov = np.diag([sigma_xy ** 2, sigma_xy ** 2, 0.003 ** 2])
    truth = 0.05                                          # true alpha in the map's y_B
    for _ in range(8):
        # the camera is over the true edge, so the edge runs through the image centre; the
        # line carries pixel noise and the estimated camera pose carries pose noise
        true_pose = Pose2D(*belt_map.frame_w.transform([rng.uniform(-1, 1), truth]),
                           belt_map.frame_w.theta + 0.3)
        estimate = Pose2D(true_pose.x + rng.normal(0.0, sigma_xy),
                          true_pose.y + rng.normal(0.0, sigma_xy), true_pose.theta)
        angle = expected_image_angle(belt_map.direction_w, true_pose, model)
        line = ImageLine(angle, rng.normal(0.0, 2.0), 50)
        assert estimator.update_from_image(line, model, estimate, cov) is not None
    assert abs(estimator.offset_y_m[0] - truth) < 0.005   # m
    assert estimator.sigma_m[0] < 0.003
    assert estimator.offset_y_m[1] == belt_map.width_m    # beta untouched


def test_line_far_from_both_edges_or_misaligned_is_not_fused():
    model = CameraModel()
    estimator = BeltEdgeEstimator(BELT)
    middle = _pose_at(0.0, 0.6, 0.0)                      # a seam-like line mid-belt
    angle = expected_image_angle(BELT.direction_w, middle, model)
    assert estimator.update_from_image(ImageLine(angle, 0.0, 50), model, middle) is None
    at_alpha = _pose_at(0.0, 0.0, 0.0)
    skewed = ImageLine(angle + math.radians(20.0), 0.0, 50)
    assert estimator.update_from_image(skewed, model, at_alpha) is None
    assert estimator.update_count.tolist() == [0, 0]
    assert estimator.sigma_m == pytest.approx([0.05, 0.05])


@pytest.mark.parametrize("sigma_m, pose_sigma", [(0.05, 0.0), (0.004, 0.0), (0.004, 0.003)])
def test_a_frame_that_could_not_update_the_edges_never_does(sigma_m, pose_sigma):
    """Brute force: every line inside the image at every camera pose across the belt; where
    ``could_update`` says no, none passes a gate; where one passes, it said yes."""
    model = CameraModel()
    config = BeltEdgeConfig(map_sigma_m=sigma_m)
    cov = np.diag([pose_sigma ** 2, pose_sigma ** 2, pose_sigma ** 2])
    half_diagonal_px = model.image_px / math.sqrt(2.0)
    said_no = 0
    for y_b in np.linspace(-0.7, BELT.width_m + 0.7, 141):
        for theta in (0.0, 0.9):
            pose = _pose_at(0.3, y_b, BELT.frame_w.theta + theta)
            estimator = BeltEdgeEstimator(BELT, config)
            possible = estimator.could_update(model, pose, pose_sigma ** 2)
            said_no += not possible
            angle = expected_image_angle(BELT.direction_w, pose, model)
            for d_angle in np.radians([-9.0, 0.0, 9.0]):
                for offset_px in np.linspace(-half_diagonal_px, half_diagonal_px, 25):
                    line = ImageLine(angle + d_angle, offset_px, 50)
                    fused = BeltEdgeEstimator(BELT, config).update_from_image(line, model, pose,
                                                                               cov)
                    assert possible or fused is None, (y_b, theta, offset_px)
    assert said_no > 80           # of 282 poses: it does skip those away from the edges


def test_could_update_is_false_far_inside_the_belt_and_true_over_an_edge():
    model = CameraModel()
    estimator = BeltEdgeEstimator(BELT, BeltEdgeConfig(map_sigma_m=0.004))
    assert estimator.could_update(model, _pose_at(1.0, 0.0, 0.3))
    assert estimator.could_update(model, _pose_at(1.0, BELT.width_m + 0.1, 0.3))
    assert not estimator.could_update(model, _pose_at(1.0, 0.6, 0.3))
    assert not estimator.could_update(model, _pose_at(1.0, -0.5, 0.3))
