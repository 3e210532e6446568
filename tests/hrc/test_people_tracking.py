"""The people tracker in the closed loop: the robot stands at Start in the default workstation
while a person walks past it at 1.3 m/s; the simulated S300s scan her, the walls, fixtures
and the cars passing on the belt, and the EKF places the returns. One track, centimetre
accuracy, and a trajectory of her walk."""

from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest

from hrc.experiments.closed_loop import ClosedLoop, RunSpec, SimulationConfig
from hrc.experiments.localizer import EkfLocalizer
from hrc.layout import Layout, default_layout_path, load_layout
from humans.trajectory import Trajectory
from navstack.geometry import Twist2D
from navstack.perception.people import PeopleTracker

SPEED_M_S = 1.3
# the table goal, the line downstream, the parts rack (W, m): past the robot's front and side
WAYPOINTS_W = np.array([[-1.9, -1.9], [1.8, -0.5], [1.9, -3.7]])
STAND_S = 0.5                       # she stands this long at the first and the last waypoint
RADIUS_M = 0.25


def _walker(t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Her position (2,) and velocity (2,) in W at t_s: stand, walk the legs, stand."""
    legs = np.diff(WAYPOINTS_W, axis=0)
    lengths = np.hypot(*legs.T)
    s = (t_s - STAND_S) * SPEED_M_S
    for leg, length, start in zip(legs, lengths, WAYPOINTS_W[:-1], strict=True):
        if 0.0 <= s < length:
            direction = leg / length
            return start + direction * s, direction * SPEED_M_S
        s -= length
    return (WAYPOINTS_W[0] if t_s < STAND_S else WAYPOINTS_W[-1]).copy(), np.zeros(2)


def _turn_times_s() -> np.ndarray:
    """When her velocity jumps: start, the corner, the stop."""
    lengths = np.hypot(*np.diff(WAYPOINTS_W, axis=0).T)
    return STAND_S + np.concatenate([[0.0], np.cumsum(lengths)]) / SPEED_M_S


@dataclass
class _Station:
    """The layout as the laser sees it, with her disc."""

    layout: Layout
    xy_w: np.ndarray

    def static_map(self):
        return self.layout.static_map()

    def obstacle_segments_w(self, p_b_m: float) -> np.ndarray:
        return self.layout.obstacle_segments_w(p_b_m)

    def obstacle_circles_w(self) -> np.ndarray:
        return np.array([[self.xy_w[0], self.xy_w[1], RADIUS_M]])


@cache
def _run(seed: int) -> tuple[PeopleTracker, dict[float, np.ndarray]]:
    """The robot stands at Start with the EKF; (the tracker, her true position per sweep)."""
    layout = load_layout(default_layout_path())
    station = _Station(layout, _walker(0.0)[0])
    loop = ClosedLoop(layout.surface(), layout.start_w, SimulationConfig(),
                      RunSpec(seed=seed, belt_width_m=layout.belt.width_m), np.zeros(4),
                      station)
    localizer = loop.localizer
    assert isinstance(localizer, EkfLocalizer)
    tracker = PeopleTracker(layout.static_map())
    truth: dict[float, np.ndarray] = {}

    def stand_and_track(t_s, pose_w):
        points = localizer.take_scan_points_w()
        if points is not None:            # the sweep at t_s saw her where she is at t_s
            truth[t_s] = station.xy_w.copy()
            tracker.update(t_s, points, pose_w.position, localizer.ekf.p_b_m)
        station.xy_w = _walker(t_s + loop.control_period_s)[0]   # where the next cycle sees her
        return Twist2D()

    loop.run(_turn_times_s()[-1] + STAND_S, stand_and_track)
    return tracker, truth


@pytest.mark.parametrize("seed", [0, 1])
def test_a_walk_past_the_standing_robot_is_one_track_within_centimetres(seed):
    tracker, truth = _run(seed)
    (history,) = tracker.histories()      # no track on walls, fixtures, columns or cars
    assert history.hit.all() and len(history) >= len(truth) - 3   # confirmed at once
    true_xy = np.array([truth[t] for t in history.t_s])
    error = np.hypot(*(history.xy_w_m - true_xy).T)
    true_v = np.array([_walker(t)[1] for t in history.t_s])
    since_turn = np.min(np.abs(history.t_s[:, None] - _turn_times_s()[None]), axis=1)
    steady = since_turn > 0.5               # 0.5 s after a start, the corner or the stop
    speed_error = np.hypot(*(history.v_w_m_s[steady] - true_v[steady]).T)
    assert np.sqrt(np.mean(error ** 2)) < 0.05                # measured 9.7-10.0 mm
    assert error.max() < 0.1                                  # past the corner: 5.0-5.3 cm
    assert np.sqrt(np.mean(speed_error ** 2)) < 0.15          # measured 12-14 mm/s
    assert speed_error.max() < 0.15                           # measured 25-32 mm/s
    assert tracker.person().track_id == history.track_id


def test_her_track_makes_a_trajectory_of_her_walk():
    tracker, _ = _run(0)
    history = tracker.person_history()
    walk = Trajectory(f"track-{history.track_id}", history.t_s, history.xy_w_m, "laser")
    true_length = float(np.hypot(*np.diff(WAYPOINTS_W, axis=0).T).sum())
    assert walk.path_length_m == pytest.approx(true_length, rel=0.03)
    assert np.hypot(*(walk.end_m - WAYPOINTS_W[-1])) < 0.03
    walking = walk.between(STAND_S + 0.5, _turn_times_s()[1] - 0.2)
    assert walking.mean_speed_m_s == pytest.approx(SPEED_M_S, abs=0.05)
