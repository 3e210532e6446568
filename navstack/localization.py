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
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, Pose2D, Twist2D, rotate, wrap_angle, wrap_scalar
from navstack.map import FeatureSet, StaticMap

DOF = 4
_EYE = np.eye(DOF)
_LEFT_NORMAL = np.array([-1.0, 1.0])  # (d_x, d_y)[::-1] * this = (-d_y, d_x), exactly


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
    normal = direction[:, ::-1] * _LEFT_NORMAL / np.linalg.norm(direction, axis=1)[:, None]
    rho = np.einsum("ki,ki->k", normal, segments_w[:, 0])
    sign = np.where(rho - normal @ viewpoint_w < 0.0, -1.0, 1.0)   # flip towards the line
    normal *= sign[:, None]
    rho *= sign
    return normal, rho


@dataclass(frozen=True)
class _MappedLines:
    """The mapped segments a line feature may match, one row each: the static ones, then the
    nearby cars' at p_b = 0 (a car's row moves by p_b u_b)."""

    units: FloatArray          # (K, 2) unit directions t
    lengths_m: FloatArray      # (K,)
    start_along_m: FloatArray  # (K,) t . start
    along_per_p_b: FloatArray  # (K,) t . u_b for a car, 0 for a static segment
    rows: tuple[tuple[float, float, float, float, bool], ...]  # start x, y, n = (-t_y, t_x), car

    @classmethod
    def of(cls, segments_w: FloatArray, moving: np.ndarray,
           belt_direction_w: FloatArray) -> _MappedLines:
        starts = segments_w[:, 0]
        direction = segments_w[:, 1] - starts
        lengths = np.linalg.norm(direction, axis=1)
        units = direction / lengths[:, None]
        normals = direction[:, ::-1] * _LEFT_NORMAL / lengths[:, None]
        rows = tuple((*start, *normal, bool(car)) for start, normal, car
                     in zip(starts.tolist(), normals.tolist(), moving, strict=True))
        return cls(units, lengths, np.einsum("ki,ki->k", units, starts),
                   np.where(moving, units @ belt_direction_w, 0.0), rows)

    def overlapping(self, measured_w: FloatArray, p_b_m: float, margin_m: float) -> list[int]:
        """Rows whose segment the measured one (endpoints (2, 2) in W) overlaps, within the
        margin: the endpoints' positions along the segment, s = t . (p - start), reach into
        [-margin, length + margin]."""
        along = measured_w @ self.units.T - (self.start_along_m + p_b_m * self.along_per_p_b)
        near = ((np.maximum(along[0], along[1]) >= -margin_m)
                & (np.minimum(along[0], along[1]) <= self.lengths_m + margin_m))
        return np.flatnonzero(near).tolist()


def canonical_line(alpha_rad: float, rho_m: float) -> tuple[float, float]:
    """The same line with rho >= 0."""
    if rho_m < 0.0:
        return wrap_scalar(alpha_rad + math.pi), -rho_m
    return wrap_scalar(alpha_rad), rho_m


def _line_innovation(row: tuple[float, float, float, float, bool], alpha: float, rho: float,
                     state: list[float], belt_direction: list[float],
                     ) -> tuple[tuple[float, float], tuple[float, float, float, float]]:
    """Innovation (alpha, rho) of a measured line against one mapped line (a row of
    :class:`_MappedLines`) and the rho row of H, in plain floats."""
    start_x, start_y, nx, ny, moving = row
    x, y, theta, p_b = state
    ux, uy = belt_direction
    if moving:
        start_x, start_y = start_x + ux * p_b, start_y + uy * p_b
    rho_w, n_dot_p = nx * start_x + ny * start_y, nx * x + ny * y
    if rho_w - n_dot_p < 0.0:                      # orient the normal away from the robot
        nx, ny, rho_w, n_dot_p = -nx, -ny, -rho_w, -n_dot_p
    nu = (wrap_scalar(alpha - (math.atan2(ny, nx) - theta)), rho - (rho_w - n_dot_p))
    return nu, (-nx, -ny, 0.0, nx * ux + ny * uy if moving else 0.0)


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
        self._mapped_lines_cache: _MappedLines | None = None    # for the cached cars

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
        self.x = np.array([x + dp[0], y + dp[1], wrap_scalar(theta_new),
                           p_b + 0.5 * dt_s * (previous_belt + belt_speed_m_s)])
        # d p_k / d theta: both rotations depend on theta (theta_new = theta + const), so
        # d p / d theta = perp dp with perp = [[0, -1], [1, 0]]
        F = np.eye(DOF)
        F[0, 2], F[1, 2] = -dp[1], dp[0]
        c = self.config
        Q = np.diag([c.velocity_noise_m2_s, c.velocity_noise_m2_s, c.yaw_rate_noise_rad2_s,
                     c.belt_noise_m2_s + belt_speed_sigma_m_s**2 * dt_s]) * dt_s
        self.P = F @ self.P @ F.T + Q

    # ---------------------------------------------------------------- updates (Eq. 5)
    def _update(self, innovation: FloatArray, H: FloatArray, R: FloatArray) -> None:
        S = H @ self.P @ H.T + R
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ innovation
        self.x[2] = wrap_scalar(self.x[2])
        I_KH = _EYE - K @ H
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
            self._mapped_lines_cache = None
        return self._car_cache[1]

    def _candidates(self, kind: str, at_p_b_zero: bool = False) -> tuple[FloatArray, np.ndarray]:
        """Mapped lines (K, 2, 2) or corners (K, 2) in W now, and which move with the belt."""
        static = self._static_lines if kind == "line" else self._static_corners
        if self.map.cars is None:
            return static, np.zeros(len(static), dtype=bool)
        cars = self._car_features()
        moving = (np.array([seg.points for seg in cars.segments]).reshape(-1, 2, 2)
                  if kind == "line" else np.array(cars.corners).reshape(-1, 2))
        if not at_p_b_zero:
            moving = moving + self.belt_direction_w * self.x[3]
        return (np.concatenate((static, moving)),
                np.concatenate((np.zeros(len(static), bool), np.ones(len(moving), bool))))

    def _mapped_lines(self) -> _MappedLines:
        """The static segments and the nearby cars' as a table (rebuilt when the cars change)."""
        if self.map.cars is not None:
            self._car_features()                 # drops the cached table when the cars change
        if self._mapped_lines_cache is None:
            segments, moving = self._candidates("line", at_p_b_zero=True)
            self._mapped_lines_cache = _MappedLines.of(segments, moving, self.belt_direction_w)
        return self._mapped_lines_cache

    def _best(self, innovations: FloatArray, H: FloatArray,
              R: FloatArray) -> tuple[int, float] | None:
        """(index, d^2) of the candidate with the smallest Mahalanobis distance in the gate.

        d^2 = nu_k^T S_k^-1 nu_k with S_k = H_k P H_k^T + R.
        """
        S = np.einsum("kij,jl,kml->kim", H, self.P, H) + R
        d2 = np.einsum("ki,kij,kj->k", innovations, np.linalg.inv(S), innovations)
        best = int(np.argmin(d2))
        if not d2[best] < self.config.gate_chi2:
            return None
        return best, float(d2[best])

    def update_line(self, alpha_rad: float, rho_m: float, cov: ArrayLike,
                    endpoints_r: ArrayLike) -> Association | None:
        """Fuse one line feature measured in R; None if it matches no mapped line.

        Only the mapped segments the measured one overlaps are candidates, each worked out in
        plain floats (a dozen per feature: numpy's cost per call would dominate).
        """
        alpha, rho = canonical_line(alpha_rad, rho_m)
        lines = self._mapped_lines()
        measured_w = rotate(np.asarray(endpoints_r, dtype=float), self.x[2]) + self.x[:2]
        R = np.asarray(cov, dtype=float)
        gate = self._line_gate(R)
        state, belt_direction = self.x.tolist(), self.belt_direction_w.tolist()
        best = None
        for k in lines.overlapping(measured_w, state[3], self.config.overlap_margin_m):
            nu, h = _line_innovation(lines.rows[k], alpha, rho, state, belt_direction)
            d2 = gate(nu, h)
            if d2 is not None and (best is None or d2 < best[0]):
                best = (d2, nu, h, lines.rows[k][4])
        if best is None:
            return None
        d2, nu, h, moving = best
        self._update(np.array(nu), np.array([[0.0, 0.0, -1.0, 0.0], h]), R)
        return Association("line", moving, d2)

    def _line_gate(self, R: FloatArray) -> Callable[[tuple[float, float], tuple[float, ...]],
                                                    float | None]:
        """d^2 = nu^T S^-1 nu of a line innovation if it is inside the gate, else None.

        S = H P H^T + R with H = [[0, 0, -1, 0], h]. d^2 >= nu_alpha^2 / S_00 rules most
        candidates out before S is complete.
        """
        P = self.P.tolist()
        (p00, p01, p02, p03), (p10, p11, p12, p13), (p20, p21, p22, p23), (p30, p31, p32, p33) = P
        (r00, r01), (r10, r11) = R.tolist()
        gate_chi2 = self.config.gate_chi2
        s00 = p22 + r00

        def d2_in_gate(nu: tuple[float, float], h: tuple[float, ...]) -> float | None:
            nu_a, nu_r = nu
            if nu_a * nu_a >= gate_chi2 * s00:
                return None
            h0, h1, _, h3 = h
            s01 = r01 - (p20 * h0 + p21 * h1 + p23 * h3)
            s10 = r10 - (h0 * p02 + h1 * p12 + h3 * p32)
            s11 = (h0 * (p00 * h0 + p01 * h1 + p03 * h3) + h1 * (p10 * h0 + p11 * h1 + p13 * h3)
                   + h3 * (p30 * h0 + p31 * h1 + p33 * h3) + r11)
            d2 = ((s11 * nu_a * nu_a - (s01 + s10) * nu_a * nu_r + s00 * nu_r * nu_r)
                  / (s00 * s11 - s01 * s10))
            return d2 if d2 < gate_chi2 else None

        return d2_in_gate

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
        best = self._best(innovations, H, R)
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
