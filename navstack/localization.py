"""Feature-based EKF: the robot's pose and the belt position, from odometry and laser features.

Unhelkar et al. (IEEE RAM 2018), "Localization and Car Tracking". The state joins the robot's
pose in W with the belt position p_b (how far the belt has carried the cars), so one filter
localizes the robot and tracks every car on the line (Eq. 2 gives car i's pose from p_b)::

    x = [x_r, y_r, theta_r, p_b]^T

Prediction (Eq. 3), trapezoidal in the robot's body twist (v, omega) in R and the belt speed
v_b, between control cycles k-1 and k, dt apart::

    theta_k = theta_(k-1) + dt/2 (omega_(k-1) + omega_k)
    p_k     = p_(k-1)     + dt/2 (R(theta_(k-1)) v_(k-1) + R(theta_k) v_k)
    p_b,k   = p_b,(k-1)   + dt/2 (v_b,(k-1) + v_b,k)
    P_k     = F P F^T + Q dt,   Q = diag(q_v, q_v, q_omega, q_b + sigma_vb^2 / 1 s)

with v the odometry *rectified* by the surface velocity under the wheels (Eq. 4,
:class:`navstack.odometry.RectifiedOdometry`); without rectification the filter believes
the wheels and loses the belt's motion.

Updates, each feature on its own, nearest neighbour with a Mahalanobis gate d^2 < gate_chi2:

* a line in R, Hessian form (alpha, rho) (rho >= 0), against a mapped segment with normal n_W
  (oriented away from the robot) and distance rho_W::
      alpha = atan2(n_W) - theta,  rho = rho_W - n_W . p_r
      H = [[0, 0, -1, 0], [-n_W^T, 0, d rho_W / d p_b]]
  and the measured segment must overlap the mapped one;
* a corner c in R against a mapped corner c_W: z = R(theta)^T (c_W - p_r),
      H = [-R^T, dR^T/dtheta (c_W - p_r), R^T dc_W/dp_b].

Static features have d/dp_b = 0; car features (Eq. 5) move with the belt, dc_W/dp_b = u_b (the
belt's direction of travel), so a car seen by the laser corrects pose and p_b together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, Pose2D, Twist2D, rotate, wrap_angle
from navstack.map import FeatureSet, StaticMap

DOF = 4


@dataclass(frozen=True)
class EkfConfig(StrictConfig):
    initial_sigma_xy_m: float = param(0.02, gt=0.0, unit="m")
    initial_sigma_theta_rad: float = param(0.01, gt=0.0, unit="rad")
    initial_sigma_p_b_m: float = param(0.05, gt=0.0, unit="m")
    velocity_noise_m2_s: float = param(1e-4, gt=0.0, unit="m^2/s",
                                       doc="position diffusion of odometry errors")
    yaw_rate_noise_rad2_s: float = param(1e-5, gt=0.0, unit="rad^2/s")
    belt_noise_m2_s: float = param(1e-6, gt=0.0, unit="m^2/s",
                                   doc="belt-position diffusion besides the speed sigma")
    gate_chi2: float = param(9.21, gt=0.0, doc="association gate (99 % for 2 dof)")
    overlap_margin_m: float = param(0.3, ge=0.0, unit="m",
                                    doc="a measured segment may stick out of the mapped one")
    rectification: bool = param(True, doc="Eq. 4: add the surface velocity to odometry")


@dataclass(frozen=True)
class Association:
    kind: str           # "line" or "corner"
    moving: bool        # a car feature
    d2: float


def lines_of_segments(segments_w: FloatArray,
                      viewpoint_w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit normals n (K, 2), pointing from the viewpoint towards each segment's line, and
    rho = n . p_line (K,), for segments (K, 2, 2)."""
    direction = segments_w[:, 1] - segments_w[:, 0]
    normal = (np.column_stack((-direction[:, 1], direction[:, 0]))
              / np.linalg.norm(direction, axis=1)[:, None])
    rho = np.einsum("ki,ki->k", normal, segments_w[:, 0])
    flip = rho - normal @ viewpoint_w < 0.0
    normal[flip], rho[flip] = -normal[flip], -rho[flip]
    return normal, rho


def canonical_line(alpha_rad: float, rho_m: float) -> tuple[float, float]:
    """The same line with rho >= 0."""
    if rho_m < 0.0:
        return wrap_angle(alpha_rad + math.pi), -rho_m
    return wrap_angle(alpha_rad), rho_m


class BeltEkf:
    """EKF over [x_r, y_r, theta_r, p_b] with static and car features."""

    def __init__(self, static_map: StaticMap, initial_pose_w: Pose2D, initial_p_b_m: float,
                 config: EkfConfig) -> None:
        self.map = static_map
        self.config = config
        self.x = np.array([initial_pose_w.x, initial_pose_w.y, initial_pose_w.theta,
                           initial_p_b_m])
        self.P = np.diag([config.initial_sigma_xy_m**2, config.initial_sigma_xy_m**2,
                          config.initial_sigma_theta_rad**2, config.initial_sigma_p_b_m**2])
        self._last: tuple[Twist2D, float] | None = None
        self._static_lines = np.array([seg.points for seg in static_map.features_w.segments]
                                      ).reshape(-1, 2, 2)
        self._static_corners = np.array(static_map.features_w.corners, dtype=float).reshape(-1, 2)
        self._car_cache: tuple[range, FeatureSet] | None = None

    @property
    def pose_w(self) -> Pose2D:
        return Pose2D(float(self.x[0]), float(self.x[1]), float(self.x[2]))

    @property
    def p_b_m(self) -> float:
        return float(self.x[3])

    @property
    def belt_direction_w(self) -> FloatArray:
        return self.map.belt.direction_w

    # ---------------------------------------------------------------- prediction (Eq. 3)
    def predict(self, dt_s: float, twist_r: Twist2D, belt_speed_m_s: float,
                belt_speed_sigma_m_s: float) -> None:
        previous_twist, previous_belt = self._last or (twist_r, belt_speed_m_s)
        self._last = (twist_r, belt_speed_m_s)
        if dt_s <= 0.0:
            return
        x, y, theta, p_b = self.x
        theta_new = theta + 0.5 * dt_s * (previous_twist.omega + twist_r.omega)
        v_prev_w = rotate(previous_twist.linear, theta)
        v_new_w = rotate(twist_r.linear, theta_new)
        dp = 0.5 * dt_s * (v_prev_w + v_new_w)
        self.x = np.array([x + dp[0], y + dp[1], wrap_angle(theta_new),
                           p_b + 0.5 * dt_s * (previous_belt + belt_speed_m_s)])
        # d p_k / d theta: both rotations depend on theta (theta_new = theta + const)
        perp = np.array([[0.0, -1.0], [1.0, 0.0]])
        dp_dtheta = 0.5 * dt_s * (perp @ v_prev_w + perp @ v_new_w)
        F = np.eye(DOF)
        F[0:2, 2] = dp_dtheta
        c = self.config
        Q = np.diag([c.velocity_noise_m2_s, c.velocity_noise_m2_s, c.yaw_rate_noise_rad2_s,
                     c.belt_noise_m2_s + belt_speed_sigma_m_s**2 * dt_s]) * dt_s
        self.P = F @ self.P @ F.T + Q

    # ---------------------------------------------------------------- updates (Eq. 5)
    def _update(self, innovation: FloatArray, H: FloatArray, R: FloatArray) -> None:
        S = H @ self.P @ H.T + R
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ innovation
        self.x[2] = wrap_angle(self.x[2])
        I_KH = np.eye(DOF) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T

    def _car_indices(self) -> range:
        """The cars near the robot (the previous, the nearest and the next)."""
        cars = self.map.cars
        along = float(self.belt_direction_w @ (self.x[:2] - cars.belt.frame_w.position))
        nearest = round((self.x[3] + cars.first_car_x_b_m - along) / cars.spacing_m)
        return range(nearest - 1, nearest + 2)

    def _car_features(self) -> FeatureSet:
        """Features of the nearby cars in W at p_b = 0 (shift by p_b u_b for now)."""
        indices = self._car_indices()
        if self._car_cache is None or self._car_cache[0] != indices:
            segments, corners = [], []
            for index in indices:
                features = self.map.cars.car_features_w(index, 0.0)
                segments += features.segments
                corners += features.corners
            self._car_cache = (indices, FeatureSet(tuple(segments), tuple(corners)))
        return self._car_cache[1]

    def _candidates(self, kind: str) -> tuple[FloatArray, np.ndarray]:
        """Mapped lines (K, 2, 2) or corners (K, 2) in W now, and which move with the belt."""
        static = self._static_lines if kind == "line" else self._static_corners
        if self.map.cars is None:
            return static, np.zeros(len(static), dtype=bool)
        cars = self._car_features()
        moving = (np.array([seg.points for seg in cars.segments]).reshape(-1, 2, 2)
                  if kind == "line" else np.array(cars.corners).reshape(-1, 2))
        moving = moving + self.belt_direction_w * self.x[3]
        return (np.concatenate((static, moving)),
                np.concatenate((np.zeros(len(static), bool), np.ones(len(moving), bool))))

    def _best(self, innovations: FloatArray, H: FloatArray, R: FloatArray,
              acceptable: np.ndarray) -> tuple[int, float] | None:
        """(index, d^2) of the candidate with the smallest Mahalanobis distance in the gate."""
        S = np.einsum("kij,jl,kml->kim", H, self.P, H) + R
        d2 = np.einsum("ki,kij,kj->k", innovations, np.linalg.inv(S), innovations)
        d2 = np.where(acceptable & (d2 < self.config.gate_chi2), d2, np.inf)
        if len(d2) == 0 or not np.isfinite(d2.min()):
            return None
        best = int(np.argmin(d2))
        return best, float(d2[best])

    def update_line(self, alpha_rad: float, rho_m: float, cov: ArrayLike,
                    endpoints_r: ArrayLike) -> Association | None:
        """Fuse one line feature measured in R; None if it matches no mapped line."""
        alpha, rho = canonical_line(alpha_rad, rho_m)
        points, moving = self._candidates("line")
        if len(points) == 0:
            return None
        normal, rho_w = lines_of_segments(points, self.x[:2])
        direction = points[:, 1] - points[:, 0]
        length = np.linalg.norm(direction, axis=1)
        predicted_alpha = np.arctan2(normal[:, 1], normal[:, 0]) - self.x[2]
        innovations = np.column_stack((wrap_angle(alpha - predicted_alpha),
                                       rho - (rho_w - normal @ self.x[:2])))
        H = np.zeros((len(points), 2, DOF))
        H[:, 0, 2] = -1.0
        H[:, 1, 0:2] = -normal
        H[:, 1, 3] = np.where(moving, normal @ self.belt_direction_w, 0.0)
        measured_w = self.pose_w.transform(np.asarray(endpoints_r, dtype=float))
        along = np.einsum("kpi,ki->kp", measured_w[None] - points[:, :1],
                          direction / length[:, None])
        margin = self.config.overlap_margin_m
        overlaps = (along.max(axis=1) >= -margin) & (along.min(axis=1) <= length + margin)
        R = np.asarray(cov, dtype=float)
        best = self._best(innovations, H, R, overlaps)
        if best is None:
            return None
        k, d2 = best
        self._update(innovations[k], H[k], R)
        return Association("line", bool(moving[k]), d2)

    def update_corner(self, point_r: ArrayLike, cov: ArrayLike) -> Association | None:
        """Fuse one corner measured in R; None if it matches no mapped corner."""
        corners, moving = self._candidates("corner")
        if len(corners) == 0:
            return None
        theta = self.x[2]
        c, s = math.cos(theta), math.sin(theta)
        rot_t = np.array([[c, s], [-s, c]])
        d_rot_t = np.array([[-s, c], [-c, -s]])
        rel = corners - self.x[:2]
        innovations = np.asarray(point_r, dtype=float) - rel @ rot_t.T
        H = np.zeros((len(corners), 2, DOF))
        H[:, :, 0:2] = -rot_t
        H[:, :, 2] = rel @ d_rot_t.T
        H[:, :, 3] = np.where(moving[:, None], rot_t @ self.belt_direction_w, 0.0)
        R = np.asarray(cov, dtype=float)
        best = self._best(innovations, H, R, np.ones(len(corners), dtype=bool))
        if best is None:
            return None
        k, d2 = best
        self._update(innovations[k], H[k], R)
        return Association("corner", bool(moving[k]), d2)

    def car_pose_w(self, index: int) -> Pose2D:
        """Eq. 2 at the estimated belt position."""
        return self.map.cars.car_pose_w(index, self.p_b_m)

    def nees(self, true_pose_w: Pose2D, true_p_b_m: float) -> float:
        """Normalised estimation error squared of the whole state (chi^2 with 4 dof)."""
        error = self.x - np.array([true_pose_w.x, true_pose_w.y, true_pose_w.theta, true_p_b_m])
        error[2] = wrap_angle(error[2])
        return float(error @ np.linalg.solve(self.P, error))
