"""One robot, closed loop: world truth -> pose source -> tracker -> controller -> motors.

The robot is a kind (:mod:`hrc.experiments.robots`): Rob@Work 3 on its swerve wheels (the
default) or a carriage on a rail; the loop reads its encoders and holds its controller's
command, whichever it is. The robot software runs at its control rate on the simulated clock;
the world steps at its fixed dt in between. The pose the tracker sees is chosen by
``localization``:

* ``truth``    - the simulator's ground truth (ideal localization);
* ``odometry`` - wheel odometry, which cannot see the belt: the nominal architecture;
* ``ekf``      - the belt EKF with laser features (:mod:`localizer`), the default.

What the controller knows of the floor is chosen by ``sensing`` (:mod:`floor_model`): the
true floor (``ideal``) or the robot's estimate from its simulated sensors (``sensed``).

Everything is logged at every world step for metrics and figures.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from hrc.experiments.environment import Environment, plain_hall
from hrc.experiments.floor_model import make_floor_model
from hrc.experiments.robots import FREE, Robot
from hrc.world.physics import WorldConfig
from hrc.world.rail import RailRobotConfig
from hrc.world.sensors import SensorsConfig
from navstack.config import StrictConfig, param
from navstack.controller import ControllerConfig
from navstack.errors import ConfigError
from navstack.features import FeatureConfig
from navstack.geometry import FloatArray, Pose2D, Twist2D
from navstack.localization import EkfConfig
from navstack.robot import ROB_AT_WORK_3, SwerveGeometry
from navstack.sensing.belt_perception import BeltPerceptionConfig
from navstack.sensing.laser import LaserConfig
from navstack.surface import Surface
from navstack.tracking import PoseTracker, Reference, TrackerConfig


@dataclass(frozen=True)
class SimulationConfig(StrictConfig):
    """Everything about the robot and the world that an experiment does not vary."""

    control_rate_hz: float = param(100.0, gt=0.0, le=1000.0, unit="Hz")
    geometry: SwerveGeometry = ROB_AT_WORK_3
    world: WorldConfig = WorldConfig()
    sensors: SensorsConfig = SensorsConfig()
    controller: ControllerConfig = ControllerConfig()
    perception: BeltPerceptionConfig = BeltPerceptionConfig()
    laser: LaserConfig = LaserConfig()
    features: FeatureConfig = FeatureConfig()
    ekf: EkfConfig = EkfConfig()
    tracker: TrackerConfig = TrackerConfig()
    rail: RailRobotConfig = RailRobotConfig()

    def validate(self) -> None:
        # ClosedLoop controls at the first world step at or after each control time, but tells
        # the controller the period 1 / control_rate_hz: the two agree only for a whole number
        # of world steps per control period (dm_control's _check_timesteps_divisible)
        step_rate_hz = 1.0 / self.world.dt_s
        steps = step_rate_hz / self.control_rate_hz
        if abs(steps - round(steps)) > 1e-9 * steps:    # also refuses < 1 step (round 0 or 1)
            nearest = sorted({max(1, math.floor(steps)), max(1, math.ceil(steps))})
            rates = " or ".join(f"{step_rate_hz / n:.12g} Hz ({n} step{'s' * (n > 1)})"
                                for n in nearest)
            raise ConfigError(
                f"control_rate_hz: expected a whole divisor of the world's step rate "
                f"1 / world.dt_s = {step_rate_hz:.6g} Hz (a whole number of world steps per "
                f"control period), got {self.control_rate_hz:.6g} Hz ({steps:.4g} steps); "
                f"nearest valid: {rates}")
        self._check_steering_loop()
        cameras = len(self.sensors.floor_camera.mounts_r)
        if len(self.perception.camera_mounts_r) != cameras:
            raise ConfigError(f"perception.camera_mounts_r: expected one mount per camera of "
                              f"sensors.floor_camera.mounts_r ({cameras}), got "
                              f"{len(self.perception.camera_mounts_r)}")
        if self.perception.camera_image_px != self.sensors.floor_camera.image_px:
            raise ConfigError(f"perception.camera_image_px: expected the cameras' "
                              f"sensors.floor_camera.image_px ({self.sensors.floor_camera.image_px}"
                              f" px), got {self.perception.camera_image_px} px")

    def _check_steering_loop(self) -> None:
        """The chosen steering loop must be stable at the control rate: the Jury conditions of
        the loop closed on an ideal steering axis (angle += rate dt); the motor's lag only
        makes it worse."""
        steering, dt_s = self.controller.steering, 1.0 / self.control_rate_hz
        if steering.loop == "pd":
            pd = steering.pd
            margin = pd.kd + 0.5 * pd.kp * dt_s         # e' = (1 - kp dt - kd) e + kd e_prev
            if margin >= 1.0:
                raise ConfigError(
                    f"controller.steering.pd: expected kd + kp / (2 control_rate_hz) < 1 (the "
                    f"loop diverges beyond), got {pd.kd:g} + {pd.kp:g} / "
                    f"{2 * self.control_rate_hz:g} = {margin:.4g}")
        elif steering.loop == "spring_damper":
            sd = steering.spring_damper
            margin = (sd.spring * dt_s**2 + 2.0 * sd.damping * dt_s) / sd.virtual_mass
            if margin >= 4.0:                           # (implies damping dt / mass < 2)
                raise ConfigError(
                    f"controller.steering.spring_damper: expected (spring dt^2 + 2 damping dt) / "
                    f"virtual_mass < 4 at dt = 1 / control_rate_hz = {dt_s:g} s (the loop "
                    f"diverges beyond), got {margin:.4g}")


MAX_SEED = 2**63 - 1   # a seed stays a signed 64-bit integer in every CSV and JSON reader


@dataclass(frozen=True)
class RunSpec:
    """What every experiment run chooses: architecture, pose source, sensing, seed, belt.

    ``localization = None`` means the EKF for the compensated robot and odometry for the
    nominal architecture (which has nothing else). The nominal architecture does not use the
    floor model, so it always runs with ``ideal`` sensing (nothing to render).
    """

    compensation: bool = True
    localization: str | None = None
    sensing: str = "sensed"
    seed: int = 0
    belt_width_m: float = 2.0
    map_error_m: float = 0.0
    packet_loss: float = 0.0
    outage_s: float = 0.0
    outage_start_s: float = 10.0
    rectification: bool = True

    @property
    def resolved_localization(self) -> str:
        if self.localization is not None:
            return self.localization
        return "ekf" if self.compensation else "odometry"

    @property
    def resolved_sensing(self) -> str:
        return self.sensing if self.compensation else "ideal"

    def configure(self, config: SimulationConfig) -> SimulationConfig:
        """The configuration with this run's compensation switch and link conditions."""
        comp = replace(config.controller.compensation, enabled=self.compensation)
        link = replace(config.sensors.belt_encoder, packet_loss=self.packet_loss,
                       outage_s=self.outage_s, outage_start_s=self.outage_start_s)
        return replace(config, controller=replace(config.controller, compensation=comp),
                       sensors=replace(config.sensors, belt_encoder=link),
                       ekf=replace(config.ekf, rectification=self.rectification))


class ClosedLoop:
    """The robot software and the world, stepped together; a commander chooses the twist.

    ``environment`` is what the laser scanners see (default: a plain hall around the belt).
    """

    def __init__(self, surface: Surface, initial_pose_w: Pose2D, config: SimulationConfig,
                 spec: RunSpec, initial_steer_rad: FloatArray | None = None,
                 environment: Environment | None = None, robot: Robot = FREE) -> None:
        self.config = config = spec.configure(config)
        self.surface = surface
        self.robot = robot
        world_rng, sensor_rng, laser_rng = np.random.default_rng(spec.seed).spawn(3)
        self.world = robot.body(config, surface, initial_pose_w, world_rng, initial_steer_rad)
        self.floor = make_floor_model(spec.resolved_sensing, surface, config.sensors,
                                      config.perception, spec.map_error_m, sensor_rng)
        self.localizer = robot.localizer(spec.resolved_localization, config,
                                         environment or plain_hall(surface.belts[0]),
                                         initial_pose_w, laser_rng)
        self.controller = robot.software(config, surface)
        self.controller.reset(self.world.measure())
        self.control_period_s = 1.0 / config.control_rate_hz
        self.estimate = initial_pose_w
        self.log = robot.new_log()
        self._next_control_s = 0.0
        self._estimate_t_s = 0.0
        self._commands = None

    def run(self, duration_s: float, commander: Commander,
            stop: Callable[[], bool] | None = None) -> None:
        """Step for ``duration_s`` (or until ``stop()`` turns true after a control cycle)."""
        world = self.world
        for _ in range(round(duration_s / self.config.world.dt_s)):
            if world.t_s + 1e-9 >= self._next_control_s:
                self._control(world.t_s, commander)
                if stop is not None and stop():
                    return
            assert self._commands is not None
            world.actuate(self._commands)
            self.log.record(world, self.estimate, self._commands)

    def _control(self, t: float, commander: Commander) -> None:
        world, controller = self.world, self.controller
        wheels = world.measure()
        # the floor model sees the last estimates, the pose carried forward to now (at 25 Hz
        # and 0.5 m/s the last pose is 2 cm behind: wider than a converged edge gate)
        velocity_w = self.localizer.velocity_w(world)
        controller.surface = self.floor.update(
            t, world, self.estimate.advanced(velocity_w, t - self._estimate_t_s), velocity_w)
        self.estimate = self.localizer.update(t, world, wheels, controller.surface,
                                              self.floor.belt_speed(t))
        self._estimate_t_s = t
        twist_r = commander(t, self.estimate)
        self._commands = controller.command(t, self.estimate, twist_r, wheels,
                                            self.control_period_s)
        self._next_control_s += self.control_period_s

    def arrays(self) -> dict[str, np.ndarray]:
        return {**self.log.arrays(self.config.geometry, self.surface), **self.floor.arrays(),
                **self.localizer.arrays()}


Commander = Callable[[float, Pose2D], Twist2D]   # (t s, pose estimate in W) -> body twist in R


def simulate(reference: Reference, surface: Surface, initial_pose_w: Pose2D,
             duration_s: float, config: SimulationConfig, spec: RunSpec,
             initial_steer_rad: FloatArray | None = None,
             environment: Environment | None = None, robot: Robot = FREE
             ) -> dict[str, np.ndarray]:
    """Follow ``reference`` for ``duration_s`` (at least one world step) and return the log
    as arrays."""
    dt_s = config.world.dt_s
    if not duration_s >= dt_s:
        raise ConfigError(f"duration_s: expected at least one world step of {dt_s:g} s, got "
                          f"{duration_s:g}")
    loop = ClosedLoop(surface, initial_pose_w, config, spec, initial_steer_rad, environment,
                      robot)
    loop.run(duration_s, PoseTracker(reference, config.tracker).twist_command)
    return loop.arrays()
