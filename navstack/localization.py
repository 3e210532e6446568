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
    P_k     = F P F^T + Q dt,   Q = diag(q_v, q_v, q_omega, q_b + sigma_vb^2 dt)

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

A scan's features are fused in order: each line, then each corner neither of whose two lines
was used (a corner adds information only there); a laser scan's are extracted
(:mod:`navstack.features`) and fused in one kernel call.

The matched feature's innovation nu updates the state with the standard gain and the covariance
in Joseph form::

    S = H P H^T + R,   K = P H^T S^-1,   x += K nu,   P = (I - K H) P (I - K H)^T + K R K^T

The mapped features are tables of floats (the static ones, then the nearby cars' at p_b = 0,
rebuilt when the nearest car changes, which ends a scan's kernel call and resumes it on the new
tables). Compiled kernels do the arithmetic: each update searches every mapped feature for the
smallest d^2 (a tie goes to the first row), then updates x and P with explicit 2x2 and 4x4
products; the prediction and the NEES are kernels too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.features import FeatureConfig, KernelParameters, kernel_parameters, scan_features
from navstack.geometry import (
    FloatArray,
    Pose2D,
    Twist2D,
    kernel_array,
    wrap_angle,
    wrap_scalar_compiled,
)
from navstack.map import StaticMap
from navstack.sensing.laser import LaserMount, LaserScan

DOF = 4
# a state, or a row of H: the search loops pass these, nu and H as tuples (values to numba;
# small array arguments cost more per candidate than the arithmetic)
Row = tuple[float, float, float, float]
_LEFT_NORMAL = np.array([-1.0, 1.0])  # (d_x, d_y)[::-1] * this = (-d_y, d_x), exactly

# columns of the mapped-line table, one row per mapped segment (a car's at p_b = 0)
(_START_X, _START_Y,       # a point of the segment, its start
 _NORMAL_X, _NORMAL_Y,     # n = (-t_y, t_x)
 _MOVING,                  # 1.0 for a car's segment: it moves by p_b u_b, else 0.0
 _UNIT_X, _UNIT_Y,         # t, the unit direction
 _LENGTH,                  # m
 _START_ALONG,             # t . start
 _ALONG_PER_P_B,           # t . u_b for a car, 0 for a static segment
 _NORMAL_ANGLE,            # atan2(n)
 _FLIPPED_ANGLE,           # atan2(-n)
 ) = range(12)
# columns of the mapped-corner table: x, y (a car's at p_b = 0), moving (1.0 for a car's)
_CORNER_X, _CORNER_Y, _CORNER_MOVING = range(3)


@dataclass(frozen=True)
class EkfConfig(StrictConfig):
    initial_sigma_xy_m: float = param(0.02, gt=0.0, le=5.0, unit="m")  # a start pose, not a hall
    initial_sigma_theta_rad: float = param(0.01, gt=0.0, le=math.pi,  # pi: heading unknown
                                           unit="rad")
    initial_sigma_p_b_m: float = param(0.05, gt=0.0, le=10.0, unit="m")  # > a car spacing (6 m)
    # a diffusion of 1 per s drifts 0.1 m (rad) in a 10 ms cycle: no odometry or belt model left
    velocity_noise_m2_s: float = param(1e-4, gt=0.0, le=1.0, unit="m^2/s",
                                       doc="position diffusion of odometry errors")
    yaw_rate_noise_rad2_s: float = param(1e-5, gt=0.0, le=1.0, unit="rad^2/s")
    belt_noise_m2_s: float = param(1e-6, gt=0.0, le=1.0, unit="m^2/s",
                                   doc="belt-position diffusion besides the speed sigma")
    gate_chi2: float = param(9.21, gt=0.0, le=100.0,  # 99.99 % for 2 dof is 18.4
                             doc="association gate (99 % for 2 dof)")
    overlap_margin_m: float = param(0.3, ge=0.0, le=5.0, unit="m",  # a car is 4.5 m long
                                    doc="a measured segment may stick out of the mapped one")
    rectification: bool = param(True, doc="Eq. 4: add the surface velocity to odometry")


@dataclass(frozen=True)
class Association:
    kind: str           # "line" or "corner"
    moving: bool        # a car feature
    d2: float


def _left_normals(direction: FloatArray, lengths: FloatArray) -> FloatArray:
    """Unit normals (K, 2), to the left, of segments with directions (K, 2) of these lengths."""
    return direction[:, ::-1] * _LEFT_NORMAL / lengths[:, None]


def lines_of_segments(segments_w: FloatArray,
                      viewpoint_w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit normals n (K, 2), pointing from the viewpoint towards each segment's line, and
    rho = n . p_line (K,), for segments (K, 2, 2)."""
    direction = segments_w[:, 1] - segments_w[:, 0]
    normal = _left_normals(direction, np.linalg.norm(direction, axis=1))
    rho = np.einsum("ki,ki->k", normal, segments_w[:, 0])
    sign = np.where(rho - normal @ viewpoint_w < 0.0, -1.0, 1.0)   # flip towards the line
    normal *= sign[:, None]
    rho *= sign
    return normal, rho


# ---------------------------------------------------------------- mapped features
def _line_table(segments_w: FloatArray, moving: np.ndarray,
                belt_direction_w: FloatArray) -> FloatArray:
    """The mapped-line table (K, 12) of segments (K, 2, 2) in W (the cars' at p_b = 0)."""
    starts = segments_w[:, 0]
    direction = segments_w[:, 1] - starts
    lengths = np.linalg.norm(direction, axis=1)
    units = direction / lengths[:, None]
    normals = _left_normals(direction, lengths)
    return np.column_stack([
        starts, normals, moving.astype(float), units, lengths,
        np.einsum("ki,ki->k", units, starts), np.where(moving, units @ belt_direction_w, 0.0),
        np.arctan2(normals[:, 1], normals[:, 0]), np.arctan2(-normals[:, 1], -normals[:, 0])])


def _corner_table(corners_w: FloatArray, moving: np.ndarray) -> FloatArray:
    """The mapped-corner table (K, 3) of corners (K, 2) in W (the cars' at p_b = 0)."""
    return np.column_stack([corners_w.reshape(-1, 2), moving.astype(float)])


# ---------------------------------------------------------------- kernels
@njit(cache=True)
def canonical_line(alpha_rad: float, rho_m: float) -> tuple[float, float]:
    """The same line with rho >= 0."""
    if rho_m < 0.0:
        return wrap_scalar_compiled(alpha_rad + math.pi), -rho_m
    return wrap_scalar_compiled(alpha_rad), rho_m


@njit(cache=True)
def _mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """The matrix product a b of small matrices."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            for k in range(a.shape[1]):
                out[i, j] += a[i, k] * b[k, j]
    return out


@njit(cache=True)
def _innovation_covariance(H: tuple[Row, Row], P: FloatArray, R: FloatArray
                           ) -> tuple[float, float, float, float]:
    """S = H P H^T + R of a 2-row H, as (S_00, S_01, S_10, S_11): with the rows
    ``(P H^T)_k. = sum_m P_km H_.m`` of P H^T, ``(H P H^T)_ij = sum_k H_ik (P H^T)_kj``."""
    s00 = s01 = s10 = s11 = 0.0
    for k in range(DOF):
        ph0 = ph1 = 0.0
        for m in range(DOF):
            ph0 += P[k, m] * H[0][m]
            ph1 += P[k, m] * H[1][m]
        s00, s01 = s00 + H[0][k] * ph0, s01 + H[0][k] * ph1
        s10, s11 = s10 + H[1][k] * ph0, s11 + H[1][k] * ph1
    return s00 + R[0, 0], s01 + R[0, 1], s10 + R[1, 0], s11 + R[1, 1]


@njit(cache=True)
def _d2(nu: tuple[float, float], H: tuple[Row, Row], P: FloatArray, R: FloatArray) -> float:
    """The Mahalanobis distance d^2 = nu^T S^-1 nu, S = H P H^T + R, with S^-1 the 2x2
    inverse written out."""
    s00, s01, s10, s11 = _innovation_covariance(H, P, R)
    return ((s11 * nu[0] * nu[0] - (s01 + s10) * nu[0] * nu[1] + s00 * nu[1] * nu[1])
            / (s00 * s11 - s01 * s10))


@njit(cache=True)
def _update(x: FloatArray, P: FloatArray, nu: tuple[float, float], H_rows: tuple[Row, Row],
            R: FloatArray) -> None:
    """Update x and P in place: S = H P H^T + R, K = P H^T S^-1, x += K nu (theta wrapped)
    and the Joseph form P = (I - K H) P (I - K H)^T + K R K^T."""
    s00, s01, s10, s11 = _innovation_covariance(H_rows, P, R)
    det = s00 * s11 - s01 * s10
    H = np.empty((2, DOF))
    for j in range(DOF):
        H[0, j], H[1, j] = H_rows[0][j], H_rows[1][j]
    PHt = _mul(P, H.T)
    K = np.empty((DOF, 2))
    for i in range(DOF):            # P H^T S^-1, S^-1 = [[s11, -s01], [-s10, s00]] / det S
        K[i, 0] = (PHt[i, 0] * s11 - PHt[i, 1] * s10) / det
        K[i, 1] = (PHt[i, 1] * s00 - PHt[i, 0] * s01) / det
        x[i] += K[i, 0] * nu[0] + K[i, 1] * nu[1]
    x[2] = wrap_scalar_compiled(x[2])
    I_KH = _mul(K, H)
    for i in range(DOF):
        for j in range(DOF):
            I_KH[i, j] = (1.0 if i == j else 0.0) - I_KH[i, j]
    joseph, noise = _mul(_mul(I_KH, P), I_KH.T), _mul(_mul(K, R), K.T)
    for i in range(DOF):
        for j in range(DOF):
            P[i, j] = joseph[i, j] + noise[i, j]


@njit(cache=True)
def _overlaps(lines: FloatArray, k: int, ends_w: tuple[tuple[float, float], tuple[float, float]],
              p_b_m: float, margin_m: float) -> bool:
    """Whether the measured segment (its endpoints in W) overlaps mapped line k within the
    margin: the endpoints' positions along it, s = t . p - (t . start + p_b t . u_b), reach
    into [-margin, length + margin]."""
    start = lines[k, _START_ALONG] + p_b_m * lines[k, _ALONG_PER_P_B]
    (ax, ay), (bx, by) = ends_w
    s_a = (ax * lines[k, _UNIT_X] + ay * lines[k, _UNIT_Y]) - start
    s_b = (bx * lines[k, _UNIT_X] + by * lines[k, _UNIT_Y]) - start
    return max(s_a, s_b) >= -margin_m and min(s_a, s_b) <= lines[k, _LENGTH] + margin_m


@njit(cache=True)
def _line_model(lines: FloatArray, k: int, alpha: float, rho: float, x: Row, ux: float,
                uy: float) -> tuple[tuple[float, float], tuple[Row, Row]]:
    """The innovation nu (alpha, rho) of a measured line against mapped line k, at the state
    x, and H."""
    start_x, start_y = lines[k, _START_X], lines[k, _START_Y]
    nx, ny = lines[k, _NORMAL_X], lines[k, _NORMAL_Y]
    moving = lines[k, _MOVING] != 0.0
    if moving:
        start_x, start_y = start_x + ux * x[3], start_y + uy * x[3]
    rho_w, n_dot_p = nx * start_x + ny * start_y, nx * x[0] + ny * x[1]
    normal_angle = lines[k, _NORMAL_ANGLE]
    if rho_w - n_dot_p < 0.0:                      # orient the normal away from the robot
        nx, ny, rho_w, n_dot_p = -nx, -ny, -rho_w, -n_dot_p
        normal_angle = lines[k, _FLIPPED_ANGLE]
    nu = (wrap_scalar_compiled(alpha - (normal_angle - x[2])), rho - (rho_w - n_dot_p))
    return nu, ((0.0, 0.0, -1.0, 0.0), (-nx, -ny, 0.0, nx * ux + ny * uy if moving else 0.0))


@njit(cache=True)
def _line_update(x: FloatArray, P: FloatArray, lines: FloatArray, alpha_rad: float,
                 rho_m: float, R: FloatArray, endpoints_r: FloatArray, ux: float, uy: float,
                 gate_chi2: float, margin_m: float) -> tuple[int, float]:
    """(row, d^2) of the mapped line that a line measured in R overlaps with the smallest d^2
    inside the gate, and x, P updated with it in place; row -1 (x, P unchanged) if none."""
    alpha, rho = canonical_line(alpha_rad, rho_m)
    state = (x[0], x[1], x[2], x[3])
    c, s = math.cos(x[2]), math.sin(x[2])
    (ax, ay), (bx, by) = (endpoints_r[0, 0], endpoints_r[0, 1]), (endpoints_r[1, 0],
                                                                  endpoints_r[1, 1])
    ends_w = ((ax * c - ay * s + x[0], ax * s + ay * c + x[1]),
              (bx * c - by * s + x[0], bx * s + by * c + x[1]))
    best, best_d2 = -1, gate_chi2
    for k in range(len(lines)):
        if _overlaps(lines, k, ends_w, x[3], margin_m):
            nu, H = _line_model(lines, k, alpha, rho, state, ux, uy)
            d2 = _d2(nu, H, P, R)
            if d2 < best_d2:
                best, best_d2 = k, d2
    if best >= 0:
        nu, H = _line_model(lines, best, alpha, rho, state, ux, uy)
        _update(x, P, nu, H, R)
    return best, best_d2


@njit(cache=True)
def _corner_model(corners: FloatArray, k: int, z: tuple[float, float], x: Row, c: float,
                  s: float, ux: float, uy: float
                  ) -> tuple[tuple[float, float], tuple[Row, Row]]:
    """The innovation nu = z - R(theta)^T (c_W - p_r) of a measured corner against mapped
    corner k, at the state x, and H = [-R^T, dR^T/dtheta (c_W - p_r), R^T dc_W/dp_b]; (c, s)
    is (cos theta, sin theta)."""
    moving = corners[k, _CORNER_MOVING] != 0.0
    corner_x, corner_y = corners[k, _CORNER_X], corners[k, _CORNER_Y]
    if moving:
        corner_x, corner_y = corner_x + ux * x[3], corner_y + uy * x[3]
    rel_x, rel_y = corner_x - x[0], corner_y - x[1]
    nu = (z[0] - (c * rel_x + s * rel_y), z[1] - (-s * rel_x + c * rel_y))
    return nu, ((-c, -s, -s * rel_x + c * rel_y, c * ux + s * uy if moving else 0.0),
                (s, -c, -c * rel_x - s * rel_y, -s * ux + c * uy if moving else 0.0))


@njit(cache=True)
def _corner_update(x: FloatArray, P: FloatArray, corners: FloatArray, z_r: FloatArray,
                   R: FloatArray, ux: float, uy: float,
                   gate_chi2: float) -> tuple[int, float]:
    """(row, d^2) of the mapped corner with the smallest d^2 to a corner measured in R, if
    inside the gate, and x, P updated with it in place; row -1 (x, P unchanged) if none."""
    z, state = (z_r[0], z_r[1]), (x[0], x[1], x[2], x[3])
    c, s = math.cos(x[2]), math.sin(x[2])
    best, best_d2 = -1, np.inf
    for k in range(len(corners)):
        nu, H = _corner_model(corners, k, z, state, c, s, ux, uy)
        d2 = _d2(nu, H, P, R)
        if d2 < best_d2:
            best, best_d2 = k, d2
    if best < 0 or not best_d2 < gate_chi2:
        return -1, best_d2
    nu, H = _corner_model(corners, best, z, state, c, s, ux, uy)
    _update(x, P, nu, H, R)
    return best, best_d2


@njit(cache=True)
def _nearest_car(x: FloatArray, car_line: tuple[float, float, float, float], ux: float,
                 uy: float) -> int:
    """The index of the car nearest the robot at state x (Eq. 2 solved for the index):
    car_line is (origin x, origin y) of the belt in W, s_0 and the spacing d."""
    origin_x, origin_y, first_car_x_b_m, spacing_m = car_line
    along = ux * (x[0] - origin_x) + uy * (x[1] - origin_y)
    return round((x[3] + first_car_x_b_m - along) / spacing_m)


@njit(cache=True)
def _fuse_features(measured_lines: FloatArray, line_covs: FloatArray, line_ends_r: FloatArray,
                   corner_lines: np.ndarray, corner_points_r: FloatArray,
                   corner_covs: FloatArray, used_lines: np.ndarray, x: FloatArray, P: FloatArray,
                   lines: FloatArray, corners: FloatArray, first: int, ux: float, uy: float,
                   gate_chi2: float, margin_m: float,
                   car_line: tuple[float, float, float, float], has_cars: bool,
                   nearest_car: int) -> tuple[int, int, int]:
    """Fuse a scan's features from feature ``first`` on, in order (the lines, then the corners):
    :func:`_line_update` for each line (used_lines[k] set if it matched), then
    :func:`_corner_update` for each corner neither of whose lines (corner_lines (C, 2)) was
    used. With cars, it stops after an update that moves the nearest car (:func:`_nearest_car`)
    away from ``nearest_car``: the tables no longer hold the nearby cars. Returns (the next
    feature, the number of features, the number fused)."""
    count, fused = len(measured_lines), 0
    total = count + len(corner_points_r)
    for k in range(first, total):
        if k < count:
            row, _ = _line_update(x, P, lines, measured_lines[k, 0], measured_lines[k, 1],
                                  line_covs[k], line_ends_r[k], ux, uy, gate_chi2, margin_m)
            used_lines[k] = row >= 0
        elif used_lines[corner_lines[k - count, 0]] or used_lines[corner_lines[k - count, 1]]:
            continue
        else:
            row, _ = _corner_update(x, P, corners, corner_points_r[k - count],
                                    corner_covs[k - count], ux, uy, gate_chi2)
        if row >= 0:
            fused += 1
            if has_cars and _nearest_car(x, car_line, ux, uy) != nearest_car:
                return k + 1, total, fused
    return total, total, fused


@njit(cache=True)
def _fuse_scan(ranges_m: FloatArray, directions_r: FloatArray, mount_x_m: float,
               mount_y_m: float, increment_rad: float, feature_parameters: KernelParameters,
               used_lines: np.ndarray, x: FloatArray, P: FloatArray, lines: FloatArray,
               corners: FloatArray, first: int, ux: float, uy: float, gate_chi2: float,
               margin_m: float, car_line: tuple[float, float, float, float], has_cars: bool,
               nearest_car: int) -> tuple[int, int, int]:
    """:func:`_fuse_features` of the features of a laser scan
    (:func:`navstack.features.scan_features`; extracted again if the fusion resumes)."""
    found = scan_features(ranges_m, directions_r, mount_x_m, mount_y_m, increment_rad,
                          feature_parameters)
    return _fuse_features(found[0], found[1], found[2], found[5], found[6], found[7], used_lines,
                          x, P, lines, corners, first, ux, uy, gate_chi2, margin_m, car_line,
                          has_cars, nearest_car)


@njit(cache=True)
def _predict(x: FloatArray, P: FloatArray, dt: float, previous: tuple[float, float, float, float],
             current: tuple[float, float, float, float],
             q: tuple[float, float, float, float]) -> None:
    """Eq. 3 from twists (vx, vy, omega, v_b) in R at k-1 and k, on x and P in place.

    F = I but for d p_k / d theta = perp dp (both rotations depend on theta, theta_new =
    theta + const; perp = [[0, -1], [1, 0]]), i.e. F = I + f e_theta^T with
    f = (-dp_y, dp_x, 0, 0), so F P F^T = P + f P_theta. + P_.theta f^T + P_thth f f^T
    (P_theta. the theta row of P, P_.theta its theta column); Q = diag(q) dt.
    """
    theta = x[2]
    theta_new = theta + 0.5 * dt * (previous[2] + current[2])
    c, s, c_new, s_new = math.cos(theta), math.sin(theta), math.cos(theta_new), math.sin(theta_new)
    prev_x, prev_y = c * previous[0] - s * previous[1], s * previous[0] + c * previous[1]
    new_x, new_y = c_new * current[0] - s_new * current[1], s_new * current[0] + c_new * current[1]
    half_dt = 0.5 * dt
    dp_x, dp_y = half_dt * (prev_x + new_x), half_dt * (prev_y + new_y)
    x[0], x[1], x[2] = x[0] + dp_x, x[1] + dp_y, wrap_scalar_compiled(theta_new)
    x[3] += 0.5 * dt * (previous[3] + current[3])
    f = (-dp_y, dp_x, 0.0, 0.0)
    row, column = P[2, :].copy(), P[:, 2].copy()
    for i in range(DOF):
        for j in range(DOF):
            P[i, j] += f[i] * row[j] + column[i] * f[j] + f[i] * f[j] * row[2]
        P[i, i] += q[i] * dt


def normalised_errors_squared(states: ArrayLike, covariances: ArrayLike,
                              truths: ArrayLike) -> FloatArray:
    """NEES e^T P^-1 e (N,) of states (N, 4) with covariances (N, 4, 4) against the true
    states (N, 4), the error's theta wrapped."""
    error = np.asarray(states, dtype=float) - np.asarray(truths, dtype=float)
    error[:, 2] = wrap_angle(error[:, 2])
    solved = np.linalg.solve(np.asarray(covariances, dtype=float), error[..., None])[..., 0]
    return ((error[:, 0] * solved[:, 0] + error[:, 1] * solved[:, 1])
            + (error[:, 2] * solved[:, 2] + error[:, 3] * solved[:, 3]))


# ---------------------------------------------------------------- the filter
class BeltEkf:
    """EKF over [x_r, y_r, theta_r, p_b] with static and car features.

    The kernels above update the state x (4,) and the covariance P (4, 4) in place; the
    properties give copies.
    """

    def __init__(self, static_map: StaticMap, initial_pose_w: Pose2D, initial_p_b_m: float,
                 config: EkfConfig) -> None:
        self.map = static_map
        self.config = config
        self._x = np.array([initial_pose_w.x, initial_pose_w.y, initial_pose_w.theta,
                            initial_p_b_m], dtype=float)
        self._P = np.diag([config.initial_sigma_xy_m**2, config.initial_sigma_xy_m**2,
                          config.initial_sigma_theta_rad**2, config.initial_sigma_p_b_m**2])
        self._last: tuple[float, float, float, float] | None = None     # (vx, vy, omega, v_b)
        self._diffusion = (float(config.velocity_noise_m2_s),
                           float(config.yaw_rate_noise_rad2_s), float(config.belt_noise_m2_s))
        self._belt_direction = tuple(self.belt_direction_w.tolist())
        features = static_map.features_w
        self._static_lines = np.array([seg.points for seg in features.segments]).reshape(-1, 2, 2)
        self._static_corners = np.array(features.corners, dtype=float).reshape(-1, 2)
        self._tables_cache: tuple[int | None, FloatArray, FloatArray] | None = None
        cars = static_map.cars
        # where the car line starts (W) and how it is spaced, for _nearest_car
        self._car_line = None if cars is None else (
            float(cars.belt.frame_w.x), float(cars.belt.frame_w.y),
            float(cars.first_car_x_b_m), float(cars.spacing_m))

    @property
    def x(self) -> FloatArray:
        """The state [x_r, y_r, theta_r, p_b] (a copy)."""
        return self._x.copy()

    @property
    def P(self) -> FloatArray:  # noqa: N802 (the covariance is P in the equations)
        """The covariance of the state (a copy)."""
        return self._P.copy()

    @property
    def pose_w(self) -> Pose2D:
        x, y, theta, _ = self._x.tolist()
        return Pose2D(x, y, theta)

    @property
    def p_b_m(self) -> float:
        return float(self._x[3])

    @property
    def sigma(self) -> FloatArray:
        """The standard deviations sqrt(diag P)."""
        return np.sqrt(self._P.diagonal())

    @property
    def belt_direction_w(self) -> FloatArray:
        return self.map.belt.direction_w

    # ---------------------------------------------------------------- prediction (Eq. 3)
    def predict(self, dt_s: float, twist_r: Twist2D, belt_speed_m_s: float,
                belt_speed_sigma_m_s: float) -> None:
        current = (float(twist_r.vx), float(twist_r.vy), float(twist_r.omega),
                   float(belt_speed_m_s))
        previous, self._last = self._last or current, current
        if dt_s <= 0.0:
            return
        q_v, q_omega, q_b = self._diffusion
        _predict(self._x, self._P, float(dt_s), previous, current,
                 (q_v, q_v, q_omega, q_b + float(belt_speed_sigma_m_s) ** 2 * dt_s))

    # ---------------------------------------------------------------- updates (Eq. 5)
    def _nearest_car(self) -> int | None:
        """The index of the car nearest the robot; None without cars."""
        if self._car_line is None:
            return None
        return _nearest_car(self._x, self._car_line, *self._belt_direction)

    def _car_indices(self) -> range:
        """The cars near the robot (the previous, the nearest and the next)."""
        nearest = self._nearest_car()
        return range(nearest - 1, nearest + 2)

    def _tables(self) -> tuple[FloatArray, FloatArray]:
        """The mapped-line and mapped-corner tables: the static features, then the nearby
        cars' at p_b = 0 (rebuilt when the nearest car changes)."""
        nearest = self._nearest_car()
        if self._tables_cache is None or self._tables_cache[0] != nearest:
            segments, corners = [], []
            for index in () if nearest is None else range(nearest - 1, nearest + 2):
                features = self.map.cars.car_features_w(index, 0.0)
                segments += [seg.points for seg in features.segments]
                corners += features.corners
            lines = np.concatenate((self._static_lines, np.reshape(segments, (-1, 2, 2))))
            points = np.concatenate((self._static_corners, np.reshape(corners, (-1, 2))))
            moving_lines = np.arange(len(lines)) >= len(self._static_lines)
            moving_corners = np.arange(len(points)) >= len(self._static_corners)
            self._tables_cache = (nearest, _line_table(lines, moving_lines, self.belt_direction_w),
                                  _corner_table(points, moving_corners))
        return self._tables_cache[1], self._tables_cache[2]

    def update_line(self, alpha_rad: float, rho_m: float, cov: ArrayLike,
                    endpoints_r: ArrayLike) -> Association | None:
        """Fuse one line feature measured in R; None if it matches no mapped line.

        Candidates: the mapped segments the measured one overlaps (its endpoints, put into W
        at the estimated pose, within overlap_margin_m of the mapped segment).
        """
        lines, _ = self._tables()
        ux, uy = self._belt_direction
        row, d2 = _line_update(
            self._x, self._P, lines, float(alpha_rad), float(rho_m), kernel_array(cov, 2, 2),
            kernel_array(endpoints_r, 2, 2), ux, uy, self.config.gate_chi2,
            self.config.overlap_margin_m)
        if row < 0:
            return None
        return Association("line", bool(lines[row, _MOVING]), d2)

    def update_corner(self, point_r: ArrayLike, cov: ArrayLike) -> Association | None:
        """Fuse one corner measured in R; None if it matches no mapped corner."""
        _, corners = self._tables()
        ux, uy = self._belt_direction
        row, d2 = _corner_update(self._x, self._P, corners, kernel_array(point_r, 2),
                                 kernel_array(cov, 2, 2), ux, uy, self.config.gate_chi2)
        if row < 0:
            return None
        return Association("corner", bool(corners[row, _CORNER_MOVING]), d2)

    def fuse_features(self, lines: FloatArray, line_covs: FloatArray, line_ends_r: FloatArray,
                      corner_lines: np.ndarray, corner_points_r: FloatArray,
                      corner_covs: FloatArray) -> int:
        """Fuse the features of one scan measured in R, in order, and return how many matched:
        each line (alpha, rho) (L, 2) with its covariance (L, 2, 2) and endpoints (L, 2, 2), as
        :meth:`update_line`; then each corner (C, 2) with its covariance (C, 2, 2), as
        :meth:`update_corner`, unless one of its two lines (indices (C, 2) into the lines) was
        used: a corner adds information only where neither of its lines did."""
        return self._fuse(_fuse_features, (
            lines, line_covs, line_ends_r, corner_lines, corner_points_r, corner_covs,
            np.zeros(len(lines), dtype=np.bool_)))

    def fuse_laser_scan(self, scan: LaserScan, mount: LaserMount,
                        features: FeatureConfig) -> int:
        """:meth:`fuse_features` of the lines and corners of a laser scan from the scanner on
        ``mount`` (:func:`navstack.features.feature_arrays`), extracted in the same kernel."""
        return self._fuse(_fuse_scan, (
            scan.ranges_m, scan.directions_r(mount), mount.x_m, mount.y_m,
            scan.angle_increment_rad, kernel_parameters(features),
            np.zeros(scan.n_beams, dtype=np.bool_)))       # more than the lines there can be

    def _fuse(self, kernel: Callable[..., tuple[int, int, int]], measured: tuple) -> int:
        """Run a fusion kernel (:func:`_fuse_features` or :func:`_fuse_scan`) on the measured
        features until it has fused them all, with the tables of the cars near the robot."""
        ux, uy = self._belt_direction
        gate, margin = self.config.gate_chi2, self.config.overlap_margin_m
        has_cars = self._car_line is not None
        car_line = self._car_line if has_cars else (0.0, 0.0, 0.0, 1.0)
        first, total, fused = 0, 1, 0
        while first < total:       # or the nearest car changed: on with the new tables
            lines, corners = self._tables()
            first, total, more = kernel(*measured, self._x, self._P, lines, corners, first, ux,
                                        uy, gate, margin, car_line, has_cars,
                                        self._tables_cache[0] if has_cars else 0)
            fused += more
        return fused

    def car_pose_w(self, index: int) -> Pose2D:
        """Eq. 2 at the estimated belt position."""
        return self.map.cars.car_pose_w(index, self.p_b_m)

    def nees(self, true_pose_w: Pose2D, true_p_b_m: float) -> float:
        """Normalised estimation error squared of the whole state (chi^2 with 4 dof)."""
        truth = (true_pose_w.x, true_pose_w.y, true_pose_w.theta, true_p_b_m)
        return float(normalised_errors_squared([self._x], [self._P], [truth])[0])
