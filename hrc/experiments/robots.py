"""Robot kinds: a body in the world and the robot's software below its policy.

The closed loop (:mod:`hrc.experiments.closed_loop`) runs either kind the same way. Each
control cycle it reads the body's encoders (``measure``), the localizer turns them (and the
laser scans) into a pose estimate, the policy's body twist in R goes to the robot's
controller, and the body holds the controller's command for the world's steps (``actuate``).
The two kinds of the paper's HRC study are identical but for their mobility:

* ``free``   - Rob@Work 3: four steered and driven wheels on per-wheel tyre forces
  (:class:`MovingFloorWorld`), :class:`SwerveController` with Algorithm 1, wheel odometry and
  the belt EKF;
* ``linear`` - a carriage on a rail (:class:`RailCarriageWorld`), with the same mass,
  footprint, laser scanners and speed and acceleration limits: :class:`RailController` keeps
  only the twist's part along the axis, and the axis encoder gives the pose (a rail leaves
  nothing for an EKF to estimate). The floor under a carriage does not move it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from hrc.experiments.environment import Environment
from hrc.experiments.localizer import (
    LOCALIZATIONS,
    AxisLocalizer,
    EkfLocalizer,
    Localizer,
    OdometryLocalizer,
    TruthLocalizer,
)
from hrc.world.physics import MovingFloorWorld
from hrc.world.rail import RailCarriageWorld, RailWorldConfig
from navstack.controller import SwerveController, WheelCommands
from navstack.geometry import FloatArray, Pose2D, Twist2D
from navstack.rail import AxisEncoderReading, RailAxis, RailCommand, RailController
from navstack.robot import SwerveGeometry
from navstack.surface import Surface

if TYPE_CHECKING:
    from hrc.experiments.closed_loop import SimulationConfig


class RobotBody(Protocol):
    """A robot's ground truth in the world (the simulator's side)."""

    t_s: float

    @property
    def pose_w(self) -> Pose2D: ...

    @property
    def twist_w(self) -> Twist2D: ...

    def measure(self) -> Any:
        """Its encoders' reading (noisy)."""
        ...

    def actuate(self, command: Any) -> None:
        """Advance by the world's dt with the controller's command held."""
        ...


class RobotSoftware(Protocol):
    """The robot's controller below its policy (navstack's side)."""

    surface: Surface                    # the floor as the robot believes it to be

    def reset(self, reading: Any) -> None: ...

    def command(self, t_s: float, pose_w: Pose2D, twist_r: Twist2D, reading: Any,
                period_s: float) -> Any: ...


class Robot(Protocol):
    """A robot kind: how to build its body, its software, its pose source and its log."""

    name: str

    def body(self, config: SimulationConfig, surface: Surface, initial_pose_w: Pose2D,
             rng: np.random.Generator, initial_steer_rad: FloatArray | None) -> RobotBody: ...

    def software(self, config: SimulationConfig, surface: Surface) -> RobotSoftware: ...

    def localizer(self, name: str, config: SimulationConfig, environment: Environment,
                  initial_pose_w: Pose2D, rng: np.random.Generator) -> Localizer: ...

    def new_log(self) -> Any: ...


class FreeRobot:
    """Rob@Work 3 on its four swerve wheels."""

    name = "free"

    def localizer(self, name: str, config: SimulationConfig, environment: Environment,
                  initial_pose_w: Pose2D, rng: np.random.Generator) -> Localizer:
        return make_localizer(name, config, environment, initial_pose_w, rng)

    def new_log(self) -> RunLog:
        return RunLog()

    def body(self, config: SimulationConfig, surface: Surface, initial_pose_w: Pose2D,
             rng: np.random.Generator, initial_steer_rad: FloatArray | None) -> RobotBody:
        return MovingFloorWorld(config.world, config.geometry, surface, initial_pose_w, rng,
                                initial_steer_rad)

    def software(self, config: SimulationConfig, surface: Surface) -> RobotSoftware:
        return SwerveController(config.geometry, config.controller, surface)


class RailSoftware:
    """:class:`RailController` behind the closed loop's controller seam."""

    def __init__(self, axis: RailAxis, controller: RailController, surface: Surface) -> None:
        self.axis, self.controller, self.surface = axis, controller, surface

    def reset(self, reading: AxisEncoderReading) -> None:
        self.controller.reset(reading.speed_m_s)

    def command(self, t_s: float, pose_w: Pose2D, twist_r: Twist2D,
                reading: AxisEncoderReading, period_s: float) -> RailCommand:
        return self.controller.command(reading.s_m, twist_r, period_s)


@dataclass(frozen=True)
class LinearRobot:
    """A carriage on ``axis``: the same robot on a linear axis."""

    axis: RailAxis
    name: str = "linear"

    def body(self, config: SimulationConfig, surface: Surface, initial_pose_w: Pose2D,
             rng: np.random.Generator, initial_steer_rad: FloatArray | None) -> RobotBody:
        s_m, _ = self.axis.local_coordinates((initial_pose_w.x, initial_pose_w.y))
        world = RailWorldConfig(dt_s=config.world.dt_s, substeps=config.world.substeps,
                                carriage_mass_kg=config.world.robot_mass_kg,
                                motor=config.rail.motor, encoder=config.rail.encoder)
        return RailCarriageWorld(world, config.geometry, self.axis, self.axis.clamp(s_m), rng)

    def software(self, config: SimulationConfig, surface: Surface) -> RobotSoftware:
        return RailSoftware(self.axis, RailController(self.axis, config.rail.controller),
                            surface)

    def localizer(self, name: str, config: SimulationConfig, environment: Environment,
                  initial_pose_w: Pose2D, rng: np.random.Generator) -> Localizer:
        """``truth``, or the axis encoder for every other pose source (``ekf``, the default
        of a robot with compensation: on a rail it has nothing to estimate)."""
        if name == "truth":
            return TruthLocalizer()
        if name not in LOCALIZATIONS:
            raise ValueError(f"localization: expected one of {LOCALIZATIONS}, got {name!r}")
        return AxisLocalizer(self.axis, environment, config.laser, rng)

    def new_log(self) -> RailRunLog:
        return RailRunLog()



@dataclass
class RunLog:
    """Per-world-step record of a swerve robot's run; ``arrays`` adds what follows from it
    (wheel positions)."""

    t_s: list[float] = field(default_factory=list)
    pose: list[tuple[float, float, float]] = field(default_factory=list)
    pose_estimate: list[tuple[float, float, float]] = field(default_factory=list)
    wheel_force_w: list[FloatArray] = field(default_factory=list)
    steer_rad: list[FloatArray] = field(default_factory=list)
    drive_rate_rad_s: list[FloatArray] = field(default_factory=list)
    drive_cmd_rad_s: list[FloatArray] = field(default_factory=list)

    def record(self, world: MovingFloorWorld, estimate: Pose2D, commands: WheelCommands
               ) -> None:
        pose = world.pose_w
        self.t_s.append(world.t_s)
        self.pose.append((pose.x, pose.y, pose.theta))
        self.pose_estimate.append((estimate.x, estimate.y, estimate.theta))
        self.wheel_force_w.append(world.wheel_forces_w)
        self.steer_rad.append(world.actuators.steer_rad)
        self.drive_rate_rad_s.append(world.actuators.drive_rate_rad_s)
        self.drive_cmd_rad_s.append(commands.drive_rate_rad_s)

    def arrays(self, geometry: SwerveGeometry, surface: Surface) -> dict[str, np.ndarray]:
        """The log as arrays, plus wheel positions in W and which wheels were on a belt."""
        out = {name: np.asarray(values) for name, values in vars(self).items()}
        out["wheel_xy_w"] = points_in_world(out["pose"], geometry.wheel_xy_m)
        out["wheel_on_belt"] = surface.on_belt(out["wheel_xy_w"])
        out["footprint_on_belt"] = footprint_on_belt(out["pose"], geometry, surface)
        return out


def points_in_world(poses: np.ndarray, points_r: np.ndarray) -> np.ndarray:
    """Robot-frame points at each pose (N, 3) in W: shape (N, K, 2)."""
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x, y = points_r[None, :, 0], points_r[None, :, 1]
    return np.stack((c * x - s * y + poses[:, :1], s * x + c * y + poses[:, 1:2]), axis=-1)


@dataclass
class RailRunLog:
    """Per-world-step record of a carriage's run on its rail."""

    t_s: list[float] = field(default_factory=list)
    pose: list[tuple[float, float, float]] = field(default_factory=list)
    pose_estimate: list[tuple[float, float, float]] = field(default_factory=list)
    s_m: list[float] = field(default_factory=list)
    speed_m_s: list[float] = field(default_factory=list)
    motor_force_n: list[float] = field(default_factory=list)
    speed_cmd_m_s: list[float] = field(default_factory=list)

    def record(self, world: RailCarriageWorld, estimate: Pose2D, command: RailCommand) -> None:
        pose = world.pose_w
        self.t_s.append(world.t_s)
        self.pose.append((pose.x, pose.y, pose.theta))
        self.pose_estimate.append((estimate.x, estimate.y, estimate.theta))
        self.s_m.append(world.s_m)
        self.speed_m_s.append(world.speed_m_s)
        self.motor_force_n.append(world.motor_force_n)
        self.speed_cmd_m_s.append(command.speed_m_s)

    def arrays(self, geometry: SwerveGeometry, surface: Surface) -> dict[str, np.ndarray]:
        out = {name: np.asarray(values) for name, values in vars(self).items()}
        out["footprint_on_belt"] = footprint_on_belt(out["pose"], geometry, surface)
        return out


def footprint_on_belt(poses: np.ndarray, geometry: SwerveGeometry,
                      surface: Surface) -> np.ndarray:
    """At each pose (N, 3), whether a corner of the footprint is on a belt: shape (N,)."""
    return surface.on_belt(points_in_world(poses, geometry.footprint_r)).any(axis=1)


def make_localizer(name: str, config: SimulationConfig, environment: Environment,
                   initial_pose_w: Pose2D, rng: np.random.Generator) -> Localizer:
    if name == "truth":
        return TruthLocalizer()
    if name == "odometry":
        return OdometryLocalizer(config.geometry, initial_pose_w)
    if name == "ekf":
        return EkfLocalizer(config.geometry, environment, config.laser, config.features,
                            config.ekf, initial_pose_w, 0.0, rng)
    raise ValueError(f"localization: expected one of {LOCALIZATIONS}, got {name!r}")


FREE = FreeRobot()
