"""Where the robot believes it is: the pose source the tracker and Algorithm 1 use.

``truth``    - the simulator's ground truth;
``odometry`` - wheel odometry alone (blind to the belt: the nominal architecture);
``ekf``      - the feature-based EKF over [x, y, theta, p_b] (:mod:`navstack.localization`)
               fed by odometry rectified with the sensed surface velocity (Eq. 4), the
               belt-speed estimate, and line and corner features of the two simulated laser
               scanners (25 Hz each) ray-cast against the environment and the cars.

Each logs what the metrics need; the EKF logs its state, covariance and NEES against truth.
"""

from __future__ import annotations

from collections import defaultdict
from typing import TYPE_CHECKING, Protocol

import numpy as np

from hrc.experiments.environment import Environment
from hrc.world.laser import LaserScannerSim
from hrc.world.physics import MovingFloorWorld
from navstack.features import FeatureConfig
from navstack.geometry import Pose2D, Twist2D
from navstack.kinematics import TwistFromWheels, WheelStates
from navstack.localization import BeltEkf, EkfConfig, normalised_errors_squared
from navstack.odometry import RectifiedOdometry, WheelOdometry
from navstack.rail import AxisEncoderReading, RailAxis
from navstack.robot import SwerveGeometry
from navstack.sensing.laser import LaserConfig
from navstack.surface import Surface

if TYPE_CHECKING:
    from hrc.experiments.robots import RobotBody

LOCALIZATIONS = ("truth", "odometry", "ekf")


class Localizer(Protocol):
    def update(self, t_s: float, world: MovingFloorWorld, wheels: WheelStates,
               surface: Surface, belt_speed: tuple[float, float]) -> Pose2D: ...

    def velocity_w(self, world: MovingFloorWorld) -> Twist2D:
        """The robot's velocity in W as this pose source knows it (for optic flow)."""
        ...

    def arrays(self) -> dict[str, np.ndarray]: ...


class TruthLocalizer:
    def update(self, t_s: float, world: MovingFloorWorld, wheels: WheelStates,
               surface: Surface, belt_speed: tuple[float, float]) -> Pose2D:
        return world.pose_w

    def velocity_w(self, world: MovingFloorWorld) -> Twist2D:
        return world.twist_w

    def arrays(self) -> dict[str, np.ndarray]:
        return {}


class OdometryLocalizer:
    def __init__(self, geometry: SwerveGeometry, initial_pose_w: Pose2D) -> None:
        self.odometry = WheelOdometry(geometry, initial_pose_w)
        self.twist_from_wheels = TwistFromWheels(geometry)
        self._twist_r = Twist2D()

    def update(self, t_s: float, world: MovingFloorWorld, wheels: WheelStates,
               surface: Surface, belt_speed: tuple[float, float]) -> Pose2D:
        self._twist_r = self.twist_from_wheels(wheels.steer_rad, wheels.drive_rate_rad_s)
        return self.odometry.update(t_s, wheels)

    def velocity_w(self, world: MovingFloorWorld) -> Twist2D:
        return self._twist_r.rotated(self.odometry.pose_w.theta)

    def arrays(self) -> dict[str, np.ndarray]:
        return {}


class EkfLocalizer:
    """The belt EKF with simulated laser scanners against the environment."""

    def __init__(self, geometry: SwerveGeometry, environment: Environment, laser: LaserConfig,
                 features: FeatureConfig, ekf: EkfConfig, initial_pose_w: Pose2D,
                 initial_p_b_m: float, rng: np.random.Generator) -> None:
        self.environment = environment
        self.static_map = environment.static_map()
        self.ekf = BeltEkf(self.static_map, initial_pose_w, initial_p_b_m, ekf)
        self.laser = LaserScannerSim(laser, rng)
        self.features = features
        self.rectified = RectifiedOdometry(geometry)
        self.twist_from_wheels = TwistFromWheels(geometry)
        self._scan_period_s = laser.period_s
        self._next_scan_s = 0.0
        self._last_t_s: float | None = None
        self._twist_r = Twist2D()
        self._scan_points_w: np.ndarray | None = None
        self._log: defaultdict[str, list] = defaultdict(list)

    def _odometry_twist(self, wheels: WheelStates, surface: Surface, t_s: float):
        if self.ekf.config.rectification:
            return self.rectified.twist_r(wheels, surface, self.ekf.pose_w, t_s)
        return self.twist_from_wheels(wheels.steer_rad, wheels.drive_rate_rad_s)

    def update(self, t_s: float, world: MovingFloorWorld, wheels: WheelStates,
               surface: Surface, belt_speed: tuple[float, float]) -> Pose2D:
        dt = 0.0 if self._last_t_s is None else t_s - self._last_t_s
        self._last_t_s = t_s
        self._twist_r = self._odometry_twist(wheels, surface, t_s)
        self.ekf.predict(dt, self._twist_r, *belt_speed)
        true_pose, true_p_b = world.pose_w, self.static_map.belt.speed.distance_at(t_s)
        if t_s + 1e-9 >= self._next_scan_s:
            self._next_scan_s += self._scan_period_s
            self._fuse_scans(t_s, true_pose, true_p_b)
        self._record(t_s, true_pose, true_p_b)
        return self.ekf.pose_w

    def velocity_w(self, world: MovingFloorWorld) -> Twist2D:
        return self._twist_r.rotated(self.ekf.pose_w.theta)

    def take_scan_points_w(self) -> np.ndarray | None:
        """Laser returns (N, 2) in W (placed with the EKF's pose) of the sweeps fused since
        the last call, or None if there was none."""
        points, self._scan_points_w = self._scan_points_w, None
        return points

    def _fuse_scans(self, t_s: float, true_pose_w: Pose2D, true_p_b_m: float) -> None:
        used = 0
        points_r = []
        for scan in scan_sweeps(self.laser, self.environment, t_s, true_pose_w, true_p_b_m):
            mount = self.laser.mounts[scan.scanner]
            used += self.ekf.fuse_laser_scan(scan, mount, self.features)
            points_r.append(scan.returns_r(mount))
        self._scan_points_w = self.ekf.pose_w.transform(np.concatenate(points_r))
        self._log["scan_t_s"].append(t_s)
        self._log["scan_features_used"].append(used)

    def _record(self, t_s: float, true_pose_w: Pose2D, true_p_b_m: float) -> None:
        log, ekf = self._log, self.ekf
        log["ekf_t_s"].append(t_s)
        log["ekf_state"].append(ekf.x)              # a new array each time
        log["ekf_covariance"].append(ekf.P)         # a copy too
        log["true_state"].append((true_pose_w.x, true_pose_w.y, true_pose_w.theta, true_p_b_m))

    def arrays(self) -> dict[str, np.ndarray]:
        """The log; sigma and NEES of the EKF are derived here from its covariances."""
        log = {name: np.asarray(values) for name, values in self._log.items()}
        covariances, truths = log.pop("ekf_covariance", None), log.pop("true_state", None)
        if covariances is not None:
            log["ekf_sigma"] = np.sqrt(np.diagonal(covariances, axis1=1, axis2=2))
            log["ekf_nees"] = normalised_errors_squared(log["ekf_state"], covariances, truths)
            log["true_p_b_m"] = truths[:, 3]
        return log





def scan_sweeps(laser: LaserScannerSim, environment: Environment, t_s: float,
                true_pose_w: Pose2D, true_p_b_m: float) -> list:
    """One sweep of every scanner from the true pose, against the environment at p_b."""
    return laser.scan_all(true_pose_w, t_s, environment.obstacle_segments_w(true_p_b_m),
                          environment.obstacle_circles_w())


class AxisLocalizer:
    """A carriage's pose from its axis encoder (on a rail there is nothing else to estimate);
    its laser scanners sweep as the EKF's do, their returns placed with that pose."""

    def __init__(self, axis: RailAxis, environment: Environment, laser: LaserConfig,
                 rng: np.random.Generator) -> None:
        self.axis, self.environment = axis, environment
        self._belt = environment.static_map().belt
        self.laser = LaserScannerSim(laser, rng)
        self._scan_period_s = laser.period_s
        self._next_scan_s = 0.0
        self._pose_w = axis.pose_w(0.0)
        self._twist_w = Twist2D()
        self._scan_points_w: np.ndarray | None = None

    def update(self, t_s: float, world: RobotBody, reading: AxisEncoderReading,
               surface: Surface, belt_speed: tuple[float, float]) -> Pose2D:
        self._pose_w = self.axis.pose_w(self.axis.clamp(reading.s_m))
        self._twist_w = self.axis.twist_w(reading.speed_m_s)
        if t_s + 1e-9 >= self._next_scan_s:
            self._next_scan_s += self._scan_period_s
            true_p_b = self._belt.speed.distance_at(t_s)
            points_r = [scan.returns_r(self.laser.mounts[scan.scanner]) for scan in
                        scan_sweeps(self.laser, self.environment, t_s, world.pose_w, true_p_b)]
            self._scan_points_w = self._pose_w.transform(np.concatenate(points_r))
        return self._pose_w

    def velocity_w(self, world: RobotBody) -> Twist2D:
        return self._twist_w

    def take_scan_points_w(self) -> np.ndarray | None:
        """Laser returns (N, 2) in W of the sweeps since the last call, or None."""
        points, self._scan_points_w = self._scan_points_w, None
        return points

    def arrays(self) -> dict[str, np.ndarray]:
        return {}
