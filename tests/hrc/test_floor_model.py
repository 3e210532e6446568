"""The sensed floor model: what it logs each cycle, when it renders, what it hands over."""

import math

import numpy as np
import pytest

from hrc.experiments.floor_model import SensedFloor
from hrc.world.sensors import SensorsConfig, SimulatedSensors
from navstack.geometry import Pose2D, Twist2D
from navstack.sensing.belt_perception import BeltPerceptionConfig
from navstack.sensing.optic_flow import OpticFlowConfig
from navstack.surface import Belt, SpeedSchedule, Surface

START_Y_M = -1.2                  # the robot's centre; the front cameras 0.22 m nearer the belt
TRUTH = Surface((Belt(Pose2D(0.0, 0.0, 0.0), 1.5, SpeedSchedule.constant(0.0789)),))
TICK_ARRAYS = ("sense_t_s", "speed_estimate_m_s", "speed_sigma_m_s", "speed_fresh",
               "speed_running", "newest_delivered_stamp_s", "edge_offset_m", "edge_sigma_m")


class _World:
    """The robot driving across the belt's alpha edge at 0.1 m/s; counts pose reads."""

    def __init__(self) -> None:
        self.t_s, self.reads = 0.0, 0

    @property
    def pose_w(self) -> Pose2D:
        self.reads += 1
        return Pose2D(0.0, START_Y_M + 0.1 * self.t_s, 0.0)

    @property
    def twist_w(self) -> Twist2D:
        return Twist2D(0.0, 0.1, 0.0)


def _drive(floor: SensedFloor, world: _World, from_s: float, to_s: float) -> None:
    """Control cycles at 25 Hz over [from_s, to_s), the pose estimate exact."""
    for k in range(round(from_s * 25.0), round(to_s * 25.0)):
        world.t_s = k / 25.0
        pose = Pose2D(0.0, START_Y_M + 0.1 * world.t_s, 0.0)
        floor.update(world.t_s, world, pose, Twist2D(0.0, 0.1, 0.0))


def _floor(flow: bool = False, seed: int = 0) -> SensedFloor:
    perception = BeltPerceptionConfig(optic_flow=OpticFlowConfig(enabled=flow))
    return SensedFloor(TRUTH, SensorsConfig(), perception, 0.02, np.random.default_rng(seed))


def test_logs_one_row_per_cycle_and_the_edge_updates():
    floor, world = _floor(), _World()
    _drive(floor, world, 0.0, 18.0)
    log = floor.arrays()
    n = 18 * 25
    assert all(log[name].shape[0] == n for name in TICK_ARRAYS)
    assert log["edge_offset_m"].shape == log["edge_sigma_m"].shape == (n, 2)
    assert log["speed_fresh"].dtype == bool and log["speed_running"].dtype == bool
    assert np.all(np.diff(log["sense_t_s"]) > 0)
    assert len(log["edge_update_t_s"]) >= 1                 # the alpha edge was crossed
    first = np.searchsorted(log["sense_t_s"], log["edge_update_t_s"][0])
    assert log["edge_offset_m"][first - 1, 0] == 0.0         # in the map, 2 cm off
    assert abs(log["edge_offset_m"][-1, 0] + 0.02) < 0.005   # corrected
    assert np.all(np.diff(log["edge_sigma_m"][:, 0]) <= 0)
    assert log["speed_estimate_m_s"][-1] == pytest.approx(0.0789, abs=0.003)


def test_renders_only_frames_an_edge_could_pass_and_reads_the_true_pose_only_then():
    floor, world = _floor(), _World()
    _drive(floor, world, 0.0, 3.0)            # cameras 0.68-0.98 m from the edge: none asks
    assert world.reads == 0 and "edge_update_t_s" not in floor.arrays()
    _drive(floor, world, 3.0, 18.0)
    assert world.reads > 0


def test_wanted_cameras_are_those_each_asked_for():
    floor = _floor()
    perception = floor.perception
    for y in np.linspace(-0.8, 2.3, 63):
        for theta in (0.0, 0.7, -2.0):
            pose = Pose2D(0.3, float(y), theta)
            assert perception.wanted_cameras(pose) == [
                i for i in range(4) if perception.wants_frame(i, pose)]
    flow = _floor(flow=True).perception
    assert flow.wanted_cameras(Pose2D(0.0, 30.0, 0.0)) == [0, 1, 2, 3]


def test_surface_is_reused_while_nothing_changed():
    floor, world = _floor(), _World()
    _drive(floor, world, 0.0, 1.0)
    t = 0.96
    first = floor.perception.surface(t)
    assert floor.perception.surface(t) is first
    later = floor.perception.surface(t + 0.04)
    belt = later.belts[0]
    assert belt.speed.speed_at(0.0) == pytest.approx(floor.belt_speed(t + 0.04)[0])
    assert math.isclose(belt.frame_w.y, floor.perception.edge_estimator.offset_y_m[0] + 0.02)
    assert later is not first


def test_sensor_poll_is_its_parts():
    """poll = the encoder's messages + the frame that is due, of the cameras wanted."""
    whole = SimulatedSensors(SensorsConfig(), TRUTH, np.random.default_rng(4))
    parts = SimulatedSensors(SensorsConfig(), TRUTH, np.random.default_rng(4))
    pose, twist = Pose2D(0.1, -0.2, 0.3), Twist2D(0.0, 0.1, 0.0)
    for k in range(30):
        t = k / 25.0
        readings = whole.poll(t, pose, twist, lambda i: i in (0, 2))
        assert readings.belt_speed == parts.belt_speed_messages(t)
        images = parts.take_frame(t, [0, 2], pose, twist) if parts.frame_due(t) else ()
        assert [im.camera for im in readings.images] == [im.camera for im in images]
        assert all(np.array_equal(a.pixels, b.pixels)
                   for a, b in zip(readings.images, images, strict=True))
    assert parts.take_frame(2.0, [], None, None) == ()
