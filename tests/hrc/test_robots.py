"""Both robot kinds in the same closed loop: the free swerve base and the carriage on a rail."""

import math

import numpy as np
import pytest

from hrc.experiments.closed_loop import ClosedLoop, RunSpec, SimulationConfig, simulate
from hrc.experiments.robots import FREE, LinearRobot
from navstack.geometry import Pose2D
from navstack.rail import RailAxis
from navstack.surface import Belt, SpeedSchedule, Surface
from navstack.tracking import StraightLine

SURFACE = Surface((Belt(Pose2D(0.0, 0.0, 0.0), 2.0, SpeedSchedule.constant(0.0789)),))
AXIS = RailAxis((-3.0, -1.5), (3.0, -1.5))          # on the static floor, along the belt
START = AXIS.pose_w(0.5)


@pytest.mark.parametrize("localization", ["ekf", "truth"])
def test_the_carriage_follows_a_line_along_its_rail_in_the_closed_loop(localization):
    goal = AXIS.position_w(4.5)
    path = StraightLine(START, (float(goal[0]), float(goal[1])), 0.5, t_start_s=0.5)
    log = simulate(path, SURFACE, START, path.duration_s + 3.0, SimulationConfig(),
                   RunSpec(localization=localization), robot=LinearRobot(AXIS))
    s_m, r_m = AXIS.local_coordinates(log["pose"][:, :2])
    assert abs(s_m[-1] - 4.5) < 0.01                       # at the goal, within 1 cm
    assert np.abs(r_m).max() < 1e-6                        # never off its axis
    assert np.abs(log["pose"][:, 2] - AXIS.carriage_heading_rad).max() < 1e-6
    assert np.abs(log["speed_m_s"]).max() <= 0.55         # the path's 0.5 m/s + feedback
    assert not log["footprint_on_belt"].any()


def test_a_twist_across_the_rail_does_not_move_the_carriage_off_it():
    loop = ClosedLoop(SURFACE, START, SimulationConfig(), RunSpec(), robot=LinearRobot(AXIS))
    from navstack.geometry import Twist2D

    loop.run(5.0, lambda t_s, estimate: Twist2D(0.3, 0.4, 0.2))   # 0.3 m/s of it along
    s_m, r_m = AXIS.local_coordinates(loop.world.pose_w.position)
    assert abs(r_m) < 1e-9
    assert 0.5 + 0.3 * 4.0 < s_m < 0.5 + 0.3 * 5.0          # moved along at about 0.3 m/s
    assert loop.localizer.take_scan_points_w() is not None  # its scanners sweep


def test_the_free_robot_is_the_default_and_its_log_is_unchanged():
    path = StraightLine(Pose2D(0.0, -1.5, math.pi / 2), (0.0, 3.5), 0.3, t_start_s=0.5)
    log = simulate(path, SURFACE, path.start_w, 4.0, SimulationConfig(), RunSpec())
    again = simulate(path, SURFACE, path.start_w, 4.0, SimulationConfig(), RunSpec(),
                     robot=FREE)
    assert {"wheel_xy_w", "steer_rad", "drive_cmd_rad_s"} <= set(log)
    assert np.array_equal(log["pose"], again["pose"])
