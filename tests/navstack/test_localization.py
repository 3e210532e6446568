"""The belt EKF on synthetic features with known answers."""

import math

import numpy as np
import pytest
from scipy import stats

from hrc.world.laser import LaserScannerSim
from navstack.features import FeatureConfig, feature_arrays
from navstack.geometry import Pose2D, Twist2D, rotate, wrap_angle
from navstack.localization import BeltEkf, EkfConfig, canonical_line, lines_of_segments
from navstack.map import CarLine, FeatureSet, Segment, StaticMap
from navstack.sensing.laser import LaserConfig
from navstack.surface import Belt, SpeedSchedule

ROOM = FeatureSet(
    segments=(Segment((-6.0, -5.0), (6.0, -5.0)), Segment((6.0, -5.0), (6.0, 5.0)),
              Segment((-6.0, -5.0), (-6.0, 5.0))),
    corners=((-6.0, -5.0), (6.0, -5.0)))
BELT = Belt(Pose2D(-50.0, 0.0, 0.0), 2.0, SpeedSchedule.constant(0.1))
CAR_BOX = FeatureSet(
    segments=(Segment((-2.25, -0.9), (2.25, -0.9)), Segment((2.25, -0.9), (2.25, 0.9))),
    corners=((-2.25, -0.9), (2.25, -0.9)))
CARS = CarLine(BELT, 4.5, 1.8, 6.0, first_car_x_b_m=50.0, lateral_y_b_m=1.0,
               features_i=CAR_BOX)


def _line_measurement(segment_w, pose, rng, sigma):
    points_r = pose.inverse_transform(segment_w.points)
    normals, rhos = lines_of_segments(points_r[None], np.zeros(2))
    alpha = math.atan2(normals[0, 1], normals[0, 0]) + rng.normal(0, sigma[0])
    return alpha, rhos[0] + rng.normal(0, sigma[1]), np.diag(np.square(sigma)), points_r


def _corner_measurement(corner_w, pose, rng, sigma):
    return pose.inverse_transform(corner_w) + rng.normal(0, sigma, 2), np.eye(2) * sigma**2


def _drive(ekf, static_map, rng, steps=600, dt=0.04, with_cars=True, odom_bias=0.0):
    """Drive along +x at 0.2 m/s past the car line; features every step. Returns errors."""
    truth, p_b = Pose2D(-3.0, -2.0, 0.1), 0.0
    twist = Twist2D(0.2, 0.0, 0.0)
    errors, nees = [], []
    for _ in range(steps):
        truth = Pose2D(truth.x + dt * rotate(twist.linear, truth.theta)[0],
                       truth.y + dt * rotate(twist.linear, truth.theta)[1], truth.theta)
        p_b += dt * 0.1
        noisy = Twist2D(twist.vx + rng.normal(0, 0.01) + odom_bias, twist.vy + rng.normal(0, 0.01),
                        rng.normal(0, 0.002))
        ekf.predict(dt, noisy, 0.1 + rng.normal(0, 0.002), 0.002)
        for segment in static_map.features_w.segments:
            ekf.update_line(*_line_measurement(segment, truth, rng, np.array([0.005, 0.01])))
        for corner in static_map.features_w.corners:
            ekf.update_corner(*_corner_measurement(np.array(corner), truth, rng, 0.01))
        if with_cars:
            for corner in CARS.car_features_w(0, p_b).corners:
                ekf.update_corner(*_corner_measurement(np.array(corner), truth, rng, 0.01))
        error = ekf.x - np.array([truth.x, truth.y, truth.theta, p_b])
        error[2] = wrap_angle(error[2])
        errors.append(error)
        nees.append(ekf.nees(truth, p_b))
    return np.array(errors), np.array(nees)


# the odometry noise _drive draws: 1 cm/s and 2 mrad/s per 40 ms step, as diffusions
MATCHED = EkfConfig(velocity_noise_m2_s=(0.01 * 0.04) ** 2 / 0.04,
                    yaw_rate_noise_rad2_s=(0.002 * 0.04) ** 2 / 0.04, belt_noise_m2_s=1e-12)


def test_straight_drive_with_static_and_car_features_is_accurate_and_consistent():
    rng = np.random.default_rng(3)
    static_map = StaticMap(ROOM, BELT, CARS)
    ekf = BeltEkf(static_map, Pose2D(-3.0, -2.0, 0.1), 0.0,
                  MATCHED)
    errors, nees = _drive(ekf, static_map, rng)
    assert np.sqrt(np.mean(errors[:, 0] ** 2 + errors[:, 1] ** 2)) < 0.01
    assert np.sqrt(np.mean(errors[:, 2] ** 2)) < math.radians(0.5)
    assert np.sqrt(np.mean(errors[:, 3] ** 2)) < 0.01
    sampled = nees[::25]           # ~1 s apart, roughly independent
    low, high = stats.chi2.ppf([0.025, 0.975], 4 * len(sampled)) / len(sampled)
    assert low < sampled.mean() < high


def test_car_features_correct_the_belt_position():
    rng = np.random.default_rng(4)
    static_map = StaticMap(ROOM, BELT, CARS)
    ekf = BeltEkf(static_map, Pose2D(-3.0, -2.0, 0.1), 0.04, EkfConfig())  # p_b 4 cm off
    errors, _ = _drive(ekf, static_map, rng, steps=100)
    assert abs(errors[-1, 3]) < 0.01
    no_cars = BeltEkf(static_map, Pose2D(-3.0, -2.0, 0.1), 0.04, EkfConfig())
    errors_without, _ = _drive(no_cars, static_map, np.random.default_rng(4), steps=100,
                               with_cars=False)
    assert abs(errors_without[-1, 3]) > 0.03     # nothing else can see the belt position


def test_eq2_car_pose_follows_the_estimated_belt_position():
    ekf = BeltEkf(StaticMap(ROOM, BELT, CARS), Pose2D(), 1.5, EkfConfig())
    pose0, pose1 = ekf.car_pose_w(0), ekf.car_pose_w(1)
    assert pose0.x == pytest.approx(-50.0 + 1.5 + 50.0)
    assert pose0.x - pose1.x == pytest.approx(6.0)
    assert pose0.y == pytest.approx(1.0)


def test_features_that_match_nothing_are_not_used():
    ekf = BeltEkf(StaticMap(ROOM, BELT, None), Pose2D(0.0, 0.0, 0.0), 0.0, EkfConfig())
    before = ekf.x.copy()
    far = ekf.update_corner(np.array([1.0, 1.0]), np.eye(2) * 1e-4)   # no corner there
    bogus = ekf.update_line(0.3, 2.0, np.diag([1e-4, 1e-4]), np.array([[2, -1], [2, 1.0]]))
    assert far is None and bogus is None
    assert np.array_equal(ekf.x, before)


def test_canonical_line_has_non_negative_rho():
    assert canonical_line(0.5, -2.0) == pytest.approx((0.5 - math.pi, 2.0))
    assert canonical_line(0.5, 2.0) == pytest.approx((0.5, 2.0))


def test_known_features_associate_with_their_own_map_feature():
    static_map = StaticMap(ROOM, BELT, CARS)
    truth = Pose2D(-3.0, -2.0, 0.1)
    ekf = BeltEkf(static_map, truth, 0.0, EkfConfig())
    rng = np.random.default_rng(5)
    wall = ekf.update_line(*_line_measurement(ROOM.segments[0], truth, rng, np.array([1e-3, 1e-3])))
    assert wall is not None and wall.kind == "line" and not wall.moving
    car_corner = np.array(CARS.car_features_w(0, 0.0).corners[1])
    car = ekf.update_corner(*_corner_measurement(car_corner, truth, rng, 0.005))
    assert car is not None and car.kind == "corner" and car.moving
    room_corner = ekf.update_corner(*_corner_measurement(np.array(ROOM.corners[1]), truth, rng,
                                                         0.005))
    assert room_corner is not None and not room_corner.moving


def _reference_update(x, P, nu, H, R):
    """The textbook update in numpy: K = P H^T S^-1, x + K nu, Joseph form."""
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    I_KH = np.eye(4) - K @ H
    x = x + K @ nu
    x[2] = wrap_angle(x[2])
    return x, I_KH @ P @ I_KH.T + K @ R @ K.T


def _reference_line_match(ekf, alpha_rad, rho_m, cov, endpoints_r):
    """(d^2, moving, nu, H) of the best mapped line by a plain search over the map's segments
    (the static ones, then the nearby cars' at the estimated p_b): the overlap test, the
    innovation and the gate on each, in numpy."""
    alpha, rho = canonical_line(alpha_rad, rho_m)
    x, P, R, u = ekf.x, ekf.P, np.asarray(cov), ekf.belt_direction_w
    ends_w = ekf.pose_w.transform(endpoints_r)
    margin = ekf.config.overlap_margin_m
    mapped = [(seg.points, False) for seg in ekf.map.features_w.segments]
    mapped += [(seg.points + x[3] * u, True) for index in ekf._car_indices()
               for seg in ekf.map.cars.car_features_w(index, 0.0).segments]
    best = None
    for points, moving in mapped:
        t = (points[1] - points[0]) / np.linalg.norm(points[1] - points[0])
        along = (ends_w - points[0]) @ t
        if along.max() < -margin or along.min() > np.linalg.norm(points[1] - points[0]) + margin:
            continue
        n = np.array([-t[1], t[0]])
        if n @ points[0] - n @ x[:2] < 0.0:
            n = -n
        nu = np.array([wrap_angle(alpha - (math.atan2(n[1], n[0]) - x[2])),
                       rho - (n @ points[0] - n @ x[:2])])
        H = np.array([[0.0, 0.0, -1.0, 0.0], [-n[0], -n[1], 0.0, n @ u if moving else 0.0]])
        d2 = nu @ np.linalg.solve(H @ P @ H.T + R, nu)
        if d2 < ekf.config.gate_chi2 and (best is None or d2 < best[0]):
            best = (d2, moving, nu, H)
    return best


def test_line_updates_match_a_plain_search_and_update():
    rng = np.random.default_rng(6)
    static_map = StaticMap(ROOM, BELT, CARS)
    for _ in range(40):
        truth = Pose2D(rng.uniform(-4, 4), rng.uniform(-4, 0), rng.uniform(-math.pi, math.pi))
        ekf = BeltEkf(static_map, truth, rng.uniform(-0.5, 0.5), EkfConfig())
        segments = [*ROOM.segments, *CARS.car_features_w(0, ekf.p_b_m).segments]
        for segment in segments:
            sigma = np.array([0.005, 0.01]) * rng.uniform(0.5, 20.0)
            measured = _line_measurement(segment, truth, rng, sigma)
            expected = _reference_line_match(ekf, *measured)
            x, P = ekf.x, ekf.P
            found = ekf.update_line(*measured)
            assert (found is None) == (expected is None)
            if found is not None:
                d2, moving, nu, H = expected
                assert found.moving == moving and found.d2 == pytest.approx(d2, rel=1e-9)
                x_ref, P_ref = _reference_update(x, P, nu, H, measured[2])
                np.testing.assert_allclose(ekf.x, x_ref, rtol=1e-9, atol=1e-12)
                np.testing.assert_allclose(ekf.P, P_ref, rtol=0, atol=1e-9 * np.abs(P_ref).max())


def test_corner_updates_match_a_plain_search_and_update():
    rng = np.random.default_rng(8)
    static_map = StaticMap(ROOM, BELT, CARS)
    for _ in range(40):
        truth = Pose2D(rng.uniform(-4, 4), rng.uniform(-4, 0), rng.uniform(-math.pi, math.pi))
        ekf = BeltEkf(static_map, truth, rng.uniform(-0.05, 0.05), EkfConfig())
        u = ekf.belt_direction_w
        mapped = [(np.array(c), False) for c in ROOM.corners]
        mapped += [(np.array(c) + ekf.p_b_m * u, True) for index in ekf._car_indices()
                   for c in CARS.car_features_w(index, 0.0).corners]
        corner = mapped[int(rng.integers(len(mapped)))][0]
        z, R = _corner_measurement(corner, truth, rng, 0.01 * rng.uniform(0.5, 5.0))
        x, P = ekf.x, ekf.P
        c, s = math.cos(x[2]), math.sin(x[2])
        rot_t, d_rot_t = np.array([[c, s], [-s, c]]), np.array([[-s, c], [-c, -s]])
        candidates = []
        for c_w, moving in mapped:
            H = np.column_stack([-rot_t, d_rot_t @ (c_w - x[:2]), rot_t @ u * moving])
            nu = z - rot_t @ (c_w - x[:2])
            candidates.append((nu @ np.linalg.solve(H @ P @ H.T + R, nu), moving, nu, H))
        d2, moving, nu, H = min(candidates, key=lambda candidate: candidate[0])
        found = ekf.update_corner(z, R)
        assert (found is None) == (d2 >= ekf.config.gate_chi2)
        if found is not None:
            assert found.moving == moving and found.d2 == pytest.approx(d2, rel=1e-9)
            x_ref, P_ref = _reference_update(x, P, nu, H, R)
            np.testing.assert_allclose(ekf.x, x_ref, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(ekf.P, P_ref, rtol=0, atol=1e-9 * np.abs(P_ref).max())


def test_prediction_is_eq3_with_its_jacobian():
    ekf = BeltEkf(StaticMap(ROOM, BELT, CARS), Pose2D(1.0, -2.0, 3.0), 0.2, EkfConfig())
    first, second = Twist2D(0.3, -0.1, 0.4), Twist2D(0.2, 0.1, -0.3)
    ekf.predict(0.0, first, 0.08, 0.002)                  # remembers the twist, no motion
    x, P = ekf.x, ekf.P
    ekf.predict(0.05, second, 0.1, 0.002)
    theta = x[2] + 0.025 * (0.4 - 0.3)
    dp = 0.025 * (rotate(first.linear, x[2]) + rotate(second.linear, theta))
    np.testing.assert_allclose(ekf.x, [x[0] + dp[0], x[1] + dp[1], wrap_angle(theta),
                                       x[3] + 0.025 * (0.08 + 0.1)], rtol=1e-12)
    F = np.eye(4)
    F[0, 2], F[1, 2] = -dp[1], dp[0]
    c = ekf.config
    Q = np.diag([c.velocity_noise_m2_s, c.velocity_noise_m2_s, c.yaw_rate_noise_rad2_s,
                 c.belt_noise_m2_s + 0.002**2 * 0.05]) * 0.05
    np.testing.assert_allclose(ekf.P, F @ P @ F.T + Q, rtol=1e-12)
    truth = Pose2D(1.01, -2.0, 3.0)
    error = np.array([x - t for x, t in zip(ekf.x, [1.01, -2.0, 3.0, 0.2], strict=True)])
    error[2] = wrap_angle(error[2])
    assert ekf.nees(truth, 0.2) == pytest.approx(error @ np.linalg.solve(ekf.P, error), rel=1e-12)


def _scan_of_features(truth, rng):
    """Lines (the room's, the nearest car's and one that matches nothing), their covariances
    and endpoints, and corners on them (one on two lines that matched nothing, one that
    matches nothing) as :meth:`BeltEkf.fuse_features` takes them."""
    segments = [*ROOM.segments, *CARS.car_features_w(0, 0.0).segments]
    measured = [_line_measurement(segment, truth, rng, np.array([0.005, 0.01]))
                for segment in segments]
    measured.append((0.3, 40.0, np.diag([1e-4, 1e-4]), np.array([[40.0, -1.0], [40.0, 1.0]])))
    corners = [_corner_measurement(np.array(corner), truth, rng, 0.01)
               for corner in (*ROOM.corners, CARS.car_features_w(0, 0.0).corners[0])]
    corners.append((np.array([30.0, 30.0]), np.eye(2) * 1e-4))
    corner_lines = np.array([[0, 1], [len(measured) - 1, len(measured) - 1], [3, len(measured) - 1],
                             [len(measured) - 1, len(measured) - 1]])
    return measured, corner_lines, corners


def test_fusing_a_scan_is_its_line_updates_then_the_corners_of_unused_lines():
    rng = np.random.default_rng(9)
    static_map = StaticMap(ROOM, BELT, CARS)
    # between two cars (Eq. 2: nearest = round((p_b - x) / 6)): the estimate starts nearer car
    # 1, the first line update moves it nearer car 0, and the tables change in mid-scan
    truth = Pose2D(-2.97, -2.0, 0.1)
    fused = BeltEkf(static_map, Pose2D(-3.03, -2.0, 0.1), 0.0, EkfConfig())
    one_by_one = BeltEkf(static_map, Pose2D(-3.03, -2.0, 0.1), 0.0, EkfConfig())
    measured, corner_lines, corners = _scan_of_features(truth, rng)
    used_lines = [one_by_one.update_line(*line) is not None for line in measured]
    used_corners = [not (used_lines[i] or used_lines[j]) and
                    one_by_one.update_corner(*corner) is not None
                    for (i, j), corner in zip(corner_lines, corners, strict=True)]
    assert fused._nearest_car() == 1 and one_by_one._nearest_car() == 0
    assert used_lines[:-1] == [True] * (len(measured) - 1) and not used_lines[-1]
    assert used_corners == [False, True, False, False]  # corner 0 and 2: a line was used
    used = fused.fuse_features(np.array([line[:2] for line in measured]),
                           np.array([line[2] for line in measured]),
                           np.array([line[3] for line in measured]), corner_lines,
                           np.array([corner[0] for corner in corners]),
                           np.array([corner[1] for corner in corners]))
    assert used == sum(used_lines) + sum(used_corners)
    np.testing.assert_array_equal(fused.x, one_by_one.x)
    np.testing.assert_array_equal(fused.P, one_by_one.P)


def test_fusing_a_laser_scan_is_fusing_its_feature_arrays():
    sim = LaserScannerSim(LaserConfig(), np.random.default_rng(2))
    static_map, config = StaticMap(ROOM, BELT, CARS), FeatureConfig()
    truth = Pose2D(-3.0, -2.0, 0.1)
    scene = np.array([seg.points for seg in (*ROOM.segments,
                                             *CARS.car_features_w(0, 0.0).segments)])
    for scan in sim.scan_all(truth, 0.0, scene):
        mount = sim.mounts[scan.scanner]
        by_scan, by_arrays = (BeltEkf(static_map, Pose2D(-2.98, -2.01, 0.11), 0.0, EkfConfig())
                              for _ in range(2))
        found = feature_arrays(scan, mount, config)
        used = by_scan.fuse_laser_scan(scan, mount, config)
        assert used > 0 and used == by_arrays.fuse_features(
            found.lines, found.line_covs, found.endpoints_r, found.corner_lines,
            found.corner_points_r, found.corner_covs)
        np.testing.assert_array_equal(by_scan.x, by_arrays.x)
        np.testing.assert_array_equal(by_scan.P, by_arrays.P)
