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
from navstack.sensing.belt_speed import BeltSpeedEstimate
from navstack.surface import Belt, Surface

SENSING_MODES = ("ideal", "sensed")
EDGE_INDEX = {"alpha": 0, "beta": 1}
EdgeState = tuple[tuple[float, ...], tuple[float, ...]]     # (offsets m, sigmas m) of the edges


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
        self._ticks: list[tuple[float, BeltSpeedEstimate, float, EdgeState]] = []
        self._edge_state: tuple[int, EdgeState] = (-1, ((), ()))   # (revision, state)

    def update(self, t_s: float, world: MovingFloorWorld, pose_w: Pose2D,
               twist_w: Twist2D) -> Surface:
        perception = self.perception
        for message in self.sensors.belt_speed_messages(t_s):
            self._newest_stamp_s = max(self._newest_stamp_s, message.stamp_s)
            perception.on_belt_speed(message)
        if self.sensors.frame_due(t_s):
            self._take_frame(t_s, world, pose_w, twist_w)
        self._ticks.append((t_s, perception.speed(t_s), self._newest_stamp_s,
                            self._edges_now()))
        return perception.surface(t_s)

    def _take_frame(self, t_s: float, world: MovingFloorWorld, pose_w: Pose2D,
                    twist_w: Twist2D) -> None:
        """Render the cameras the robot asks for (with its own pose estimate), and fuse them;
        the true pose is read from the world only when an image is rendered."""
        cameras = self.perception.wanted_cameras(pose_w)
        truth = (world.pose_w, world.twist_w) if cameras else (None, None)
        for image in self.sensors.take_frame(t_s, cameras, *truth):
            self._record_image(image.camera, t_s, world,
                               self.perception.on_floor_image(image, pose_w, twist_w))

    def belt_speed(self, t_s: float) -> tuple[float, float]:
        estimate = self.perception.speed(t_s)
        return estimate.speed_m_s, estimate.sigma_m_s

    def belt_speed_fresh(self, t_s: float) -> bool:
        return self.perception.speed(t_s).fresh

    def _edges_now(self) -> EdgeState:
        """(offsets, sigmas) of the edges, rebuilt only after an edge update."""
        edges = self.perception.edge_estimator
        revision, state = self._edge_state
        if revision != edges.revision:
            state = (tuple(edges.offset_y_m.tolist()), tuple(edges.sigma_m.tolist()))
            self._edge_state = (edges.revision, state)
        return state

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
        return {**self._tick_arrays(),
                **{name: np.asarray(values) for name, values in self._log.items()}}

    def _tick_arrays(self) -> dict[str, np.ndarray]:
        """The per-control-cycle log: time, belt-speed estimate, newest delivered stamp, edges."""
        if not self._ticks:
            return {}
        t_s, speeds, newest, edges = zip(*self._ticks, strict=True)
        return {"sense_t_s": np.asarray(t_s),
                "speed_estimate_m_s": np.asarray([e.speed_m_s for e in speeds]),
                "speed_sigma_m_s": np.asarray([e.sigma_m_s for e in speeds]),
                "speed_fresh": np.asarray([e.fresh for e in speeds]),
                "speed_running": np.asarray([e.running for e in speeds]),
                "newest_delivered_stamp_s": np.asarray(newest),
                "edge_offset_m": np.asarray([offsets for offsets, _ in edges]),
                "edge_sigma_m": np.asarray([sigmas for _, sigmas in edges])}


def make_floor_model(sensing: str, truth: Surface, sensors: SensorsConfig,
                     perception: BeltPerceptionConfig, map_error_m: float,
                     rng: np.random.Generator) -> FloorModel:
    if sensing == "ideal":
        return IdealFloor(truth)
    if sensing == "sensed":
        return SensedFloor(truth, sensors, perception, map_error_m, rng)
    raise ValueError(f"sensing: expected one of {SENSING_MODES}, got {sensing!r}")
