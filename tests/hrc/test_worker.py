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


def test_waits_for_the_robot_ahead_then_walks_round_it():
    """A robot stands across her path (a little to one side): she stops yield_distance_m
    before it, waits give_way_s, then walks round it - never nearer than she stopped - and
    reaches her waypoint (4, 0): a bounded wait, not a deadlock."""
    worker = _worker(speed_m_s=1.0, give_way_s=3.0)
    robot = np.array([[2.6, 0.4], [2.0, 0.4], [2.0, -0.2], [2.6, -0.2]])   # in its path
    gaps, positions = [], []
    for _ in range(1500):
        worker.step(0.01, 0.0, robot)
        gaps.append(worker.gap_m(robot))
        positions.append(worker.position_w.copy())
    first_stop = next(k for k in range(101, 1500) if np.allclose(positions[k], positions[k - 1]))
    # 1 s dwell, then 1.15 m of walk to a gap of 0.6 m; she stands there for give_way_s
    assert gaps[first_stop] == pytest.approx(0.6, abs=0.02)
    assert np.allclose(positions[first_stop], positions[first_stop + 280])
    assert min(gaps) >= 0.6 - 0.02
    assert min(np.hypot(p[0] - 4.0, p[1]) for p in positions) < 1e-6, "she reached (4, 0)"
    # round the nearer end: below the robot (its centre is above her path)
    assert min(p[1] for p in positions) < -0.7


def test_head_on_she_goes_round_the_nearer_end():
    worker = _worker(speed_m_s=1.0, give_way_s=1.0)
    robot = np.array([[2.6, 0.2], [2.0, 0.2], [2.0, -0.4], [2.6, -0.4]])   # centre below
    positions = []
    for _ in range(1500):
        worker.step(0.01, 0.0, robot)
        positions.append(worker.position_w.copy())
    reached = next(k for k, p in enumerate(positions) if np.hypot(p[0] - 4.0, p[1]) < 1e-6)
    ys = [p[1] for p in positions[:reached]]
    assert max(ys) > 0.7 and min(ys) >= -1e-9     # above it, the shorter way round
