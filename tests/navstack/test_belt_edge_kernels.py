"""The compiled loops of belt-edge detection against plain references: OpenCV's Hough
transform (the same lines, exactly), an eigen-decomposition for the sub-pixel fit, and the
matrix form of the measurement."""

import math

import cv2
import numpy as np
import pytest

from navstack.geometry import Pose2D
from navstack.sensing.belt_edge import (
    BeltEdgeConfig,
    BeltEdgeEstimator,
    EdgeDetectorConfig,
    ImageLine,
    _hough_bins,
    _hough_lines,
    _principal_axis_fit,
    canonical_line,
    image_line_to_world,
    line_angle_difference,
)
from navstack.sensing.camera import CameraModel
from navstack.surface import Belt, SpeedSchedule

THETA = math.radians(1.0)


def _edge_image(rng: np.random.Generator, size: int = 64) -> np.ndarray:
    """A binary edge image: a few straight lines and scattered edge pixels."""
    edges = np.zeros((size, size), np.uint8)
    centre = 0.5 * (size - 1)
    for _ in range(rng.integers(1, 4)):
        angle, offset = rng.uniform(0.0, math.pi), rng.uniform(-0.45, 0.45) * size
        for t in np.linspace(-size, size, 5 * size):
            u = round(centre - offset * math.sin(angle) + t * math.cos(angle))
            v = round(centre + offset * math.cos(angle) + t * math.sin(angle))
            if 0 <= u < size and 0 <= v < size:
                edges[v, u] = 255
    edges[rng.random((size, size)) < 0.02] = 255
    return edges


def _opencv_lines(edges: np.ndarray, threshold: int) -> np.ndarray:
    found = cv2.HoughLinesWithAccumulator(edges, 1.0, THETA, threshold)
    return np.zeros((0, 3), np.float32) if found is None else found.reshape(-1, 3)


@pytest.mark.parametrize("seed", range(6))
def test_hough_kernel_finds_opencvs_lines_exactly(seed):
    """All angle bins wanted: the same (rho, theta, votes), in the same order; some wanted:
    OpenCV's lines in those bins, still in its order (local maxima see the bins next door)."""
    rng = np.random.default_rng(seed)
    n_angles = round(math.pi / np.float32(THETA))
    for _ in range(25):
        edges = _edge_image(rng, int(rng.choice([32, 64])))
        threshold = int(rng.integers(8, 30))
        reference = _opencv_lines(edges, threshold)
        everything = np.ones(n_angles, bool)
        assert np.array_equal(_hough_lines(edges, 1.0, THETA, threshold, everything), reference)
        wanted = np.zeros(n_angles, bool)
        centre, half = int(rng.integers(n_angles)), int(rng.integers(3, 30))
        wanted[np.arange(centre - half, centre + half + 1) % n_angles] = True
        in_bins = wanted[np.rint(reference[:, 1] / np.float32(THETA)).astype(int)]
        assert np.array_equal(_hough_lines(edges, 1.0, THETA, threshold, wanted),
                              reference[in_bins])


def test_hough_bins_hold_every_angle_within_the_gate():
    config = EdgeDetectorConfig()
    for expected in np.linspace(-math.pi / 2, math.pi / 2, 37):
        wanted = _hough_bins(config, expected, math.radians(10.0))
        assert len(wanted) == 180
        for n in range(180):
            angle = n * float(np.float32(THETA)) - 0.5 * math.pi
            if abs(line_angle_difference(angle, expected)) <= math.radians(10.0):
                assert wanted[n]
        assert wanted.sum() <= 23                 # the gate and one bin each side


def _reference_fit(grad_u, grad_v, size, centre, line, band):
    """The weighted principal-axis fit written with numpy arrays and eigh."""
    v, u = np.mgrid[0:size, 0:size]
    uv = np.stack([u.ravel(), v.ravel()], axis=-1).astype(float)
    n = line.normal_px
    near = np.abs((uv - centre) @ n - line.offset_px) <= band
    weight = (grad_u[near] * n[0] + grad_v[near] * n[1]) ** 2
    mean = weight @ uv[near] / weight.sum()
    centred = uv[near] - mean
    eigenvalues, eigenvectors = np.linalg.eigh((centred * weight[:, None]).T @ centred)
    du, dv = eigenvectors[:, int(np.argmax(eigenvalues))]
    return mean, math.atan2(dv, du)


@pytest.mark.parametrize("seed", range(4))
def test_principal_axis_fit_matches_the_eigenvector_of_the_scatter(seed):
    rng = np.random.default_rng(seed)
    size, centre = 64, 31.5
    for _ in range(20):
        grey = cv2.GaussianBlur((rng.random((size, size)) * 255).astype(np.float32), (0, 0), 2)
        grad_u = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3).ravel()
        grad_v = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3).ravel()
        line = ImageLine(rng.uniform(-math.pi / 2, math.pi / 2), rng.uniform(-20, 20), 30)
        n_u, n_v = line.normal_px.tolist()
        ok, mean_u, mean_v, angle = _principal_axis_fit(grad_u, grad_v, size, centre, n_u, n_v,
                                                         line.offset_px, 3.0)
        mean, reference_angle = _reference_fit(grad_u, grad_v, size, centre, line, 3.0)
        assert ok
        assert [mean_u, mean_v] == pytest.approx(mean, abs=1e-9)
        assert line_angle_difference(angle, reference_angle) == pytest.approx(0.0, abs=1e-9)


def test_principal_axis_fit_needs_three_weighted_pixels():
    flat = np.zeros(64 * 64, np.float32)
    assert not _principal_axis_fit(flat, flat, 64, 31.5, 0.0, 1.0, 0.0, 3.0)[0]


def test_measurement_matches_the_matrix_form():
    """z = n_B . (p - o_B), angle error asin(d . n_B), R = (sigma s)^2 + J Sigma J^T."""
    belt = Belt(Pose2D(0.2, -0.1, 0.25), 1.2, SpeedSchedule.constant(0.0789))
    estimator = BeltEdgeEstimator(belt, BeltEdgeConfig())
    model = CameraModel()
    rng = np.random.default_rng(5)
    for _ in range(50):
        pose = Pose2D(*rng.uniform(-1.0, 1.0, 2), rng.uniform(-math.pi, math.pi))
        line = canonical_line(rng.uniform(-math.pi, math.pi), rng.uniform(-30, 30), 40)
        a = rng.normal(size=(3, 3)) * 1e-3
        cov = a @ a.T
        z, r, angle_error = estimator.measure(line, model, pose, cov)
        point, direction = image_line_to_world(line, model, pose)
        n = estimator.normal_w
        q = point - pose.position
        jacobian = np.array([n[0], n[1], n @ [-q[1], q[0]]])
        assert z == pytest.approx(n @ (point - belt.frame_w.position), abs=1e-12)
        assert angle_error == pytest.approx(math.asin(np.clip(direction @ n, -1, 1)), abs=1e-12)
        assert r == pytest.approx((0.5 * model.m_per_px) ** 2 + jacobian @ cov @ jacobian,
                                  rel=1e-12)
