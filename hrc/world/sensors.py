"""The robot's line sensors in the simulator, each on its own clock.

The off-board belt encoder streams over the wireless link (30 Hz, :mod:`belt_encoder`); the
four downward cameras take a frame together at 6 Hz (:mod:`floor_camera`). ``poll`` is called
every control cycle and returns what has arrived since the last call; its parts
(``belt_speed_messages``, ``frame_due``, ``take_frame``) let a caller choose the cameras first
and read the robot's true pose only when an image is rendered.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hrc.world.belt_encoder import BeltEncoderConfig, BeltEncoderLink
from hrc.world.floor_camera import FloorCamera, FloorCameraConfig
from navstack.config import StrictConfig
from navstack.errors import ConfigError
from navstack.geometry import Pose2D, Twist2D
from navstack.sensing.messages import BeltSpeedMessage, FloorImage
from navstack.surface import Surface


@dataclass(frozen=True)
class SensorsConfig(StrictConfig):
    belt_encoder: BeltEncoderConfig = BeltEncoderConfig()
    floor_camera: FloorCameraConfig = FloorCameraConfig()


@dataclass(frozen=True)
class SensorReadings:
    belt_speed: tuple[BeltSpeedMessage, ...]
    images: tuple[FloorImage, ...]


class SimulatedSensors:
    """Belt encoder on the first belt of the true surface, and the floor cameras."""

    def __init__(self, config: SensorsConfig, surface: Surface, rng: np.random.Generator) -> None:
        if not surface.belts:
            raise ConfigError("sensors: expected a surface with at least one belt")
        encoder_rng, camera_rng = rng.spawn(2)
        self.encoder = BeltEncoderLink(config.belt_encoder, surface.belts[0].speed, encoder_rng)
        self.cameras = FloorCamera(config.floor_camera, surface, camera_rng)
        self._frame_period_s = config.floor_camera.period_s
        self._next_frame_s = 0.0

    @property
    def camera_count(self) -> int:
        return len(self.cameras.config.mounts_r)

    def poll(self, t_s: float, robot_pose_w: Pose2D, robot_twist_w: Twist2D,
             wanted: Callable[[int], bool] | None = None) -> SensorReadings:
        """What arrived since the last call; of a frame, only the cameras ``wanted(i)`` asks
        for are rendered (the robot would not look at the others)."""
        images: tuple[FloorImage, ...] = ()
        if self.frame_due(t_s):
            cameras = [i for i in range(self.camera_count) if wanted is None or wanted(i)]
            images = self.take_frame(t_s, cameras, robot_pose_w, robot_twist_w)
        return SensorReadings(self.belt_speed_messages(t_s), images)

    def belt_speed_messages(self, t_s: float) -> tuple[BeltSpeedMessage, ...]:
        """The encoder messages that arrived since the last call."""
        return tuple(self.encoder.poll(t_s))

    def frame_due(self, t_s: float) -> bool:
        """Whether the cameras take a frame at ``t_s`` (one per call of :meth:`take_frame`)."""
        return t_s + 1e-9 >= self._next_frame_s

    def take_frame(self, t_s: float, cameras: Sequence[int], robot_pose_w: Pose2D | None,
                   robot_twist_w: Twist2D | None) -> tuple[FloorImage, ...]:
        """The frame that is due: the images of ``cameras`` (in mount order; the true robot pose
        and twist are needed only if there is one), and the frame clock moves on."""
        images: tuple[FloorImage, ...] = ()
        if cameras:
            if robot_pose_w is None:
                raise ValueError("take_frame: expected the robot pose to render an image")
            wanted = frozenset(cameras)
            images = self.cameras.capture(robot_pose_w, t_s, robot_twist_w, wanted.__contains__)
        self._next_frame_s += self._frame_period_s
        return images
