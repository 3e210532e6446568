"""The robot's model of the moving floor, from its own sensors.

Unhelkar et al. (IEEE RAM 2018), "Sensing the Assembly Line": the belt speed arrives from an
off-board encoder over a wireless link; the belt's location comes from the static map and is
corrected by belt edges seen in the four downward cameras; optic flow gives a second, local
measure of the surface motion under each camera. This module only wires the estimators
together and hands the controller a :class:`Surface` it can use for Algorithm 1::

    surface(t) = the map's belt, its edges at the estimated alpha_b, beta_b,
                 moving at the estimated belt speed v_hat(t) (held, with growing sigma, when
                 the encoder stream goes stale)

Per wheel "on the belt?" then follows from this estimated map and the pose estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navstack.config import StrictConfig, param
from navstack.geometry import Pose2D, Twist2D, wrap_scalar
from navstack.sensing.belt_edge import (
    BeltEdgeConfig,
    BeltEdgeEstimator,
    EdgeDetectorConfig,
    EdgeUpdate,
)
from navstack.sensing.belt_speed import (
    BeltSpeedEstimate,
    BeltSpeedEstimator,
    BeltSpeedEstimatorConfig,
)
from navstack.sensing.camera import CORNER_MOUNTS_R, CameraModel
from navstack.sensing.messages import BeltSpeedMessage, FloorImage
from navstack.sensing.optic_flow import OpticFlowConfig, SurfaceFlowSensor, SurfaceMotion
from navstack.surface import Belt, SpeedSchedule, Surface


@dataclass(frozen=True)
class BeltPerceptionConfig(StrictConfig):
    speed: BeltSpeedEstimatorConfig = BeltSpeedEstimatorConfig()
    edges: BeltEdgeConfig = BeltEdgeConfig()
    detector: EdgeDetectorConfig = EdgeDetectorConfig()
    optic_flow: OpticFlowConfig = OpticFlowConfig()
    camera_image_px: int = param(64, ge=8, le=1024, unit="px")
    camera_field_of_view_m: float = param(0.2, gt=0.0, le=2.0, unit="m")
    camera_mounts_r: tuple[tuple[float, float], ...] = param(  # on a <= 3 m base
        CORNER_MOUNTS_R, unit="m", ge=-1.5, le=1.5,
        doc="camera positions in R, as calibrated on the robot")
    pose_sigma_m: float = param(0.0, ge=0.0, le=1.0, unit="m",  # 5 camera views: edges unusable
                                doc="1-sigma of the pose estimate used for edge updates")
    pose_sigma_rad: float = param(0.0, ge=0.0, le=0.5, unit="rad")  # ~30 deg, 3x the angle gate

    @property
    def camera(self) -> CameraModel:
        return CameraModel(self.camera_image_px, self.camera_field_of_view_m)


@dataclass(frozen=True)
class ImageResult:
    """What one camera frame gave: edge updates and the surface motion under the camera."""

    edge_updates: tuple[EdgeUpdate, ...]
    motion: SurfaceMotion | None


class BeltPerception:
    """Belt speed, belt edges and surface motion for one belt, from the robot's sensors."""

    def __init__(self, belt_map: Belt, config: BeltPerceptionConfig) -> None:
        self.config = config
        self.camera = config.camera
        self.speed_estimator = BeltSpeedEstimator(config.speed)
        self.edge_estimator = BeltEdgeEstimator(belt_map, config.edges)
        self.flow_sensors = [SurfaceFlowSensor(self.camera, config.optic_flow)
                             for _ in config.camera_mounts_r]
        self._pose_cov = np.diag([config.pose_sigma_m**2, config.pose_sigma_m**2,
                                  config.pose_sigma_rad**2])
        self._largest_pose_variance = max(config.pose_sigma_m, config.pose_sigma_rad) ** 2
        self._surface: tuple[Belt, float, Surface] | None = None     # (belt, speed, surface)

    def on_belt_speed(self, message: BeltSpeedMessage) -> bool:
        return self.speed_estimator.update(message)

    def camera_pose_w(self, camera: int, robot_pose_w: Pose2D) -> Pose2D:
        """Pose in W of the camera's frame C: the mount (x, y) in R, the robot's heading."""
        theta = robot_pose_w.theta
        x, y = self._mount_w(camera, robot_pose_w, math.cos(theta), math.sin(theta))
        return Pose2D(x, y, wrap_scalar(theta))

    def _mount_w(self, camera: int, robot_pose_w: Pose2D, cos: float,
                 sin: float) -> tuple[float, float]:
        """Position in W of a camera mount; (cos, sin) of the robot's heading."""
        x, y = self.config.camera_mounts_r[camera]
        return robot_pose_w.x + (cos * x - sin * y), robot_pose_w.y + (sin * x + cos * y)

    def wants_frame(self, camera: int, robot_pose_w: Pose2D) -> bool:
        """Whether a frame from ``camera`` at this pose is of any use (see
        :meth:`wanted_cameras`)."""
        return camera in self.wanted_cameras(robot_pose_w)

    def wanted_cameras(self, robot_pose_w: Pose2D) -> list[int]:
        """The cameras whose frames at this pose are of any use: all while optic flow is on;
        with it off, only those where an edge could be seen within its gate (a batch-run
        saving that leaves the estimate exactly as if every frame had been processed)."""
        mounts = self.config.camera_mounts_r
        if self.config.optic_flow.enabled:
            return list(range(len(mounts)))
        c, s = math.cos(robot_pose_w.theta), math.sin(robot_pose_w.theta)
        could_update = self.edge_estimator.could_update_xy
        return [i for i in range(len(mounts))
                if could_update(self.camera, *self._mount_w(i, robot_pose_w, c, s),
                                self._largest_pose_variance)]

    def on_floor_image(self, image: FloorImage, robot_pose_w: Pose2D,
                       robot_twist_w: Twist2D) -> ImageResult:
        """Fuse one camera frame, given the robot's pose and velocity estimates at its stamp."""
        pose = self.camera_pose_w(image.camera, robot_pose_w)
        updates = self.edge_estimator.observe(image.pixels, self.camera, pose, self._pose_cov,
                                              self.config.detector)
        if not self.config.optic_flow.enabled:
            return ImageResult(tuple(updates), None)
        arm = pose.position - robot_pose_w.position
        camera_velocity = robot_twist_w.linear + robot_twist_w.omega * np.array([-arm[1], arm[0]])
        motion = self.flow_sensors[image.camera].update(image.stamp_s, image.pixels, pose,
                                                        camera_velocity)
        return ImageResult(tuple(updates), motion)

    def speed(self, t_s: float) -> BeltSpeedEstimate:
        return self.speed_estimator.estimate(t_s)

    def surface(self, t_s: float) -> Surface:
        """The floor as the robot believes it at ``t_s``, for Algorithm 1 (the same object as
        last time while neither the edges nor the speed estimate have changed)."""
        belt = self.edge_estimator.estimated_belt()
        speed_m_s = self.speed(t_s).speed_m_s
        cached = self._surface
        if cached is not None and cached[0] is belt and cached[1] == speed_m_s:
            return cached[2]
        speed = SpeedSchedule.constant(speed_m_s)
        surface = Surface((Belt(belt.frame_w, belt.width_m, speed, belt.start_m, belt.end_m,
                                belt.name),))
        self._surface = (belt, speed_m_s, surface)
        return surface
