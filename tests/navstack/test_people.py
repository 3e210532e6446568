"""People in laser returns: the map's returns dropped, clusters against brute force, the
circle fit against the near-side bias, the Kalman filter against its equations, and walks
scanned by the simulated S300s (accuracy, occlusion, walls, two people)."""

import math

import numpy as np
import pytest
from scipy import stats

from hrc.world.laser import LaserScannerSim, polygon_segments, rectangle_segments
from navstack.geometry import Pose2D
from navstack.map import CarLine, FeatureSet, Segment, StaticMap
from navstack.perception.people import (
    PeopleConfig,
    PeopleTracker,
    TrackingError,
    cluster_width_m,
    detect_people,
    fit_person_centre,
    fit_person_circle,
    single_linkage_clusters,
    unexplained_returns,
)
from navstack.sensing.laser import LaserConfig
from navstack.surface import Belt

CONFIG = PeopleConfig()
LASER = LaserConfig()                       # 1 cm range noise, 0.5 % dropouts
SWEEP_S = LASER.period_s                    # 25 Hz
RADIUS = CONFIG.person_radius_m
BELT = Belt(Pose2D(-20.0, 5.0, 0.0), 5.0)   # out of the rooms' way unless a test uses it


def _segments(segments_w: np.ndarray) -> tuple[Segment, ...]:
    return tuple(Segment(tuple(a), tuple(b)) for a, b in np.asarray(segments_w).tolist())


def _room(*boxes: tuple[float, float, float, float]) -> np.ndarray:
    """A 12 x 8 m room around W's origin and boxes (cx, cy, length, width), as segments."""
    parts = [polygon_segments([[-6.0, -4.0], [6.0, -4.0], [6.0, 4.0], [-6.0, 4.0]])]
    parts += [rectangle_segments(Pose2D(cx, cy), length, width)
              for cx, cy, length, width in boxes]
    return np.concatenate(parts)


def _map(segments_w: np.ndarray, cars: CarLine | None = None) -> StaticMap:
    return StaticMap(FeatureSet(_segments(segments_w)), BELT if cars is None else cars.belt,
                     cars)


def _sweep(sim: LaserScannerSim, t_s: float, robot_w: Pose2D, segments_w: np.ndarray,
           people_xy_w: list, believed_w: Pose2D | None = None) -> np.ndarray:
    """Both scanners' returns (N, 2) in W, placed with ``believed_w`` (default the truth)."""
    circles = np.array([[x, y, RADIUS] for x, y in people_xy_w]).reshape(-1, 3)
    placed = believed_w or robot_w
    return np.concatenate([placed.transform(scan.returns_r(sim.mounts[scan.scanner]))
                           for scan in sim.scan_all(robot_w, t_s, segments_w, circles)])


def _walk(seed: int, segments_w: np.ndarray, start_w, velocity_w, duration_s: float,
          robot_w: Pose2D, config: PeopleConfig = CONFIG):
    """A person walking at a constant velocity, scanned every sweep; (tracker, times,
    true positions, detections per sweep)."""
    sim = LaserScannerSim(LASER, np.random.default_rng(seed))
    tracker = PeopleTracker(_map(segments_w), config)
    times = np.arange(round(duration_s / SWEEP_S)) * SWEEP_S
    truth = np.asarray(start_w) + np.outer(times, velocity_w)
    seen = []
    for t, xy in zip(times, truth, strict=True):
        tracker.update(t, _sweep(sim, t, robot_w, segments_w, [xy]), robot_w.position)
        seen.append(len(tracker.detections))
    return tracker, times, truth, np.array(seen)


# --------------------------------------------------------------------------- step 1


def _car_line() -> CarLine:
    belt = Belt(Pose2D(0.0, 0.0, 0.0), 5.0, start_m=-40.0, end_m=40.0)
    return CarLine(belt, car_length_m=4.5, car_width_m=1.8, spacing_m=6.0,
                   first_car_x_b_m=-1.0, lateral_y_b_m=2.5)


def test_returns_near_a_wall_or_on_a_car_are_explained_the_others_kept():
    wall = np.array([[[-5.0, -1.0], [5.0, -1.0]]])
    static_map = _map(wall, _car_line())     # car 0 at p_b = 0: x in [-3.25, 1.25], y [1.6, 3.4]
    points = np.array([
        [0.0, -1.1], [2.0, -0.86],           # 10 and 14 cm from the wall: the map's
        [0.0, -0.8], [0.0, -1.3],            # 20 and 30 cm: not
        [-1.0, 1.6], [1.3, 2.0], [0.0, 2.5],   # the car's side, 5 cm off its end, inside it
        [1.45, 2.0], [0.0, 1.3],             # 20 and 30 cm off it: not
        [7.0, -1.0],                         # beyond the wall's end: 2 m from it
    ])
    kept = unexplained_returns(points, static_map, 0.0, 0.15)
    np.testing.assert_array_equal(kept, [[0.0, -0.8], [0.0, -1.3], [1.45, 2.0], [0.0, 1.3],
                                         [7.0, -1.0]])


def test_the_cars_ride_the_belt_position_the_robot_estimates():
    static_map = _map(np.zeros((0, 2, 2)), _car_line())
    side = np.array([[-0.2, 1.6], [0.4, 3.4]])             # on car 0's sides at p_b = 0
    assert len(unexplained_returns(side, static_map, 0.0, 0.15)) == 0
    assert len(unexplained_returns(side, static_map, 4.0, 0.15)) == 2   # between car 0 and 1
    assert len(unexplained_returns(side, static_map, 6.0, 0.15)) == 0   # car 1 is there now
    far = np.array([[90.0, 2.5]])                          # beyond the belt's end: no car
    assert len(unexplained_returns(far, static_map, 0.0, 0.15)) == 1


# --------------------------------------------------------------------------- step 2


def _brute_force_clusters(points: np.ndarray, gap_m: float) -> set[frozenset[int]]:
    label = list(range(len(points)))

    def root(i: int) -> int:
        while label[i] != i:
            i = label[i]
        return i

    for i in range(len(points)):
        for j in range(i + 1, len(points)):
            if math.dist(points[i], points[j]) <= gap_m:
                label[root(i)] = root(j)
    groups: dict[int, set[int]] = {}
    for i in range(len(points)):
        groups.setdefault(root(i), set()).add(i)
    return {frozenset(g) for g in groups.values()}


@pytest.mark.parametrize("seed", range(5))
def test_single_linkage_matches_a_brute_force_union_find(seed):
    points = np.random.default_rng(seed).uniform(0.0, 3.0, (120, 2))
    clusters = single_linkage_clusters(points, 0.2)
    assert {frozenset(c.tolist()) for c in clusters} == _brute_force_clusters(points, 0.2)
    assert [int(c[0]) for c in clusters] == sorted(int(c[0]) for c in clusters)


def test_a_chain_is_one_cluster_and_a_gap_splits_it():
    chain = np.c_[np.arange(10) * 0.25, np.zeros(10)]
    assert len(single_linkage_clusters(chain, 0.3)) == 1
    assert cluster_width_m(chain) == pytest.approx(2.25)
    split = np.r_[chain[:5], chain[5:] + np.array([0.1, 0.0])]   # one gap of 0.35 m
    assert [len(c) for c in single_linkage_clusters(split, 0.3)] == [5, 5]
    assert single_linkage_clusters(np.zeros((0, 2)), 0.3) == []


# --------------------------------------------------------------------------- step 3


def _arc(centre, viewpoint, half_angle_rad: float, n: int, sigma_m: float,
         rng: np.random.Generator) -> np.ndarray:
    """n points on the person's circle facing ``viewpoint``, +- half_angle about it."""
    facing = math.atan2(viewpoint[1] - centre[1], viewpoint[0] - centre[0])
    angles = facing + np.linspace(-half_angle_rad, half_angle_rad, n)
    radius = RADIUS + sigma_m * rng.standard_normal(n)
    return np.asarray(centre) + radius[:, None] * np.c_[np.cos(angles), np.sin(angles)]


def test_the_circle_fit_removes_the_near_side_bias_of_the_mean_and_knows_its_error():
    rng = np.random.default_rng(3)
    centre, viewpoint = np.array([3.0, 1.0]), np.zeros(2)
    half = math.radians(80.0)                  # a body 3 m away: ~160 deg of it is seen
    errors: dict[str, list] = {"mean": [], "shifted mean": [], "fit": []}
    nees = []
    for _ in range(200):
        arc = _arc(centre, viewpoint, half, 40, 0.01, rng)
        mean = arc.mean(axis=0)
        u = (mean - viewpoint) / np.hypot(*(mean - viewpoint))
        fitted, covariance = fit_person_circle(arc, RADIUS, viewpoint, 0.01)
        errors["mean"].append(np.hypot(*(mean - centre)))
        errors["shifted mean"].append(np.hypot(*(mean + RADIUS * u - centre)))
        errors["fit"].append(np.hypot(*(fitted - centre)))
        nees.append((fitted - centre) @ np.linalg.solve(covariance, fitted - centre))
        assert fit_person_centre(arc, RADIUS, viewpoint) == pytest.approx(fitted)
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errors.items()}
    # the mean lies r sin(a) / a from the centre (0.176 m at a = 80 deg), the mean shifted by
    # r overshoots by r (1 - sin(a) / a) (0.074 m)
    assert rms["mean"] == pytest.approx(RADIUS * math.sin(half) / half, abs=0.005)
    assert rms["shifted mean"] == pytest.approx(RADIUS * (1 - math.sin(half) / half), abs=0.005)
    assert rms["fit"] < 0.005                              # measured 3.2 mm
    low, high = stats.chi2.ppf([0.025, 0.975], 2 * len(nees)) / len(nees)
    assert low <= np.mean(nees) <= high                    # sigma_r^2 (J^T J)^-1 is right


def test_the_fit_keeps_the_centre_behind_a_short_arc_and_two_points():
    rng = np.random.default_rng(4)
    centre, viewpoint = np.array([-2.0, 6.0]), np.array([0.5, 0.0])
    for half_deg, n in ((15.0, 5), (3.0, 2)):          # a far or half-hidden body
        arc = _arc(centre, viewpoint, math.radians(half_deg), n, 0.0, rng)
        fitted = fit_person_centre(arc, RADIUS, viewpoint)
        assert np.hypot(*(fitted - centre)) < 0.02
        assert np.hypot(*(fitted - viewpoint)) > np.hypot(*(arc.mean(axis=0) - viewpoint))


def test_only_person_sized_clusters_are_detected():
    points = np.concatenate([
        np.c_[np.linspace(0.0, 1.5, 30), np.full(30, 2.0)],     # a 1.5 m long thing
        _arc([3.0, 3.0], [0.0, 0.0], 1.2, 20, 0.0, np.random.default_rng(0)),
        [[-3.0, 1.0], [-3.05, 1.0]],                            # two points: noise
    ])
    detections = detect_people(points, _map(np.zeros((0, 2, 2))), 0.0, [0.0, 0.0], CONFIG)
    assert len(detections) == 1 and detections[0].points == 20
    assert math.dist(detections[0].centre_w, (3.0, 3.0)) < 1e-3
    assert detections[0].width_m == pytest.approx(2 * RADIUS * math.sin(1.2))


# --------------------------------------------------------------------------- step 4


def test_one_predict_and_update_follow_the_equations():
    config = PeopleConfig(confirm_hits=1)
    tracker = PeopleTracker(_map(np.zeros((0, 2, 2))), config)
    tracker.track(0.0, [[1.0, 2.0]])
    z, T = np.array([1.05, 1.98]), 0.04
    (track,) = tracker.track(T, [z])
    sz2, sv2, q = 0.03 ** 2, 1.5 ** 2, 1.0
    F = np.block([[np.eye(2), T * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    Q = q * np.block([[T ** 3 / 3 * np.eye(2), T ** 2 / 2 * np.eye(2)],
                      [T ** 2 / 2 * np.eye(2), T * np.eye(2)]])
    x = F @ np.array([1.0, 2.0, 0.0, 0.0])
    P = F @ np.diag([sz2, sz2, sv2, sv2]) @ F.T + Q
    H, R = np.eye(2, 4), sz2 * np.eye(2)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    x = x + K @ (z - H @ x)
    P = (np.eye(4) - K @ H) @ P @ (np.eye(4) - K @ H).T + K @ R @ K.T
    np.testing.assert_allclose([*track.xy_w_m, *track.v_w_m_s], x, atol=1e-12)
    np.testing.assert_allclose(track.covariance, P, atol=1e-15)


def test_a_track_is_confirmed_after_three_hits_and_a_tentative_one_dies_at_a_miss():
    tracker = PeopleTracker(_map(np.zeros((0, 2, 2))))
    assert tracker.track(0.00, [[1.0, 1.0], [4.0, 0.0]]) == ()
    assert tracker.track(0.04, [[1.0, 1.0], [4.0, 0.0]]) == ()
    assert tracker.track(0.08, [[1.0, 1.0]]) != ()          # 3rd hit; the other missed
    (track,) = tracker.track(0.12, [[1.0, 1.0], [4.0, 0.0]])
    assert track.hits == 4 and track.track_id == 0
    assert [t.track_id for t in tracker.track(0.16, [[1.0, 1.0], [4.0, 0.0]])] == [0]
    assert tracker.track(0.20, [[1.0, 1.0], [4.0, 0.0]])[1].track_id == 2   # a new one


def test_a_lost_track_dies_after_lost_after_s_and_its_coasting_is_dropped():
    tracker = PeopleTracker(_map(np.zeros((0, 2, 2))))
    for k in range(10):
        tracker.track(k * 0.04, [[0.05 * k, 0.0]])
    last_hit = 9 * 0.04
    k = 10
    while tracker.tracks:
        tracker.track(k * 0.04, np.zeros((0, 2)))
        k += 1
    assert (k - 1) * 0.04 - last_hit > 1.5 >= (k - 2) * 0.04 - last_hit
    (history,) = tracker.histories()
    assert len(history) == 10 and history.hit.all() and history.t_s[-1] == last_hit
    np.testing.assert_allclose(history.v_w_m_s[-1], [1.25, 0.0], atol=0.05)


def test_times_must_increase_and_returns_must_be_points():
    tracker = PeopleTracker(_map(np.zeros((0, 2, 2))))
    tracker.update(1.0, np.zeros((0, 2)), [0.0, 0.0])
    assert tracker.update(1.0, None, [0.0, 0.0]) == ()      # no sweep: nothing happens
    with pytest.raises(TrackingError, match="t_s: expected a finite time after"):
        tracker.update(1.0, np.zeros((0, 2)), [0.0, 0.0])
    with pytest.raises(TrackingError, match=r"\(N, 2\)"):
        tracker.update(2.0, np.zeros((4, 3)), [0.0, 0.0])


# --------------------------------------------------------------------------- scanned walks


@pytest.mark.parametrize("seed", range(3))
def test_a_walk_past_a_standing_robot_is_tracked_to_millimetres(seed):
    segments = _room()
    robot = Pose2D(0.0, -1.0, 0.4)
    velocity = np.array([1.3, 0.0])
    tracker, times, truth, _ = _walk(seed, segments, [-4.5, 1.5], velocity, 7.0, robot)
    (history,) = tracker.histories()
    assert history.hit.all() and history.t_s[0] == 0.0 and len(history) == len(times)
    error = np.hypot(*(history.xy_w_m - truth).T)
    settled = history.t_s >= 0.5                         # the velocity starts unknown (0)
    speed_error = np.hypot(*(history.v_w_m_s[settled] - velocity).T)
    assert np.sqrt(np.mean(error ** 2)) < 0.005           # measured 2.2-2.4 mm
    assert np.sqrt(np.mean(speed_error ** 2)) < 0.05      # measured 17-19 mm/s
    assert speed_error.max() < 0.15                       # measured 38-59 mm/s
    sigma_x = np.sqrt(history.covariance[:, 0, 0])
    assert 0.03 < sigma_x[0] < 0.031 and np.all(sigma_x[1:] < 0.03)   # sigma_z + the fit's
    assert np.sqrt(np.mean(error ** 2)) < sigma_x[-1]     # the filter does not overclaim


@pytest.mark.parametrize(("seed", "box_length_m", "gap_s"),
                         [(0, 1.1, 1.0), (1, 1.1, 1.0), (2, 1.1, 1.0), (3, 1.3, 1.28)])
def test_a_walk_behind_a_box_keeps_one_track_through_the_gap(seed, box_length_m, gap_s):
    segments = _room((0.0, 1.5, box_length_m, 0.4))      # a fixture between robot and path
    robot = Pose2D(0.0, -1.0, math.pi / 2)
    velocity = np.array([1.3, 0.0])
    tracker, times, truth, seen = _walk(seed, segments, [-4.5, 3.0], velocity, 7.0, robot)
    hidden = times[seen == 0]
    assert hidden.max() - hidden.min() + SWEEP_S == pytest.approx(gap_s)   # one gap
    assert np.diff(hidden) == pytest.approx(SWEEP_S)
    (history,) = tracker.histories()                     # one track, never duplicated
    assert history.t_s[0] == 0.0 and history.t_s[-1] == times[-1]
    during = (history.t_s >= hidden.min()) & (history.t_s <= hidden.max())
    assert not history.hit[during].any() and history.hit[~during].all()
    # coasting on the velocity of the last hits: measured 5.4-7.8 cm off after 1-1.3 s
    assert np.hypot(*(history.xy_w_m[during] - truth[during]).T).max() < 0.15
    after = history.t_s > hidden.max() + 0.5
    assert np.hypot(*(history.xy_w_m[after] - truth[after]).T).max() < 0.01


def test_returns_on_walls_and_boxes_never_become_a_track():
    """A robot turning on the spot in a room with boxes, its returns placed with a pose
    that is 3 cm and 0.5 deg off: no track, and no detection on a straight wall."""
    segments = _room((2.0, 1.0, 0.4, 0.4), (-3.0, -2.0, 1.6, 0.6), (-1.0, 2.5, 1.0, 0.8))
    sim = LaserScannerSim(LASER, np.random.default_rng(6))
    tracker = PeopleTracker(_map(segments))
    detections = 0
    for k in range(250):                                   # 10 s
        t = k * SWEEP_S
        robot = Pose2D(0.5, -0.5, 0.3 * t)
        believed = Pose2D(robot.x + 0.03, robot.y - 0.02, robot.theta + math.radians(0.5))
        tracker.update(t, _sweep(sim, t, robot, segments, [], believed), believed.position)
        detections += len(tracker.detections)
    assert tracker.histories() == () and detections == 0


def test_two_people_far_apart_give_two_tracks_and_the_person_is_the_older():
    segments = _room()
    sim = LaserScannerSim(LASER, np.random.default_rng(7))
    tracker = PeopleTracker(_map(segments))
    robot = Pose2D(0.0, 0.0, 0.0)
    for k in range(100):
        t = k * SWEEP_S
        people = [(-3.0 + 0.8 * t, 2.0)] + ([(3.0, -2.0 + 0.5 * (t - 1.0))] if t >= 1.0 else [])
        tracker.update(t, _sweep(sim, t, robot, segments, people), robot.position)
    assert [t.track_id for t in tracker.tracks] == [0, 1]
    first, second = tracker.tracks
    assert math.dist(first.xy_w_m, (-3.0 + 0.8 * 3.96, 2.0)) < 0.02
    assert math.dist(second.xy_w_m, (3.0, -2.0 + 0.5 * 2.96)) < 0.02
    assert tracker.person().track_id == 0 and first.hits > second.hits
    assert len(tracker.histories()) == 2


def test_no_clusters_or_many_clusters_do_not_break_the_tracker():
    tracker = PeopleTracker(_map(np.zeros((0, 2, 2))))
    rng = np.random.default_rng(8)
    assert tracker.person() is None and tracker.person_history() is None
    for k in range(50):
        centres = rng.uniform(-5.0, 5.0, (k % 7, 2)) if k % 2 else np.zeros((0, 2))
        tracker.track(k * SWEEP_S, centres)
    assert tracker.person() is None                       # random clutter confirms nothing
    for k in range(50, 60):
        tracker.track(k * SWEEP_S, np.array([[1.0, 1.0], [-2.0, 3.0], [4.0, -1.0]]))
    assert len(tracker.tracks) == 3 and tracker.person().track_id == min(
        t.track_id for t in tracker.tracks)
