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

import bisect
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, Pose2D, Twist2D, rotate_xy, wrap_scalar
from navstack.map import FeatureSet, StaticMap

DOF = 4
_EYE = np.eye(DOF)
_LEFT_NORMAL = np.array([-1.0, 1.0])  # (d_x, d_y)[::-1] * this = (-d_y, d_x), exactly
_SLACK = 1e-9                         # round-off allowance of the candidate pre-filter (rad, m)

_HRow = tuple[float, float, float, float]        # a row of H, in plain floats
_Matrix = list[list[float]]                      # P or R, in plain floats
_Endpoints = tuple[tuple[float, float], tuple[float, float]]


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


# ---------------------------------------------------------------- mapped lines
class _MappedLine(NamedTuple):
    """A mapped segment a line feature may match; a car's is given at p_b = 0."""

    start_x: float
    start_y: float
    normal_x: float           # n = (-t_y, t_x)
    normal_y: float
    moving: bool              # a car's: it moves by p_b u_b
    unit_x: float             # t, the unit direction
    unit_y: float
    length_m: float
    start_along_m: float      # t . start
    along_per_p_b: float      # t . u_b for a car, 0 for a static segment
    normal_angle_rad: float   # atan2(n)
    flipped_angle_rad: float  # atan2(-n)

    def overlaps(self, endpoints_w: _Endpoints, p_b_m: float, margin_m: float) -> bool:
        """Whether the measured segment (endpoints in W) overlaps this one within the margin:
        the endpoints' positions along it, s = t . p - (t . start + p_b t . u_b), reach into
        [-margin, length + margin]."""
        (ax, ay), (bx, by) = endpoints_w
        start = self.start_along_m + p_b_m * self.along_per_p_b
        s_a = (ax * self.unit_x + ay * self.unit_y) - start
        s_b = (bx * self.unit_x + by * self.unit_y) - start
        return max(s_a, s_b) >= -margin_m and min(s_a, s_b) <= self.length_m + margin_m


class _Offsets(NamedTuple):
    """Parallel mapped lines by their offset along the common normal g: sorted offsets
    g . start, and the rows they belong to."""

    offsets: list[float]
    rows: list[int]

    @classmethod
    def of(cls, members: list[tuple[float, int]]) -> _Offsets:
        members.sort()
        return cls([offset for offset, _ in members], [k for _, k in members])

    def within(self, centre: float, distance: float, tolerance: float) -> list[int]:
        """Rows whose offset is within tolerance of centre - distance or centre + distance
        (distance >= 0)."""
        offsets, rows = self
        low = bisect.bisect_left(offsets, centre - distance - tolerance)
        high = bisect.bisect_right(offsets, centre + distance + tolerance)
        if distance <= tolerance or low == high:
            return rows[low:high]
        return (rows[low:bisect.bisect_right(offsets, centre - distance + tolerance)]
                + rows[bisect.bisect_left(offsets, centre + distance - tolerance):high])


class _Reach(NamedTuple):
    """How far from a measured line a mapped one can be and still pass the gate."""

    angle_rad: float          # between their normals, mod pi
    rho_m: float              # between their distances from the robot


class _Parallel(NamedTuple):
    """The mapped lines whose normal is g up to its sign. The cars' (given at p_b = 0) move by
    p_b u_b, so their offsets by p_b g . u_b: they slide unless g . u_b = 0."""

    angle_rad: float          # atan2(g) mod pi
    normal: tuple[float, float]
    offset_per_p_b: float     # of the sliding ones, g . u_b
    fixed: _Offsets
    sliding: _Offsets


@dataclass(frozen=True)
class _MappedLines:
    """The mapped segments a line feature may match, and an index over them.

    ``rows`` holds the static segments, then the nearby cars' (at p_b = 0).

    The index: the rows grouped by direction (their normal's angle mod pi), each group sorted
    by the offset g . start of its lines along the group's normal g. A measured line can pass
    the gate only against a mapped line whose normal is within a bound of its own (mod pi) and
    whose distance from the robot is within a bound of its rho (:func:`_line_reach`). So
    :meth:`candidates` skips the groups out of the angle bound and, in each other one, bisects
    the offsets for the two windows g . p_r -+ rho (a car's offset slides by p_b g . u_b);
    the few rows found get the overlap test. They come in row order, as from a search of
    every row, so a tie in d^2 goes to the same row.
    """

    rows: tuple[_MappedLine, ...]
    groups: tuple[_Parallel, ...]

    @classmethod
    def of(cls, segments_w: FloatArray, moving: np.ndarray,
           belt_direction_w: FloatArray) -> _MappedLines:
        starts = segments_w[:, 0]
        direction = segments_w[:, 1] - starts
        lengths = np.linalg.norm(direction, axis=1)
        units = direction / lengths[:, None]
        normals = direction[:, ::-1] * _LEFT_NORMAL / lengths[:, None]
        columns = (starts.tolist(), normals.tolist(), moving.tolist(), units.tolist(),
                   lengths.tolist(), np.einsum("ki,ki->k", units, starts).tolist(),
                   np.where(moving, units @ belt_direction_w, 0.0).tolist())
        rows = tuple(
            _MappedLine(*start, *normal, bool(car), *unit, length, along, per_p_b,
                        math.atan2(normal[1], normal[0]), math.atan2(-normal[1], -normal[0]))
            for start, normal, car, unit, length, along, per_p_b in zip(*columns, strict=True))
        return cls(rows, _parallel_groups(rows, belt_direction_w.tolist()))

    def candidates(self, state: list[float], heading_rad: float, rho_m: float,
                   endpoints_w: _Endpoints, reach: _Reach, margin_m: float) -> list[_MappedLine]:
        """The rows (in order) a measured line (normal at heading_rad in W, distance rho_m,
        endpoints in W) may match: those within reach of it that it overlaps."""
        near = [self.rows[k] for k in self._near(state, heading_rad, rho_m, reach)]
        return [row for row in near if row.overlaps(endpoints_w, state[3], margin_m)]

    def _near(self, state: list[float], heading_rad: float, rho_m: float,
              reach: _Reach) -> list[int]:
        """Indices (sorted) of the rows whose normal is within reach.angle_rad (mod pi) of
        heading_rad and whose distance from the robot is within reach.rho_m of rho_m."""
        x, y, _, p_b = state
        near = []
        for angle, (g_x, g_y), offset_per_p_b, fixed, sliding in self.groups:
            off = (heading_rad - angle) % math.pi
            if reach.angle_rad < off < math.pi - reach.angle_rad:
                continue
            g_dot_p = g_x * x + g_y * y
            near += fixed.within(g_dot_p, rho_m, reach.rho_m)
            if sliding.rows:
                near += sliding.within(g_dot_p - offset_per_p_b * p_b, rho_m, reach.rho_m)
        near.sort()
        return near


def _parallel_groups(rows: tuple[_MappedLine, ...],
                     belt_direction: list[float]) -> tuple[_Parallel, ...]:
    """The rows grouped by their normal's angle mod pi; g is the first one's normal."""
    ux, uy = belt_direction
    groups: dict[float, tuple[tuple[float, float], list, list]] = {}
    for k, row in enumerate(rows):
        (g_x, g_y), fixed, sliding = groups.setdefault(row.normal_angle_rad % math.pi,
                                                       ((row.normal_x, row.normal_y), [], []))
        slides = row.moving and g_x * ux + g_y * uy != 0.0
        (sliding if slides else fixed).append((g_x * row.start_x + g_y * row.start_y, k))
    return tuple(_Parallel(angle, (g_x, g_y), g_x * ux + g_y * uy, _Offsets.of(fixed),
                           _Offsets.of(sliding))
                 for angle, ((g_x, g_y), fixed, sliding) in groups.items())


def _endpoints_w(endpoints_r: ArrayLike, state: list[float]) -> _Endpoints:
    """A measured segment's endpoints (2, 2) in R, put into W at the pose in state."""
    x, y, theta, _ = state
    c, s = math.cos(theta), math.sin(theta)
    (ax, ay), (bx, by) = np.asarray(endpoints_r, dtype=float).tolist()
    return (ax * c - ay * s + x, ax * s + ay * c + y), (bx * c - by * s + x, bx * s + by * c + y)


def canonical_line(alpha_rad: float, rho_m: float) -> tuple[float, float]:
    """The same line with rho >= 0."""
    if rho_m < 0.0:
        return wrap_scalar(alpha_rad + math.pi), -rho_m
    return wrap_scalar(alpha_rad), rho_m


def _line_innovation(row: _MappedLine, alpha: float, rho: float, state: list[float],
                     belt_direction: tuple[float, float],
                     ) -> tuple[tuple[float, float], _HRow]:
    """Innovation (alpha, rho) of a measured line against one mapped line and the rho row of
    H."""
    start_x, start_y, nx, ny, moving = (row.start_x, row.start_y, row.normal_x, row.normal_y,
                                        row.moving)
    x, y, theta, p_b = state
    ux, uy = belt_direction
    if moving:
        start_x, start_y = start_x + ux * p_b, start_y + uy * p_b
    rho_w, n_dot_p = nx * start_x + ny * start_y, nx * x + ny * y
    normal_angle = row.normal_angle_rad
    if rho_w - n_dot_p < 0.0:                      # orient the normal away from the robot
        nx, ny, rho_w, n_dot_p = -nx, -ny, -rho_w, -n_dot_p
        normal_angle = row.flipped_angle_rad
    nu = (wrap_scalar(alpha - (normal_angle - theta)), rho - (rho_w - n_dot_p))
    return nu, (-nx, -ny, 0.0, nx * ux + ny * uy if moving else 0.0)


# ---------------------------------------------------------------- the filter
class BeltEkf:
    """EKF over [x_r, y_r, theta_r, p_b] with static and car features.

    The covariance P is a numpy array, computed with numpy's matrix products as written in
    the equations (so is the gain that updates x); the association (which mapped feature a
    measurement is) works in plain floats, and so does the state between the products.
    """

    def __init__(self, static_map: StaticMap, initial_pose_w: Pose2D, initial_p_b_m: float,
                 config: EkfConfig) -> None:
        self.map = static_map
        self.config = config
        self._x = [float(initial_pose_w.x), float(initial_pose_w.y),
                   float(initial_pose_w.theta), float(initial_p_b_m)]
        self.P = np.diag([config.initial_sigma_xy_m**2, config.initial_sigma_xy_m**2,
                          config.initial_sigma_theta_rad**2, config.initial_sigma_p_b_m**2])
        self._last: tuple[Twist2D, float] | None = None
        self._belt_direction = tuple(self.belt_direction_w.tolist())
        self._static_lines = np.array([seg.points for seg in static_map.features_w.segments]
                                      ).reshape(-1, 2, 2)
        self._static_corners = np.array(static_map.features_w.corners, dtype=float).reshape(-1, 2)
        self._car_cache: tuple[range, FeatureSet] | None = None
        self._mapped_lines_cache: _MappedLines | None = None    # for the cached cars
        cars = static_map.cars
        # where the car line starts (W) and how it is spaced, for _car_indices
        self._car_line = None if cars is None else (
            cars.belt.frame_w.x, cars.belt.frame_w.y, cars.first_car_x_b_m, cars.spacing_m)

    @property
    def x(self) -> FloatArray:
        """The state [x_r, y_r, theta_r, p_b] (a new array: the filter keeps it as floats)."""
        return np.array(self._x)

    @property
    def pose_w(self) -> Pose2D:
        return Pose2D(*self._x[:3])

    @property
    def p_b_m(self) -> float:
        return self._x[3]

    @property
    def sigma(self) -> FloatArray:
        """The standard deviations sqrt(diag P)."""
        return np.sqrt(self.P.diagonal())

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
        x, y, theta, p_b = self._x
        theta_new = theta + 0.5 * dt_s * (previous_twist.omega + twist_r.omega)
        prev_x, prev_y = rotate_xy(previous_twist.vx, previous_twist.vy, theta)
        new_x, new_y = rotate_xy(twist_r.vx, twist_r.vy, theta_new)
        half_dt = 0.5 * dt_s
        dp_x, dp_y = half_dt * (prev_x + new_x), half_dt * (prev_y + new_y)
        self._x = [x + dp_x, y + dp_y, wrap_scalar(theta_new),
                   p_b + 0.5 * dt_s * (previous_belt + belt_speed_m_s)]
        # d p_k / d theta: both rotations depend on theta (theta_new = theta + const), so
        # d p / d theta = perp dp with perp = [[0, -1], [1, 0]]
        F = _EYE.copy()
        F[0, 2], F[1, 2] = -dp_y, dp_x
        c = self.config
        Q = np.diag([c.velocity_noise_m2_s * dt_s, c.velocity_noise_m2_s * dt_s,
                     c.yaw_rate_noise_rad2_s * dt_s,
                     (c.belt_noise_m2_s + belt_speed_sigma_m_s**2 * dt_s) * dt_s])
        self.P = F.dot(self.P).dot(F.T) + Q

    # ---------------------------------------------------------------- updates (Eq. 5)
    def _update(self, innovation: ArrayLike, H: FloatArray, R: FloatArray) -> None:
        """S = H P H^T + R, K = P H^T S^-1, x += K nu and the Joseph form
        P = (I - K H) P (I - K H)^T + K R K^T.

        ndarray.dot makes the same BLAS calls as @ (so the same floats) at less cost per call
        on these small arrays.
        """
        S = H.dot(self.P).dot(H.T) + R
        K = self.P.dot(H.T).dot(np.linalg.inv(S))
        x, y, theta, p_b = self._x
        dx, dy, dtheta, dp_b = K.dot(innovation).tolist()
        self._x = [x + dx, y + dy, wrap_scalar(theta + dtheta), p_b + dp_b]
        I_KH = _EYE - K.dot(H)
        self.P = I_KH.dot(self.P).dot(I_KH.T) + K.dot(R).dot(K.T)

    def _car_indices(self) -> range:
        """The cars near the robot (the previous, the nearest and the next)."""
        origin_x, origin_y, first_car_x_b_m, spacing_m = self._car_line
        ux, uy = self._belt_direction
        x, y, _, p_b = self._x
        along = ux * (x - origin_x) + uy * (y - origin_y)
        nearest = round((p_b + first_car_x_b_m - along) / spacing_m)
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
            moving = moving + self.belt_direction_w * self._x[3]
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

        Candidates: the mapped segments the measured one overlaps, among those near enough
        in angle and distance to pass the gate (:class:`_MappedLines` has the index), each
        worked out in plain floats (numpy's cost per call would dominate).
        """
        alpha, rho = canonical_line(alpha_rad, rho_m)
        state, R = self._x, np.asarray(cov, dtype=float)
        P_floats, R_floats, gate_chi2 = self.P.tolist(), R.tolist(), self.config.gate_chi2
        best = None
        for row in self._mapped_lines().candidates(
                state, alpha + state[2], rho, _endpoints_w(endpoints_r, state),
                _line_reach(P_floats, R_floats, gate_chi2), self.config.overlap_margin_m):
            nu, h = _line_innovation(row, alpha, rho, state, self._belt_direction)
            d2 = _line_d2(nu, h, P_floats, R_floats, gate_chi2)
            if d2 is not None and (best is None or d2 < best[0]):
                best = (d2, nu, h, row.moving)
        if best is None:
            return None
        d2, nu, h, moving = best
        self._update(nu, np.array([[0.0, 0.0, -1.0, 0.0], h]), R)
        return Association("line", moving, d2)

    def update_corner(self, point_r: ArrayLike, cov: ArrayLike) -> Association | None:
        """Fuse one corner measured in R; None if it matches no mapped corner."""
        corners, moving = self._candidates("corner")
        if len(corners) == 0:
            return None
        theta = self._x[2]
        c, s = math.cos(theta), math.sin(theta)
        rot_t = np.array([[c, s], [-s, c]])
        d_rot_t = np.array([[-s, c], [-c, -s]])
        rel = corners - np.array(self._x[:2])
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
        x, y, theta, p_b = self._x
        error = np.array([x - true_pose_w.x, y - true_pose_w.y,
                          wrap_scalar(theta - true_pose_w.theta), p_b - true_p_b_m])
        return float(error @ np.linalg.solve(self.P, error))


def _line_d2(nu: tuple[float, float], h: _HRow, P: _Matrix, R: _Matrix,
             gate_chi2: float) -> float | None:
    """d^2 = nu^T S^-1 nu of a line innovation if it is inside the gate, else None.

    S = H P H^T + R with H = [[0, 0, -1, 0], h]. d^2 >= nu_alpha^2 / S_00 rules most
    candidates out before S is complete.
    """
    (p00, p01, p02, p03), (p10, p11, p12, p13), (p20, p21, p22, p23), (p30, p31, p32, p33) = P
    (r00, r01), (r10, r11) = R
    nu_a, nu_r = nu
    s00 = p22 + r00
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


def _line_reach(P: _Matrix, R: _Matrix, gate_chi2: float) -> _Reach:
    """Bounds on |nu_alpha| and |nu_rho| of a line innovation inside the gate: d^2 >=
    nu_alpha^2 / S_00 and d^2 >= nu_rho^2 / S_11, where S_00 = P_thth + R_00 and
    S_11 = h P h^T + R_11 <= 2 (P_xx + P_yy + P_bb) + R_11 (|h|^2 <= 2, and h has no theta
    part). The rho bound is doubled, and both get _SLACK, for round-off."""
    s00 = P[2][2] + R[0][0]
    s11_bound = 2.0 * (P[0][0] + P[1][1] + P[3][3]) + R[1][1]
    return _Reach(math.sqrt(gate_chi2 * s00) + _SLACK,
                  2.0 * math.sqrt(gate_chi2 * s11_bound) + _SLACK)
