"""Elastic Band local planner: contraction, clearance, blocking, commands, moving goals, config."""

import math

import numpy as np
import pytest

from navstack.errors import ConfigError
from navstack.planning.elastic_band import ElasticBand, ElasticBandConfig

CONFIG = ElasticBandConfig()
DT_S = 0.05


def _free(points):
    return np.full(len(points), 10.0)


def _disc(centre, radius_m):
    def clearance(points):
        return np.hypot(points[:, 0] - centre[0], points[:, 1] - centre[1]) - radius_m
    return clearance


def _segment_distance(points, a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1)


def _door_wall(points):
    """A 0.2 m thick wall along x = 3 with a door for y in [1, 2]."""
    lower = _segment_distance(points, (3.0, -10.0), (3.0, 1.0))
    upper = _segment_distance(points, (3.0, 2.0), (3.0, 10.0))
    return np.minimum(lower, upper) - 0.1


def _length(points):
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _assert_connected(band):
    b, r = band.bubbles_m, band.radii_m
    gaps = np.linalg.norm(np.diff(b, axis=0), axis=1)
    assert (gaps <= CONFIG.overlap * (r[:-1] + r[1:]) + 1e-12).all()


def _run(band, robot, goal, clearance, updates):
    command = None
    for _ in range(updates):
        command = band.update(robot, goal, clearance)
    return command


def test_zigzag_in_free_space_contracts_to_the_straight_line():
    zigzag = np.c_[np.linspace(0.0, 6.0, 6), [0.0, 1.0, -1.0, 1.0, -1.0, 0.0]]
    zigzag_m = _length(zigzag)                         # 2 sqrt(1.2^2 + 1) + 3 sqrt(1.2^2 + 4)
    assert zigzag_m == pytest.approx(10.1212, abs=1e-4)
    band = ElasticBand(CONFIG)
    band.reset(zigzag)
    command = _run(band, (0.0, 0.0), (6.0, 0.0), _free, 50)
    assert band.length_m == pytest.approx(6.0, rel=0.03)
    assert zigzag_m - band.length_m == pytest.approx(zigzag_m - 6.0, abs=0.03 * 6.0)
    assert np.abs(band.bubbles_m[:, 1]).max() < 0.01
    assert command.feasible and command.distance_to_goal_m == pytest.approx(band.length_m)
    _assert_connected(band)
    b, r = band.bubbles_m, band.radii_m                 # and no bubble is superfluous
    assert (np.linalg.norm(b[2:] - b[:-2], axis=1) > CONFIG.overlap * (r[2:] + r[:-2])).all()


@pytest.mark.parametrize("centre_y_m", [0.2, 0.5])   # the plan cuts the disc / passes 0.2 m off
def test_band_bends_around_a_disc_and_keeps_clearance(centre_y_m):
    clearance = _disc((3.0, centre_y_m), 0.3)
    band = ElasticBand(CONFIG)
    band.reset([[0.0, 0.0], [6.0, 0.0]])
    command = _run(band, (0.0, 0.0), (6.0, 0.0), clearance, 50)
    b = band.bubbles_m
    assert clearance(b).min() >= 0.1
    assert command.feasible and command.min_clearance_m >= 0.1
    _assert_connected(band)
    assert -b[:, 1].min() > 0.1                        # bent away from the disc, towards -y
    assert b[:, 1].max() < 1e-9
    # the straight segments between bubble centres are free too
    t = np.linspace(0.0, 1.0, 21)[:, None, None]
    along = (b[:-1] + t * (b[1:] - b[:-1])).reshape(-1, 2)
    assert clearance(along).min() > 0.0


def test_band_through_a_door_stays_in_the_door():
    band = ElasticBand(CONFIG)
    band.reset([[0.0, 0.0], [3.0, 1.5], [6.0, 0.0]])
    command = _run(band, (0.0, 0.0), (6.0, 0.0), _door_wall, 50)
    assert command.feasible
    crossing = band.bubbles_m[np.argmin(np.abs(band.bubbles_m[:, 0] - 3.0))]
    assert 1.1 < crossing[1] < 1.9
    assert _door_wall(band.bubbles_m).min() >= CONFIG.min_bubble_m


def test_bubbles_move_across_the_band_by_at_most_step_fraction_of_their_radius():
    # a straight band 0.3 m beside a disc, strong repulsion (|f| > 1 near the disc): the
    # components along the band are removed, so every bubble keeps its x, and a bubble moves
    # by step_fraction times its radius at its old place (x, 0) at most
    clearance = _disc((3.0, 0.6), 0.3)
    x = np.arange(0.0, 6.01, 0.2)
    config = ElasticBandConfig(iterations=1, repulsion_gain=10.0)
    band = ElasticBand(config)
    band.reset(np.c_[x, np.zeros_like(x)])
    band.update((0.0, 0.0), (6.0, 0.0), clearance)
    b = band.bubbles_m
    assert np.abs(b[:, 0] / 0.2 - np.round(b[:, 0] / 0.2)).max() < 1e-9
    assert b[:, 1].max() <= 0.0 and -b[:, 1].min() > 0.05      # pushed away from the disc
    old_radius = np.minimum(clearance(np.c_[b[:, 0], np.zeros(len(b))]), config.max_bubble_m)
    step_ratio = np.abs(b[:, 1]) / (config.step_fraction * old_radius)
    assert step_ratio.max() == pytest.approx(1.0, abs=1e-9)


def test_infinite_clearance_of_an_empty_costmap_is_free_space():
    def half_free(points):                              # a disc, and nothing at all for x > 3
        near = _disc((2.0, 0.5), 0.3)(points)
        return np.where(points[:, 0] > 3.0, math.inf, near)
    band = ElasticBand(CONFIG)
    command = _run(band, (0.0, 0.0), (6.0, 0.0), half_free, 20)
    assert np.isfinite(band.bubbles_m).all() and command.feasible
    assert math.hypot(*command.velocity_w) == pytest.approx(CONFIG.max_speed_m_s)
    assert band.length_m < 6.1 and half_free(band.bubbles_m).min() > 0.3
    def empty(points):
        return np.full(len(points), math.inf)
    command = _run(ElasticBand(CONFIG), (4.0, 0.0), (6.0, 0.0), empty, 3)
    assert command.min_clearance_m == math.inf and command.distance_to_goal_m == pytest.approx(2.0)


def test_nan_clearance_counts_as_blocked():
    def broken(points):
        return np.full(len(points), math.nan)
    band = ElasticBand(CONFIG)
    band.reset([[0.0, 0.0], [0.5, 0.5], [1.0, 0.0]])
    command = _run(band, (0.0, 0.0), (1.0, 0.0), broken, 3)
    assert not command.feasible and command.velocity_w == (0.0, 0.0)
    assert command.min_clearance_m == 0.0 and np.isfinite(band.bubbles_m).all()


def test_wall_across_the_corridor_blocks_the_band():
    def wall(points):
        return np.abs(points[:, 0] - 3.0) - 0.1
    band = ElasticBand(CONFIG)
    command = _run(band, (0.0, 0.0), (6.0, 0.0), wall, 30)
    assert not command.feasible and not command.arrived
    assert command.velocity_w == (0.0, 0.0)
    assert command.min_clearance_m <= 0.0
    assert len(band.bubbles_m) < 100                    # insertion stops at the min_bubble scale


def test_command_points_along_a_straight_band_at_full_speed():
    start, goal = np.array([1.0, 2.0]), np.array([4.0, 6.0])   # 5 m along (0.6, 0.8)
    band = ElasticBand(CONFIG)
    band.reset([start, goal])
    command = _run(band, start, goal, _free, 3)
    vx, vy = command.velocity_w
    error_deg = math.degrees(abs(math.atan2(vy, vx) - math.atan2(0.8, 0.6)))
    assert error_deg < 1.0
    assert math.hypot(vx, vy) == pytest.approx(CONFIG.max_speed_m_s, rel=1e-9)
    assert command.distance_to_goal_m == pytest.approx(5.0, rel=1e-9)
    assert command.feasible and not command.arrived


def test_speed_brakes_as_sqrt_2ad_and_is_zero_on_arrival():
    start, goal = np.array([1.0, 2.0]), np.array([4.0, 6.0])
    direction = (goal - start) / 5.0
    band = ElasticBand(CONFIG)
    band.reset([start, goal])
    _run(band, start, goal, _free, 3)                   # bubbles every 0.6 m or less
    assert len(band.bubbles_m) > 5
    a = CONFIG.max_accel_m_s2
    for d in (2.0, 1.0, 0.5, 0.2, 0.1, 0.05, 0.03):
        command = band.update(goal - d * direction, goal, _free)
        speed = math.hypot(*command.velocity_w)
        assert speed <= math.sqrt(2.0 * a * d) + 1e-9
        assert speed == pytest.approx(min(CONFIG.max_speed_m_s, math.sqrt(2.0 * a * d)), rel=1e-6)
        assert not command.arrived
        assert band.bubbles_m[0] == pytest.approx(goal - d * direction)   # passed bubbles dropped
        assert command.distance_to_goal_m == pytest.approx(d, rel=1e-9)
    command = band.update(goal - 0.01 * direction, goal, _free)
    assert command.arrived and command.velocity_w == (0.0, 0.0)


def test_speed_scales_down_linearly_with_clearance():
    def narrow(points):
        return np.full(len(points), 0.1)
    band = ElasticBand(CONFIG)
    command = _run(band, (0.0, 0.0), (5.0, 0.0), narrow, 2)
    expected = CONFIG.max_speed_m_s * (0.1 - 0.02) / (0.3 - 0.02)
    assert math.hypot(*command.velocity_w) == pytest.approx(expected, rel=1e-9)
    assert command.feasible and command.min_clearance_m == pytest.approx(0.1)


def test_robot_tracks_a_goal_moving_at_belt_speed():
    belt_m_s = np.array([0.08, 0.0])
    robot, goal = np.array([0.0, 0.0]), np.array([1.2, 0.4])
    band = ElasticBand(CONFIG)
    band.reset([robot, goal])
    for _ in range(100):
        goal = goal + belt_m_s * DT_S
        command = band.update(robot, goal, _free)
        assert band.bubbles_m[-1] == pytest.approx(goal) and command.feasible
        robot = robot + DT_S * np.asarray(command.velocity_w)
    assert np.linalg.norm(goal - robot) < 0.05
    assert goal[0] == pytest.approx(1.6)


def test_consecutive_bubbles_overlap_while_the_robot_drives_through_clutter():
    obstacles = [((2.0, 0.3), 0.3), ((4.0, -0.4), 0.3), ((5.5, -0.2), 0.2)]

    def clutter(points):
        return np.min([_disc(c, r)(points) for c, r in obstacles], axis=0)
    robot, goal = np.array([0.0, 0.0]), np.array([7.0, 0.0])
    band = ElasticBand(CONFIG)
    band.reset([robot, (3.5, 1.5), goal])
    counts = []
    for _ in range(400):                                # 7.5 m at 0.5 m/s: 15 s
        command = band.update(robot, goal, clutter)
        _assert_connected(band)
        assert band.bubbles_m[0] == pytest.approx(robot)
        assert band.bubbles_m[-1] == pytest.approx(goal)
        assert clutter(band.bubbles_m).min() >= CONFIG.min_bubble_m
        counts.append(len(band.bubbles_m))
        robot = robot + DT_S * np.asarray(command.velocity_w)
    assert np.linalg.norm(goal - robot) <= CONFIG.goal_tolerance_m
    assert counts[-1] == 2 and max(counts) <= 30        # bubbles the robot passed are dropped


def test_clearance_is_called_once_per_iteration_with_all_points():
    calls = []

    def counted(points):
        calls.append(points.shape)
        return _free(points)
    band = ElasticBand(CONFIG)
    _run(band, (0.0, 0.0), (6.0, 0.0), _free, 3)
    n = len(band.bubbles_m)
    band.update((0.0, 0.0), (6.0, 0.0), counted)
    assert calls == [(5 * n, 2)] * CONFIG.iterations + [(n, 2)]


@pytest.mark.parametrize("kwargs", [
    {"overlap": 1.5}, {"overlap": 0.0}, {"iterations": 0}, {"step_fraction": 1.0},
    {"max_bubble_m": 0.01}, {"slowdown_clearance_m": 0.02}, {"max_speed_m_s": -0.5},
])
def test_bad_config_values_raise_config_error(kwargs):
    with pytest.raises(ConfigError):
        ElasticBandConfig(**kwargs)


@pytest.mark.parametrize("path", [[[0.0, 0.0]], [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]],
                                  [[0.0, 0.0], [math.nan, 1.0]]])
def test_reset_rejects_paths_that_are_not_two_or_more_points(path):
    with pytest.raises(ValueError):
        ElasticBand(CONFIG).reset(path)
