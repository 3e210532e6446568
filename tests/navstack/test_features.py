"""Split-and-merge lines and corners from simulated S300 scans: accuracy against the known
geometry, line counts (no spurious splits at 1 cm noise), and consistent covariances (NEES)."""

import itertools
import math

import numpy as np
import pytest

from hrc.world.laser import LaserScannerSim, polygon_segments, rectangle_segments
from navstack.errors import ConfigError
from navstack.features import (
    FeatureConfig,
    LineFeature,
    _crossover,
    clusters,
    extract_features,
    find_corners,
    fit_line,
    intersect,
    line_covariance,
    segment_clusters,
    split,
)
from navstack.geometry import Pose2D, wrap_angle
from navstack.sensing.laser import LaserConfig, LaserScan

LASER = LaserConfig()                       # 1 cm range noise, 0.5 % dropouts
FEATURES = FeatureConfig()
TRIALS = 150
CAR = Pose2D(3.5, 2.5, 0.15)                # a 4.5 x 1.8 m car, seen end-on and from the side

# name: (segments in W, robot pose in W, true corners in W)
SCENES = {
    "room corner": (np.array([[[4.0, -3.0], [4.0, 5.0]], [[-5.0, 3.0], [4.0, 3.0]]]),
                    Pose2D(0.0, 0.0, 0.6), [(4.0, 3.0)]),
    "L-shaped wall": (np.concatenate([polygon_segments([[6.0, 2.0], [3.0, 2.0], [3.0, 5.0]],
                                                       closed=False),
                                      [[[-2.0, 8.0], [12.0, 8.0]]]]),
                      Pose2D(0.0, 0.0, 0.3), [(3.0, 2.0)]),
    "car": (rectangle_segments(CAR, 4.5, 1.8), Pose2D(0.0, 0.0, 0.0),
            [tuple(CAR.transform([-2.25, -0.9]))]),
}
EXPECTED_LINES = {"room corner": 2, "L-shaped wall": 3, "car": 2}


def _line_in_r(segment_w: np.ndarray, pose_w: Pose2D) -> tuple[float, float]:
    """(alpha, rho) in R of the infinite line through a segment given in W."""
    p, q = pose_w.inverse_transform(segment_w)
    d = q - p
    n = np.array([-d[1], d[0]]) / math.hypot(*d)
    if n @ p < 0:
        n = -n
    return math.atan2(n[1], n[0]), float(n @ p)


def _match(line: LineFeature, truths: list[tuple[float, float]]) -> tuple[int, np.ndarray]:
    errors = [np.array([wrap_angle(line.alpha_rad - a), line.rho_m - r]) for a, r in truths]
    k = int(np.argmin([abs(e[0]) + abs(e[1]) for e in errors]))
    return k, errors[k]


def _offset_at_midpoint(line: LineFeature, truth: tuple[float, float]) -> float:
    """Distance (m) of the true line from the fitted one at the fitted segment's midpoint."""
    mid = line.endpoints_r.mean(axis=0)
    mid_on_truth = mid - (mid @ [math.cos(truth[0]), math.sin(truth[0])] - truth[1]) * np.array(
        [math.cos(truth[0]), math.sin(truth[0])])
    return abs(float(mid_on_truth @ line.normal_r) - line.rho_m)


@pytest.fixture(scope="module", params=sorted(SCENES))
def trials(request):
    """TRIALS noisy scans of one scene by scanner 0, with the features and the ground truth."""
    segments, pose, corners = SCENES[request.param]
    sim = LaserScannerSim(LASER, np.random.default_rng(2024))
    truths = [_line_in_r(s, pose) for s in segments]
    corners_r = [pose.inverse_transform(c) for c in corners]
    runs = [extract_features(sim.scan(0, pose, 0.04 * k, segments), sim.mounts[0], FEATURES)
            for k in range(TRIALS)]
    return request.param, truths, corners_r, runs


def test_line_and_corner_counts_have_no_spurious_splits(trials):
    name, _, corners_r, runs = trials
    assert {len(f.lines) for f in runs} == {EXPECTED_LINES[name]}
    assert {len(f.corners) for f in runs} == {len(corners_r)}


def test_lines_are_accurate_to_the_noise(trials):
    _, truths, _, runs = trials
    worst_alpha, worst_offset, worst_sigmas = 0.0, 0.0, 0.0
    for features in runs:
        for line in features.lines:
            k, error = _match(line, truths)
            worst_alpha = max(worst_alpha, abs(error[0]))
            worst_offset = max(worst_offset, _offset_at_midpoint(line, truths[k]))
            worst_sigmas = max(worst_sigmas, *(np.abs(error) / np.sqrt(np.diag(line.cov))))
    assert math.degrees(worst_alpha) < 0.5
    assert worst_offset < 0.005                     # 5 mm where the wall was seen
    assert worst_sigmas < 5.0                       # alpha and rho each within 5 sigma


def test_corner_is_within_a_centimetre(trials):
    _, _, corners_r, runs = trials
    errors = [np.linalg.norm(c.point_r - corners_r[0]) for f in runs for c in f.corners]
    assert len(errors) == TRIALS and max(errors) < 0.01
    for features in runs[:5]:
        corner = features.corners[0]
        assert abs(math.degrees(corner.angle_rad) - 90.0) < 1.0
        i, j = corner.lines
        assert i < j < len(features.lines)


def test_covariances_are_consistent_nees(trials):
    _, truths, corners_r, runs = trials
    line_nees = []
    for features in runs:
        for line in features.lines:
            _, error = _match(line, truths)
            line_nees.append(error @ np.linalg.solve(line.cov, error))
    corner_nees = [(c.point_r - corners_r[0]) @ np.linalg.solve(c.cov, c.point_r - corners_r[0])
                   for f in runs for c in f.corners]
    assert 1.5 < np.mean(line_nees) < 2.6           # chi-square, 2 dof
    assert 1.5 < np.mean(corner_nees) < 2.6


def test_both_scanners_agree_on_a_wall_in_r():
    room = polygon_segments([[-5.0, -4.0], [5.0, -4.0], [5.0, 4.0], [-5.0, 4.0]])
    sim = LaserScannerSim(LASER, np.random.default_rng(5))
    seen = [extract_features(s, sim.mounts[s.scanner], FEATURES).lines
            for s in sim.scan_all(Pose2D(), 0.0, room)]
    front = [next(li for li in lines if abs(li.alpha_rad) < 0.1) for lines in seen]
    difference = np.array([front[0].alpha_rad - front[1].alpha_rad,
                           front[0].rho_m - front[1].rho_m])
    assert difference @ np.linalg.solve(front[0].cov + front[1].cov, difference) < 13.8
    assert abs(front[0].rho_m - 5.0) < 0.005 and abs(front[1].rho_m - 5.0) < 0.005


def test_far_corners_of_a_hall_are_found_in_every_scan():
    # 24 x 14 m: corners 8-14 m away, where the points are 0.1-0.3 m apart along the walls
    hall = polygon_segments([[-12.0, -7.0], [12.0, -7.0], [12.0, 7.0], [-12.0, 7.0]])
    pose = Pose2D(0.0, 0.0, 0.2)
    sim = LaserScannerSim(LASER, np.random.default_rng(8))
    errors = []
    for k in range(30):
        for scan in sim.scan_all(pose, 0.04 * k, hall):
            features = extract_features(scan, sim.mounts[scan.scanner], FEATURES)
            assert (len(features.lines), len(features.corners)) == (4, 3)
            corners_w = pose.transform(np.array([c.point_r for c in features.corners]))
            errors.append(np.max(np.abs(np.abs(corners_w) - [12.0, 7.0])))
    assert max(errors) < 0.02


def test_fit_line_is_exact_on_noise_free_points():
    s = np.linspace(-1.0, 2.0, 20)
    alpha, rho = 2.5, 1.7
    n, t = np.array([math.cos(alpha), math.sin(alpha)]), np.array([-math.sin(alpha),
                                                                   math.cos(alpha)])
    points = rho * n + s[:, None] * t
    assert fit_line(points) == pytest.approx((alpha, rho), abs=1e-12)
    assert fit_line(points[::-1]) == pytest.approx((alpha, rho), abs=1e-12)


def test_line_covariance_reduces_to_the_isotropic_formula():
    # beams along the normal: the whole range noise is perpendicular to the line
    s = np.linspace(1.0, 3.0, 50)
    points = np.stack([np.full_like(s, 2.0), s], axis=1)    # x = 2: alpha 0, rho 2
    dirs = np.tile([1.0, 0.0], (50, 1))
    cov = line_covariance(points, dirs, 0.0, 0.01)
    s_ss = float(((s - s.mean()) ** 2).sum())
    var_alpha = 1e-4 / s_ss
    expected = [[var_alpha, s.mean() * var_alpha],
                [s.mean() * var_alpha, 1e-4 / 50 + s.mean() ** 2 * var_alpha]]
    np.testing.assert_allclose(cov, expected, rtol=1e-12)


def test_split_and_merge_find_the_vertices_of_a_polyline():
    vertices = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.5], [4.0, 2.5]])
    points = np.concatenate([np.linspace(vertices[i], vertices[i + 1], 30, endpoint=False)
                             for i in range(3)] + [vertices[-1:]])
    assert split(points, 0.02) == [(0, 30), (30, 60), (60, 90)]
    # merged and refined: each vertex (on both lines) goes to one of them only
    runs = segment_clusters(points, [(0, 90)], 0.02)
    assert len(runs) == 3 and runs[0][0] == 0 and runs[-1][1] == 90
    for (_, end), (start, _), vertex in zip(runs, runs[1:], (30, 60), strict=False):
        assert start == end + 1 and end in (vertex - 1, vertex)


def test_clusters_bridge_short_dropout_gaps_and_break_at_jumps():
    ranges = np.full(100, 3.0)
    ranges[20:22] = np.nan                    # 2 missing beams: bridged
    ranges[50:53] = np.nan                    # 3 missing beams: a break
    ranges[80:] = 5.0                         # a jump of 2 m: a break
    angles = np.radians(0.5) * np.arange(100)
    points = ranges[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    parts = clusters(ranges, math.radians(0.5), points, FEATURES)
    assert [(p[0], p[-1]) for p in parts] == [(0, 49), (53, 79), (80, 99)]


def test_corner_angle_gate_and_short_segments():
    def line(alpha, rho, ends):
        return LineFeature(alpha, rho, np.eye(2) * 1e-6, np.array(ends, float), 50)

    wall = line(math.pi / 2, 1.0, [[0.0, 1.0], [3.0, 1.0]])
    # a leg leaving the wall's first endpoint at 45 deg
    leg_end = np.array([0.0, 1.0]) + 2.0 * np.array([math.cos(math.radians(45.0)),
                                                     math.sin(math.radians(45.0))])
    a = math.radians(135.0)
    slanted = line(a, float(np.array([math.cos(a), math.sin(a)]) @ [0.0, 1.0]),
                   [[0.0, 1.0], leg_end])
    assert find_corners([wall, slanted], FEATURES) == ()
    wide = FeatureConfig(corner_min_angle_deg=30.0)
    (corner,) = find_corners([wall, slanted], wide)
    np.testing.assert_allclose(corner.point_r, [0.0, 1.0], atol=1e-12)
    assert math.degrees(corner.angle_rad) == pytest.approx(45.0)
    # the same leg starting 0.5 m beyond the wall's end: the lines cross, but no corner
    shifted = line(a, slanted.rho_m + 0.5 * math.sin(a - math.pi / 2),
                   slanted.endpoints_r - [0.5, 0.0])
    assert find_corners([wall, shifted], wide) == ()
    with pytest.raises(ConfigError, match="corner_min_angle_deg"):
        FeatureConfig(corner_min_angle_deg=100.0, corner_max_angle_deg=80.0)
    # a 20 cm box gives no lines (shorter than min_length_m)
    sim = LaserScannerSim(LASER, np.random.default_rng(1))
    scan = sim.scan(0, Pose2D(), 0.0, rectangle_segments(Pose2D(1.5, 1.0, 0.3), 0.2, 0.2))
    assert extract_features(scan, sim.mounts[0]).lines == ()


def test_empty_scan_has_no_features():
    for returns in (0, 1, 2):                 # no return at all, or too few for a line
        ranges = np.full(401, np.nan)
        ranges[200:200 + returns] = 3.0
        scan = LaserScan(0.0, 0, -2.0, 0.01, ranges, 29.5)
        features = extract_features(scan, LASER.laser_mounts[0])
        assert features.lines == () and features.corners == ()
        parts = clusters(ranges, 0.01, scan.points_r(LASER.laser_mounts[0]), FEATURES)
        assert [len(p) for p in parts] == ([returns] if returns else [])


def test_refine_breaks_leaves_a_three_point_union_alone():
    # split into two 2-point runs sharing their middle point: no refined break keeps >= 2
    # points on each side
    points = np.array([[0.0, 1.0], [0.5, 1.0], [0.5, 1.5]])
    assert segment_clusters(points, [(0, 2)], 0.05) == [(0, 1), (1, 2)]


def _polyline(rng: np.random.Generator, legs: int) -> np.ndarray:
    """Noisy points along a random polyline of a few legs (corners and shallow bends)."""
    vertices = np.cumsum(rng.uniform(-1.5, 1.5, size=(legs + 1, 2)), axis=0)
    points = np.concatenate([np.linspace(vertices[i], vertices[i + 1], rng.integers(4, 40),
                                         endpoint=False) for i in range(legs)])
    return points + rng.normal(0.0, 0.01, points.shape)


def test_clusters_are_segmented_together_as_one_by_one():
    rng = np.random.default_rng(3)
    for _ in range(40):
        parts = [_polyline(rng, int(rng.integers(1, 5))) for _ in range(int(rng.integers(1, 6)))]
        points = np.concatenate(parts)
        bounds = np.cumsum([0, *map(len, parts)])
        together = segment_clusters(points, [(a, b - 1) for a, b in itertools.pairwise(bounds)],
                                    0.05)
        one_by_one = [(a + s, a + e) for a, b in itertools.pairwise(bounds)
                      for s, e in segment_clusters(points[a:b], [(0, b - a - 1)], 0.05)]
        assert together == one_by_one


def _end_point_fit(points: np.ndarray, threshold_m: float) -> list[tuple[int, int]]:
    """The iterative end-point fit written out plainly, one run at a time."""
    runs, stack = [], [(0, len(points) - 1)]
    while stack:
        start, end = stack.pop()
        if end - start >= 2:
            rel = points[start:end + 1] - points[start]
            chord = rel[-1]
            dist = np.abs(rel[:, 0] * chord[1] - rel[:, 1] * chord[0]) / math.hypot(*chord)
            k = int(dist[1:-1].argmax()) + 1
            if dist[k] > threshold_m:
                stack += [(start + k, end), (start, start + k)]
                continue
        runs.append((start, end))
    return runs


def test_split_is_the_iterative_end_point_fit():
    rng = np.random.default_rng(6)
    for _ in range(60):
        points = _polyline(rng, int(rng.integers(1, 6)))
        assert split(points, 0.05) == _end_point_fit(points, 0.05)


def test_line_covariance_is_the_sum_over_the_points():
    rng = np.random.default_rng(5)
    s = np.sort(rng.uniform(-2.0, 3.0, 30))
    alpha = 0.7
    n, t = np.array([math.cos(alpha), math.sin(alpha)]), np.array([-math.sin(alpha),
                                                                   math.cos(alpha)])
    points = 4.0 * n + s[:, None] * t
    beams = rng.uniform(-1.0, 1.0, size=(30, 2))
    dirs = beams / np.linalg.norm(beams, axis=1)[:, None]
    along = points @ t
    a = -(along - along.mean()) / ((along - along.mean()) ** 2).sum()
    b = 1.0 / len(along) + along.mean() * a
    w = (0.01 * (dirs @ n)) ** 2
    expected = np.einsum("i,ki,li->kl", w, np.array([a, b]), np.array([a, b]))
    np.testing.assert_allclose(line_covariance(points, dirs, alpha, 0.01), expected, rtol=1e-12)


def test_corner_covariance_is_j_c_jt():
    first = LineFeature(0.3, 2.0, np.array([[2e-6, 3e-7], [3e-7, 4e-6]]), np.zeros((2, 2)), 20)
    second = LineFeature(1.9, 1.5, np.array([[5e-6, -1e-6], [-1e-6, 9e-6]]), np.zeros((2, 2)), 20)
    point, cov = intersect(first, second)
    A = np.array([[math.cos(a), math.sin(a)] for a in (first.alpha_rad, second.alpha_rad)])
    np.testing.assert_allclose(A @ point, [first.rho_m, second.rho_m], rtol=1e-14)
    A_inv = np.linalg.inv(A)
    along = [point @ [-math.sin(a), math.cos(a)] for a in (first.alpha_rad, second.alpha_rad)]
    J = A_inv[:, [0, 0, 1, 1]] * np.array([-along[0], 1.0, -along[1], 1.0])
    C = np.zeros((4, 4))
    C[:2, :2], C[2:, 2:] = first.cov, second.cov
    np.testing.assert_allclose(cov, J @ C @ J.T, rtol=1e-12)


def _crossover_costs(union: np.ndarray, line_a, line_b) -> np.ndarray:
    """The crossover cost of each last point k of A, written with numpy arrays."""
    d_a = (union @ [math.cos(line_a[0]), math.sin(line_a[0])] - line_a[1]) ** 2
    d_b = (union @ [math.cos(line_b[0]), math.sin(line_b[0])] - line_b[1]) ** 2
    return d_a.cumsum() + (d_b.sum() - d_b.cumsum())


def test_crossover_minimises_the_squared_residuals():
    rng = np.random.default_rng(8)
    for _ in range(300):
        points = _polyline(rng, 2)
        end = int(rng.integers(4, len(points)))
        start = int(rng.integers(0, end - 3))
        middle = (start + end) // 2
        line_a, line_b = fit_line(points[start:middle + 1]), fit_line(points[middle:end + 1])
        k = _crossover(points[start:end + 1], line_a, line_b)
        cost = _crossover_costs(points[start:end + 1], line_a, line_b)
        assert 1 <= k <= end - start - 2                # A and B keep >= 2 points each
        assert cost[k] <= cost[1:end - start - 1].min() + 1e-12
