"""Simulated S300 scanners: exact ranges in a known room, range limit, occlusion, noise,
dropouts, determinism, and the kernel (with its broad phase) against brute-force ray casting."""

import math

import numpy as np
import pytest

from hrc.world.laser import (
    LaserScannerSim,
    cast_fan,
    polygon_segments,
    rectangle_segments,
    robot_footprint_segments,
)
from navstack.errors import ConfigError
from navstack.geometry import Pose2D, wrap_angle
from navstack.sensing.laser import LaserConfig, LaserMount

EXACT = LaserConfig(range_noise_m=0.0, dropout_probability=0.0)
POSE = Pose2D(0.7, -0.4, 0.3)


def _square_room(half_m: float) -> np.ndarray:
    h = half_m
    return polygon_segments([[-h, -h], [h, -h], [h, h], [-h, h]])


def _analytic_square_ranges(origin: np.ndarray, angles: np.ndarray, half_m: float) -> np.ndarray:
    """Range to the walls of the square [-h, h]^2 from inside: the nearer of the x and y walls."""
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        t_x = (np.sign(c) * half_m - origin[0]) / c
        t_y = (np.sign(s) * half_m - origin[1]) / s
    return np.fmin(np.where(t_x > 0, t_x, np.inf), np.where(t_y > 0, t_y, np.inf))


def _beam_angles_w(sim: LaserScannerSim, scanner: int, pose_w: Pose2D) -> np.ndarray:
    pose_s = sim.sensor_pose_w(scanner, pose_w)
    return pose_s.theta + sim.config.angle_min_rad + sim.config.angle_increment_rad * np.arange(
        sim.config.beams)


def _brute_force(origin, angles, segments):
    """Every beam against every segment, one at a time."""
    out = np.full(len(angles), np.inf)
    for i, a in enumerate(angles):
        d = np.array([math.cos(a), math.sin(a)])
        for p, q in segments:
            e, w = q - p, p - origin
            den = d[0] * e[1] - d[1] * e[0]
            if abs(den) < 1e-12:
                continue
            t = (w[0] * e[1] - w[1] * e[0]) / den
            u = (w[0] * d[1] - w[1] * d[0]) / den
            if t > 0 and 0 <= u <= 1:
                out[i] = min(out[i], t)
    return out


def test_config_geometry_is_the_s300():
    c = LaserConfig()
    assert math.degrees(c.angle_increment_rad) == pytest.approx(0.5)
    assert math.degrees(c.angle_min_rad) == pytest.approx(-135.0)
    assert c.period_s == pytest.approx(0.04)
    assert c.laser_mounts[0] == LaserMount(0.45, 0.235, math.radians(45.0))
    with pytest.raises(ConfigError, match="mounts"):
        LaserConfig(mounts=((0.0, 0.0, 4.0),))
    with pytest.raises(ConfigError, match="dropout_probability"):
        LaserConfig(dropout_probability=1.0)


@pytest.mark.parametrize("scanner", [0, 1])
def test_square_room_gives_the_analytic_ranges(scanner):
    sim = LaserScannerSim(EXACT, np.random.default_rng(0))
    scan = sim.scan(scanner, POSE, 1.25, _square_room(5.0))
    pose_s = sim.sensor_pose_w(scanner, POSE)
    expected = _analytic_square_ranges(pose_s.position, _beam_angles_w(sim, scanner, POSE), 5.0)
    assert scan.stamp_s == 1.25 and scan.scanner == scanner and scan.n_beams == 541
    assert np.all(scan.valid)
    assert np.max(np.abs(scan.ranges_m - expected)) < 1e-9          # far below 1 mm
    # the hit points, mapped back to W, lie on the walls
    points_w = POSE.transform(scan.points_r(sim.mounts[scanner]))
    assert np.max(np.abs(np.max(np.abs(points_w), axis=1) - 5.0)) < 1e-9


def test_central_beam_of_each_scanner_points_along_its_mount():
    sim = LaserScannerSim(EXACT, np.random.default_rng(0))
    for scanner, mount in enumerate(sim.mounts):
        pose_s = sim.sensor_pose_w(scanner, POSE)
        assert pose_s.theta == pytest.approx(wrap_angle(POSE.theta + mount.yaw_rad))
        np.testing.assert_allclose(pose_s.position, POSE.transform([mount.x_m, mount.y_m]))


def test_beams_beyond_range_are_nan():
    sim = LaserScannerSim(EXACT, np.random.default_rng(0))
    scan = sim.scan(0, Pose2D(), 0.0, _square_room(25.0))
    true = _analytic_square_ranges(sim.sensor_pose_w(0, Pose2D()).position,
                                   _beam_angles_w(sim, 0, Pose2D()), 25.0)
    far = true > 29.5
    assert 50 < far.sum() < 400                  # the room's corners are out of range
    assert np.all(np.isnan(scan.ranges_m[far]))
    np.testing.assert_allclose(scan.ranges_m[~far], true[~far], atol=1e-9)
    empty = sim.scan(0, Pose2D(), 0.0, np.zeros((0, 2, 2)))
    assert np.all(np.isnan(empty.ranges_m))


def test_circle_occludes_the_wall():
    sim = LaserScannerSim(EXACT, np.random.default_rng(0))
    pose = Pose2D(0.0, 0.0, -math.radians(45.0))       # scanner 0 looks along +x_W
    origin = sim.sensor_pose_w(0, pose).position
    centre, radius = origin + np.array([3.0, 0.0]), 0.25
    scan = sim.scan(0, pose, 0.0, _square_room(6.0), np.array([[*centre, radius]]))
    angles = wrap_angle(_beam_angles_w(sim, 0, pose))
    central = int(np.argmin(np.abs(angles)))
    assert scan.ranges_m[central] == pytest.approx(3.0 - radius, abs=1e-9)
    half_width = math.asin(radius / 3.0)
    inside = np.abs(angles) < half_width - 1e-3
    outside = np.abs(angles) > half_width + 1e-3
    assert inside.sum() == 19                    # +-4.78 deg at 0.5 deg per beam
    # each occluded beam hits the circle's near side, at the analytic distance
    b = 3.0 * np.cos(angles[inside])
    expected = b - np.sqrt(b**2 - 9.0 + radius**2)
    np.testing.assert_allclose(scan.ranges_m[inside], expected, atol=1e-9)
    wall = _analytic_square_ranges(origin, _beam_angles_w(sim, 0, pose), 6.0)
    near = outside & (np.abs(angles) < 0.3)
    np.testing.assert_allclose(scan.ranges_m[near], wall[near], atol=1e-9)


def test_range_noise_and_dropout_fraction_match_the_config():
    config = LaserConfig(range_noise_m=0.01, dropout_probability=0.005)
    sim = LaserScannerSim(config, np.random.default_rng(7))
    room = _square_room(5.0)
    true = sim.true_ranges(0, POSE, room)
    scans = np.array([sim.scan(0, POSE, 0.04 * k, room).ranges_m for k in range(400)])
    n = scans.size
    dropped = np.isnan(scans).mean()
    assert abs(dropped - 0.005) < 4.0 * math.sqrt(0.005 * 0.995 / n)    # 4 sigma binomial
    error = (scans - true)[~np.isnan(scans)]
    assert abs(error.mean()) < 3.0 * 0.01 / math.sqrt(error.size)
    assert error.std() == pytest.approx(0.01, rel=0.02)


def test_same_seed_same_scans_other_seed_other_scans():
    room = _square_room(5.0)

    def run(seed):
        sim = LaserScannerSim(LaserConfig(dropout_probability=0.05), np.random.default_rng(seed))
        return np.concatenate([s.ranges_m for k in range(5)
                               for s in sim.scan_all(POSE, 0.04 * k, room)])

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))


@pytest.mark.parametrize("fov_deg, beams", [(270.0, 541), (360.0, 721), (40.0, 81)])
def test_broad_phase_matches_brute_force(fov_deg, beams):
    rng = np.random.default_rng(11)
    segments = rng.uniform(-6.0, 6.0, (60, 2, 2))
    segments[:4] = rectangle_segments(Pose2D(0.0, 0.0, 0.2), 1.0, 0.6)   # around the origin
    for heading in (0.0, 2.9, -1.7):
        angle_min = heading - 0.5 * math.radians(fov_deg)
        increment = math.radians(fov_deg) / (beams - 1)
        fast = cast_fan([0.1, -0.05], angle_min, increment, beams, segments)
        slow = _brute_force(np.array([0.1, -0.05]), angle_min + increment * np.arange(beams),
                            segments)
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)


def test_rectangles_and_footprints():
    sides = rectangle_segments(Pose2D(1.0, 2.0, math.pi / 2), 4.5, 1.8)
    assert sides.shape == (4, 2, 2)
    lengths = np.linalg.norm(sides[:, 1] - sides[:, 0], axis=1)
    np.testing.assert_allclose(lengths, [4.5, 1.8, 4.5, 1.8])
    np.testing.assert_allclose(sides[:, 1], np.roll(sides[:, 0], -1, axis=0))  # closed loop
    np.testing.assert_allclose(sides[0, 0], [1.0 - 0.9, 2.0 + 2.25])          # rotated corner
    robot = robot_footprint_segments(Pose2D())
    np.testing.assert_allclose(np.abs(robot).max(axis=(0, 1)), [0.515, 0.285])
    # a scanner sees another robot's footprint at the analytic distance
    sim = LaserScannerSim(EXACT, np.random.default_rng(0))
    pose = Pose2D(0.0, 0.0, -math.radians(45.0))
    origin = sim.sensor_pose_w(0, pose).position
    other = robot_footprint_segments(Pose2D(origin[0] + 3.0, origin[1], 0.0))
    scan = sim.scan(0, pose, 0.0, other)
    central = int(np.argmin(np.abs(wrap_angle(_beam_angles_w(sim, 0, pose)))))
    assert scan.ranges_m[central] == pytest.approx(3.0 - 0.515, abs=1e-9)


def _all_pairs(origin, angles, segments, circles):
    """Every beam against every segment and circle at once, in numpy: the reference of the
    kernel and its broad phase."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)[:, None, :]      # (B, 1, 2)
    w, e = segments[None, :, 0] - origin, segments[None, :, 1] - segments[None, :, 0]
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
    hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    ranges = np.where(hit, t, np.inf).min(axis=1)
    c = circles[None, :, :2] - origin                                       # (1, M, 2)
    b = np.sum(d * c, axis=2)
    disc = b * b - (np.sum(c * c, axis=2) - circles[None, :, 2] ** 2)
    root = np.sqrt(np.maximum(disc, 0.0))
    t = np.where(b - root > 0, b - root, b + root)
    return np.minimum(ranges, np.where((disc >= 0) & (t > 0), t, np.inf).min(axis=1))


def test_cast_fan_matches_all_pairs_on_random_scenes():
    rng = np.random.default_rng(12)
    for beams, fov_deg in ((181, 270.0), (541, 270.0), (721, 360.0)):
        increment = math.radians(fov_deg) / (beams - 1)
        for _ in range(20):
            segments = rng.uniform(-8.0, 8.0, (int(rng.integers(1, 80)), 2, 2))
            circles = np.column_stack([rng.uniform(-6.0, 6.0, (3, 2)), rng.uniform(0.1, 1.0, 3)])
            origin, angle_min = rng.uniform(-2.0, 2.0, 2), float(rng.uniform(-4.0, 4.0))
            fast = cast_fan(origin, angle_min, increment, beams, segments, circles)
            slow = _all_pairs(origin, angle_min + increment * np.arange(beams), segments,
                              circles)
            assert np.array_equal(np.isinf(fast), np.isinf(slow))
            finite = np.isfinite(slow)
            np.testing.assert_allclose(fast[finite], slow[finite], rtol=0.0, atol=1e-12)
