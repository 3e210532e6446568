"""The scripted worker: walking speed, dwelling, giving way to the robot."""

from __future__ import annotations

import numpy as np
import pytest

from hrc.world.worker import ScriptedWorker, WorkerConfig
from navstack.geometry import Pose2D

ROUND = (("W", 0.0, 0.0), ("W", 4.0, 0.0), ("I", 0.0, -1.4))
FAR = np.array([[20.0, 20.0], [19.0, 20.0], [19.0, 19.0], [20.0, 19.0]])   # robot far away


def _worker(**kwargs) -> ScriptedWorker:
    config = WorkerConfig(dwell_min_s=1.0, dwell_max_s=1.0, **kwargs)
    return ScriptedWorker(config, lambda p_b: Pose2D(p_b, 2.5, 0.0),
                          np.random.default_rng(0), ROUND)


def test_walks_at_its_speed_after_dwelling():
    worker = _worker(speed_m_s=1.2)
    for _ in range(100):                   # 1 s of dwell
        worker.step(0.01, 0.0, FAR)
    assert worker.position_w == pytest.approx([0.0, 0.0])
    for _ in range(200):                   # then 2 s of walking
        worker.step(0.01, 0.0, FAR)
    assert worker.position_w[0] == pytest.approx(2.4, abs=0.02)


def test_car_frame_waypoints_follow_the_car():
    worker = _worker(speed_m_s=3.0)
    for _ in range(500):                  # dwell, walk 4 m, dwell, walk 3.7 m: 4.6 s, dwell
        worker.step(0.01, 1.0, FAR)       # the car's centre at (1.0, 2.5): target (1.0, 1.1)
    assert worker.position_w == pytest.approx([1.0, 1.1], abs=1e-6)


def test_stops_for_the_robot_ahead_then_gives_way():
    worker = _worker(speed_m_s=1.0, give_way_s=3.0)
    robot = np.array([[2.6, 0.3], [2.0, 0.3], [2.0, -0.3], [2.6, -0.3]])   # in its path
    for _ in range(300):
        worker.step(0.01, 0.0, robot)
    stopped_at = worker.position_w.copy()
    assert worker.gap_m(robot) == pytest.approx(0.6, abs=0.02)
    for _ in range(150):
        worker.step(0.01, 0.0, robot)
    assert worker.position_w == pytest.approx(stopped_at)     # still waiting
    for _ in range(300):
        worker.step(0.01, 0.0, robot)
    # it gave up (4, 0) and walked on to the car's point instead, where it now dwells
    assert worker.index == 2
    assert worker.position_w == pytest.approx([0.0, 1.1], abs=1e-6)
