"""A person replaying an episode: following it exactly, pausing for the robot on her path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hrc.layout import load_layout
from hrc.world.playback import PlaybackConfig, PlaybackPerson
from humans.episodes import Episode, Goal, Walk
from humans.library import MotionLibrary, TaskConfig, make_episode
from humans.trajectory import Trajectory

LAYOUT = Path(__file__).resolve().parents[2] / "data" / "layouts" / "workstation.toml"
DT_S = 0.01


def _line_episode() -> Episode:
    """2 s at (0, 0), a walk to (4, 0) at 1 m/s departing at 2 s, 2 s there: 8 s at 10 Hz."""
    t = np.arange(81) / 10.0
    x = np.clip(t - 2.0, 0.0, 4.0)
    trace = Trajectory("p", t, np.stack([x, np.zeros_like(x)], axis=1), "line")
    return Episode(trace, (Goal("a", 0.0, 0.0), Goal("b", 4.0, 0.0)), (Walk(0, 1, 2.0, 6.0),))


def _square(x_m: float, y_m: float, half_m: float = 0.3) -> np.ndarray:
    """A robot footprint, corners counter-clockwise."""
    return np.array([[x_m + half_m, y_m + half_m], [x_m - half_m, y_m + half_m],
                     [x_m - half_m, y_m - half_m], [x_m + half_m, y_m - half_m]])


def _run(person: PlaybackPerson, footprint_at, limit_s: float = 60.0) -> list[float]:
    """Step until done; the progress clock after every step."""
    progress = []
    for k in range(int(limit_s / DT_S)):
        if person.done:
            break
        person.step(DT_S, footprint_at(k * DT_S))
        progress.append(person.progress_s)
    return progress


@pytest.mark.parametrize("robot", [None, _square(20.0, 20.0)])
def test_without_a_robot_in_the_way_she_follows_the_episode_exactly(robot):
    episode = _line_episode()
    person = PlaybackPerson(episode)
    assert person.position_w == pytest.approx([0.0, 0.0], abs=0.0)
    for k in range(1, 900):
        person.step(DT_S, robot)
        expected = episode.trajectory.position_at(min(k * DT_S, 8.0))[0]
        assert person.position_w == pytest.approx(expected, abs=1e-9)
    assert person.done
    assert person.task_time_s == pytest.approx(8.0, abs=1e-9)
    assert person.paused_s == 0.0 and person.pauses == 0


PATIENT = PlaybackConfig(patience_s=600.0)      # she never squeezes past


def test_a_robot_standing_on_her_path_makes_her_pause_until_it_leaves():
    person = PlaybackPerson(_line_episode(), PATIENT)
    robot = _square(3.0, 0.0)                 # near side at x = 2.7 m
    progress = np.array(_run(person, lambda t: robot if t < 9.0 else None))
    # she stops once her path 1.5 m ahead comes within 0.3 m of her body: x + 1.5 = 2.7 - 0.55
    stopped = progress[int(5.0 / DT_S)]
    assert 2.0 + 0.65 - 0.02 <= stopped <= 2.0 + 0.65 + 0.01
    assert np.ptp(progress[int(3.0 / DT_S):int(8.9 / DT_S)]) == 0.0      # standing still
    assert person.pauses == 1
    assert person.paused_s == pytest.approx(9.0 - stopped, abs=DT_S + 1e-9)
    assert person.task_time_s == pytest.approx(8.0 + person.paused_s, abs=DT_S)
    assert person.position_w == pytest.approx([4.0, 0.0], abs=1e-9)


def test_every_pause_is_counted():
    person = PlaybackPerson(_line_episode(), PATIENT)
    robot = _square(3.0, 0.0)
    _run(person, lambda t: robot if t < 4.0 or 5.0 <= t < 6.0 else None)
    assert person.pauses == 2
    assert person.task_time_s == pytest.approx(8.0 + person.paused_s, abs=DT_S)
    assert person.paused_s == pytest.approx((4.0 - 2.65) + 1.0, abs=2 * DT_S)


@pytest.mark.parametrize(("edge_y_m", "pauses"), [(0.25 + 0.3 + 0.02, 0), (0.25 + 0.3 - 0.02, 1)])
def test_a_robot_beside_her_path_stops_her_only_within_the_clearance(edge_y_m, pauses):
    person = PlaybackPerson(_line_episode(), PlaybackConfig(clearance_m=0.3, patience_s=600.0))
    robot = _square(2.0, edge_y_m + 0.3)
    _run(person, lambda t: robot if t < 12.0 else None)
    assert person.pauses == pauses
    if not pauses:
        assert person.task_time_s == pytest.approx(8.0, abs=1e-9)
    else:
        assert person.task_time_s == pytest.approx(8.0 + person.paused_s, abs=DT_S)
        assert person.paused_s > 12.0 - 3.0


def test_while_working_at_a_goal_she_does_not_pause():
    person = PlaybackPerson(_line_episode(), PlaybackConfig(look_ahead_s=1.5))
    robot = _square(0.7, 0.0)                 # on her way, 0.15 m gap while she works
    progress = np.array(_run(person, lambda t: robot if t < 5.0 else None))
    # she works on until her departure (2 s) is within the look-ahead, then waits
    assert progress[int(0.49 / DT_S)] == pytest.approx(0.5, abs=2 * DT_S)
    assert progress[int(4.9 / DT_S)] == pytest.approx(0.5, abs=2 * DT_S)
    assert person.pauses == 1


def test_a_robot_close_behind_her_does_not_freeze_her():
    person = PlaybackPerson(_line_episode())
    robot = _square(-0.6, 0.0)                # 0.05 m from her body at the start, behind her
    _run(person, lambda t: robot)
    assert person.pauses == 0
    assert person.task_time_s == pytest.approx(8.0, abs=1e-9)


def test_circle_is_her_position_and_radius():
    person = PlaybackPerson(_line_episode(), PlaybackConfig(radius_m=0.3))
    for _ in range(300):
        person.step(DT_S, None)
    assert person.circle_w() == pytest.approx(np.array([[1.0, 0.0, 0.3]]), abs=1e-9)
    assert person.circle_w().shape == (1, 3)


def test_she_replays_a_workstation_episode():
    t = np.arange(101) / 10.0
    walk = Trajectory("w", t, np.stack([1.3 * t, 0.1 * np.sin(np.pi * t / 10.0)], axis=1))
    goals = load_layout(LAYOUT).human_goals
    episode = make_episode(MotionLibrary([walk], goals), TaskConfig(),
                           np.random.default_rng(0))
    assert [g.name for g in episode.goals] == ["rack", "table", "line-upstream",
                                               "line-downstream"]
    person = PlaybackPerson(episode)
    duration_s = episode.trajectory.duration_s
    for k in range(1, int(duration_s / 0.05) + 2):
        person.step(0.05, None)
        expected = episode.trajectory.position_at(min(k * 0.05, duration_s))[0]
        assert person.position_w == pytest.approx(expected, abs=1e-9)
    assert person.done and person.task_time_s == pytest.approx(duration_s, abs=1e-9)
    for w in episode.walks:
        assert np.hypot(*(episode.trajectory.position_at(w.arrive_s)[0]
                          - episode.goals[w.end_goal].xy_m)) < 1e-3


def test_after_her_patience_she_squeezes_past_a_robot_beside_her_path():
    # the robot's edge 0.15 m from her body's edge: inside the 0.3 m clearance, outside the
    # 0.05 m she keeps when squeezing; it never moves
    person = PlaybackPerson(_line_episode(), PlaybackConfig(patience_s=3.0))
    robot = _square(2.0, 0.25 + 0.15 + 0.3)
    _run(person, lambda t: robot)
    assert person.done and person.pauses == 1
    assert person.paused_s == pytest.approx(3.0, abs=DT_S + 1e-9)
    assert person.task_time_s == pytest.approx(8.0 + 3.0, abs=DT_S + 1e-9)


def test_a_robot_on_her_path_holds_her_however_patient():
    person = PlaybackPerson(_line_episode(), PlaybackConfig(patience_s=1.0))
    robot = _square(3.0, 0.0)
    progress = _run(person, lambda t: robot, limit_s=30.0)
    assert not person.done and person.paused
    # squeezing, she comes on until her path ahead is 0.05 m from the robot's near side
    assert progress[-1] == pytest.approx(2.0 + 2.7 - 1.5 - 0.25 - 0.05, abs=0.02)
