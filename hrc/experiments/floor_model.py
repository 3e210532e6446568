"""What the controller is told about the floor each control cycle.

``ideal``  - the true floor: exact belt location and speed (the moving-floor issue's setting).
``sensed`` - the robot's own estimate (:class:`navstack.sensing.belt_perception.BeltPerception`)
             from the simulated encoder link and floor cameras, starting from a belt map that
             may be off by ``map_error_m`` across the belt.

The sensed model also logs what the estimators did, for the metrics and figures.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Protocol

import numpy as np

from hrc.world.physics import MovingFloorWorld
from hrc.world.sensors import SensorsConfig, SimulatedSensors
from navstack.geometry import Pose2D, Twist2D
from navstack.sensing.belt_perception import BeltPerception, BeltPerceptionConfig
from navstack.surface import Belt, Surface

SENSING_MODES = ("ideal", "sensed")
EDGE_INDEX = {"alpha": 0, "beta": 1}


class FloorModel(Protocol):
    def update(self, t_s: float, world: MovingFloorWorld, pose_w: Pose2D,
               twist_w: Twist2D) -> Surface: ...

    def belt_speed(self, t_s: float) -> tuple[float, float]:
        """(speed m/s, 1-sigma m/s) of the belt as the robot knows it."""
        ...

    def belt_speed_fresh(self, t_s: float) -> bool:
        """Whether that speed rests on a recent enough measurement."""
        ...

    def arrays(self) -> dict[str, np.ndarray]: ...


class IdealFloor:
    """The controller is handed the true floor."""

    def __init__(self, truth: Surface) -> None:
        self.truth = truth

    def update(self, t_s: float, world: MovingFloorWorld, pose_w: Pose2D,
               twist_w: Twist2D) -> Surface:
        return self.truth

    def belt_speed(self, t_s: float) -> tuple[float, float]:
        return self.truth.belts[0].speed.speed_at(t_s), 0.0

    def belt_speed_fresh(self, t_s: float) -> bool:
        return True

    def arrays(self) -> dict[str, np.ndarray]:
        return {}


def shifted_belt_map(belt: Belt, map_error_m: float) -> Belt:
    """The belt as a static map with its location off by ``map_error_m`` along y_B."""
    frame = belt.frame_w.compose(Pose2D(0.0, map_error_m, 0.0))
    return Belt(frame, belt.width_m, belt.speed, belt.start_m, belt.end_m, belt.name)


class SensedFloor:
    """The controller is handed the robot's estimate of the floor, from simulated sensors."""

    def __init__(self, truth: Surface, sensors: SensorsConfig, perception: BeltPerceptionConfig,
                 map_error_m: float, rng: np.random.Generator) -> None:
        self.sensors = SimulatedSensors(sensors, truth, rng)
        self.perception = BeltPerception(shifted_belt_map(truth.belts[0], map_error_m),
                                         perception)
        self._newest_stamp_s = -np.inf
        self._log: defaultdict[str, list] = defaultdict(list)

    def update(self, t_s: float, world: MovingFloorWorld, pose_w: Pose2D,
               twist_w: Twist2D) -> Surface:
        def wanted(camera: int) -> bool:          # the robot asks with its own pose estimate
            return self.perception.wants_frame(camera, pose_w)

        readings = self.sensors.poll(t_s, world.pose_w, world.twist_w, wanted)
        for message in readings.belt_speed:
            self._newest_stamp_s = max(self._newest_stamp_s, message.stamp_s)
            self.perception.on_belt_speed(message)
        for image in readings.images:
            self._record_image(image.camera, t_s, world,
                               self.perception.on_floor_image(image, pose_w, twist_w))
        self._record_tick(t_s)
        return self.perception.surface(t_s)

    def belt_speed(self, t_s: float) -> tuple[float, float]:
        estimate = self.perception.speed(t_s)
        return estimate.speed_m_s, estimate.sigma_m_s

    def belt_speed_fresh(self, t_s: float) -> bool:
        return self.perception.speed(t_s).fresh

    def _record_tick(self, t_s: float) -> None:
        speed = self.perception.speed(t_s)
        edges = self.perception.edge_estimator
        log = self._log
        log["sense_t_s"].append(t_s)
        log["speed_estimate_m_s"].append(speed.speed_m_s)
        log["speed_sigma_m_s"].append(speed.sigma_m_s)
        log["speed_fresh"].append(speed.fresh)
        log["speed_running"].append(speed.running)
        log["newest_delivered_stamp_s"].append(self._newest_stamp_s)
        log["edge_offset_m"].append(edges.offset_y_m.copy())
        log["edge_sigma_m"].append(edges.sigma_m)            # a new array each time

    def _record_image(self, camera: int, t_s: float, world: MovingFloorWorld, result) -> None:
        log = self._log
        for update in result.edge_updates:
            log["edge_update_t_s"].append(t_s)
            log["edge_update_edge"].append(EDGE_INDEX[update.edge])
            log["edge_update_camera"].append(camera)
        if result.motion is not None:
            true_pose = self.perception.camera_pose_w(camera, world.pose_w)
            log["flow_t_s"].append(t_s)
            log["flow_camera"].append(camera)
            log["flow_camera_xy_w"].append(true_pose.position)
            log["flow_velocity_w"].append(np.asarray(result.motion.velocity_w, dtype=float))
            moving = result.motion.moving
            log["flow_moving"].append(-1 if moving is None else int(moving))

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: np.asarray(values) for name, values in self._log.items()}


def make_floor_model(sensing: str, truth: Surface, sensors: SensorsConfig,
                     perception: BeltPerceptionConfig, map_error_m: float,
                     rng: np.random.Generator) -> FloorModel:
    if sensing == "ideal":
        return IdealFloor(truth)
    if sensing == "sensed":
        return SensedFloor(truth, sensors, perception, map_error_m, rng)
    raise ValueError(f"sensing: expected one of {SENSING_MODES}, got {sensing!r}")
