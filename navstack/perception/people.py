"""People as the robot's laser scanners see them: found in the returns the map does not
explain, and tracked with a Kalman filter.

Each sweep (the returns p_n of both scanners in W, placed with the robot's pose estimate)
goes through four steps.

1. Unexplained returns. The map explains a return p if it lies within e = ``explained_m`` of
   a mapped static segment s = (a, b) (the walls' centre lines, the sides of columns and
   fixtures), or of the rectangle K (length L, width W) of a car at the belt position p_b the
   robot estimates (Eq. 2 of Unhelkar et al., IEEE RAM 2018, :class:`navstack.map.CarLine`)::

       d(p, s) = |a + t (b - a) - p|,   t = clip((p - a).(b - a) / |b - a|^2, 0, 1)
       d(p, K) = |(max(|u| - L/2, 0), max(|v| - W/2, 0))|,   (u, v): p in the car's frame

   (0 inside the car). Every explained return is dropped.
2. Clusters: single linkage with gap g = ``cluster_gap_m``, the connected components of the
   graph that joins two returns at most g apart. A cluster is a person if it holds at least
   ``min_points`` returns and its width (the largest distance between two of them) is at
   most ``max_width_m``.
3. Position. A scanner sees only the near side of a body, so the mean of a cluster's returns
   lies between the body's centre and the robot: r sin(a) / a from the centre for an arc of
   half-angle a of a circle of radius r (0.64 r for a half circle), so even the mean moved
   by r away from the robot is r (1 - sin(a) / a) off. The position is the centre of a
   circle of the fixed radius r = ``person_radius_m`` fitted by least squares::

       c = argmin_c  sum_n (|p_n - c| - r)^2

   by Gauss-Newton from c_0 = mean + r u, u the unit vector from the viewpoint (the robot)
   to the mean: with e_n = |p_n - c| - r and J_n = -(p_n - c)^T / |p_n - c|,
   c <- c - (J^T J)^-1 J^T e. The radius is held because a free radius is poorly determined
   on an arc of less than half a circle. The fit's other minimum, the mirror centre on the
   robot's side of the arc, is refused: a fit that ends nearer the viewpoint than the mean
   ((c - mean) . u < 0), or more than 1.5 r from the mean (the mean of points on a circle
   lies within r of its centre), or on a singular J^T J, or that has not converged, gives
   c_0 instead. The fit's covariance is sigma_r^2 (J^T J)^-1 (sigma_r: the range noise), r^2 I
   for c_0: a few returns on the edge of a half-hidden body fix its centre poorly along the
   arc, and the filter must know it.
4. Tracking: a Kalman filter per track on x = (x, y, v_x, v_y) in W, constant velocity
   driven by continuous white acceleration noise of spectral density q (m^2/s^3)
   (Bar-Shalom, Li and Kirubarajan, "Estimation with Applications to Tracking and
   Navigation", Wiley 2001, Sec. 6.2.2), over the time T between sweeps::

       x_k = F x_(k-1) + w,   F = [[I, T I], [0, I]],
                              Q = E[w w^T] = q [[T^3/3 I, T^2/2 I], [T^2/2 I, T I]]
       z_k = H x_k + v,       H = [I, 0],   R = E[v v^T] = sigma_z^2 I + C_fit
       predict:  x <- F x,   P <- F P F^T + Q
       update:   nu = z - H x,   S = H P H^T + R,   K = P H^T S^-1,
                 x <- x + K nu,  P <- (I - K H) P (I - K H)^T + K R K^T   (Joseph form)

   (sigma_z: the pose error that places the returns, C_fit: the fit's covariance).
   Association is nearest neighbour with a chi^2 gate: the pairs (track, detection) with
   d^2 = nu^T S^-1 nu <= gamma (``gate_chi2``) are taken in increasing d^2, each track and
   each detection at most once (greedy global nearest neighbour). A detection that no track
   took and that lies in no track's gate starts a tentative track at x = (z, 0, 0) with
   P = [[R, 0], [0, sigma_v^2 I]]; it is confirmed after
   ``confirm_hits`` hits in consecutive sweeps and dies at a miss before that. A confirmed
   track without a hit coasts on its prediction (a person hidden by a car or a fixture) and
   dies once more than ``lost_after_s`` have passed since its last hit; the coasted samples
   after its last hit are then dropped from its history. "The person" is the confirmed track
   with the most hits (the older one on a tie). Any number of detections (none, several) is
   handled alike.

A track's history (time, position, velocity and covariance, one sample per sweep from its
birth) is what a caller needs to build a trajectory of the person, e.g.
``humans.trajectory.Trajectory(f"track-{h.track_id}", h.t_s, h.xy_w_m)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from navstack.config import StrictConfig, param
from navstack.errors import NavstackError
from navstack.geometry import FloatArray
from navstack.map import CarLine, StaticMap


class TrackingError(NavstackError, ValueError):
    """The tracker got a time that does not increase, or returns that are not (N, 2)."""


@dataclass(frozen=True)
class PeopleConfig(StrictConfig):
    """Detecting people in laser returns and tracking them."""

    explained_m: float = param(
        0.15, unit="m", ge=0.0, le=1.0,
        doc="e: a return this close to a mapped segment or car is the map's (1 cm range "
            "noise plus cm of pose error; <= 1 m, or a person by a wall vanishes)")
    cluster_gap_m: float = param(
        0.3, unit="m", gt=0.0, le=2.0,
        doc="g: single-linkage gap (beams 0.5 deg apart are 9 cm apart at 10 m; <= 2 m)")
    min_points: int = param(3, ge=1, le=1000,
                            doc="fewer returns in a cluster are noise (<= 1000: a sweep pair)")
    max_width_m: float = param(
        0.8, unit="m", gt=0.0, le=3.0,
        doc="widest cluster taken for a person: a torso or a pair of legs is ~0.6 m "
            "(<= 3 m, a car's width)")
    person_radius_m: float = param(
        0.25, unit="m", gt=0.0, le=1.0,
        doc="r of the circle fit: the body disc of the simulated people (PlaybackConfig, "
            "WorkerConfig); <= 1 m")
    range_sigma_m: float = param(
        0.01, unit="m", gt=0.0, le=1.0,
        doc="sigma_r of a return about the circle: the S300's 1 cm range noise "
            "(LaserConfig.range_noise_m); <= 1 m")
    measurement_sigma_m: float = param(
        0.03, unit="m", gt=0.0, le=1.0,
        doc="sigma_z of a detection beyond its fit: the EKF's <= 3 cm position error that "
            "places the returns (tests/hrc/test_localization_experiment.py); <= 1 m")
    accel_noise_m2_s3: float = param(
        1.0, unit="m^2/s^3", gt=0.0, le=100.0,
        doc="q: a walker's speed changes by sqrt(q T) ~ 1 m/s over T = 1 s (starting, "
            "stopping, turning); <= 100 (10 m/s in 1 s, a sprint's start)")
    initial_speed_sigma_m_s: float = param(
        1.5, unit="m/s", gt=0.0, le=5.0,
        doc="sigma_v of a new track: walking speeds are within ~1.5 m/s; <= 5 m/s (running)")
    gate_chi2: float = param(9.21, gt=0.0, le=100.0,
                             doc="gamma: the chi^2 quantile of 2 dof at 99 % (<= 100: 10 sigma)")
    confirm_hits: int = param(3, ge=1, le=100,
                              doc="hits in consecutive sweeps to confirm a track (3 = 0.12 s "
                                  "at 25 Hz; <= 100, 4 s)")
    lost_after_s: float = param(
        1.5, unit="s", gt=0.0, le=30.0,
        doc="a confirmed track coasts this long without a hit (occlusion by a car or a "
            "fixture, ~1 s); <= 30 s")


@dataclass(frozen=True)
class Detection:
    """One cluster taken for a person: the fitted centre (m, W), the fit's covariance (2, 2)
    (m^2), the number of returns and the width (m)."""

    centre_w: tuple[float, float]
    covariance_w: FloatArray
    points: int
    width_m: float


@dataclass(frozen=True)
class PersonTrack:
    """A track's estimate after the last sweep: state (x, y, v_x, v_y) in W (m, m/s) and its
    covariance (4, 4) in that order."""

    track_id: int
    t_s: float
    xy_w_m: tuple[float, float]
    v_w_m_s: tuple[float, float]
    covariance: FloatArray
    hits: int
    last_hit_s: float

    @property
    def speed_m_s(self) -> float:
        return math.hypot(*self.v_w_m_s)

    @property
    def position_sigma_m(self) -> float:
        """Square root of the largest eigenvalue of the position covariance."""
        return float(math.sqrt(max(np.linalg.eigvalsh(self.covariance[:2, :2]))))


@dataclass(frozen=True)
class TrackHistory:
    """One track over time: ``t_s`` (N,) s, ``xy_w_m`` (N, 2) m and ``v_w_m_s`` (N, 2) m/s in
    W, ``covariance`` (N, 4, 4) of (x, y, v_x, v_y), ``hit`` (N,): a detection updated it."""

    track_id: int
    t_s: FloatArray
    xy_w_m: FloatArray
    v_w_m_s: FloatArray
    covariance: FloatArray
    hit: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.t_s)


# --------------------------------------------------------------------------- detection


def _segment_distances_m(points_w: FloatArray, segments_w: FloatArray) -> FloatArray:
    """min_j d(p_n, s_j) (N,) of step 1; inf without segments."""
    if len(segments_w) == 0:
        return np.full(len(points_w), np.inf)
    a, ab = segments_w[:, 0], segments_w[:, 1] - segments_w[:, 0]            # (M, 2)
    ap = points_w[:, None, :] - a[None]                                       # (N, M, 2)
    squared = np.maximum(np.einsum("mi,mi->m", ab, ab), 1e-30)
    t = np.clip(np.einsum("nmi,mi->nm", ap, ab) / squared, 0.0, 1.0)
    return np.hypot(*np.moveaxis(ap - t[..., None] * ab, -1, 0)).min(axis=1)


def _car_distances_m(points_w: FloatArray, cars: CarLine, p_b_m: float) -> FloatArray:
    """min_i d(p_n, K_i) (N,) of step 1 over the cars whose centre is on the belt's extent.
    Car i is centred at x_B = p_b + s_0 - i d; the index nearest a return's x_B and its two
    neighbours hold the car nearest it (the cars are shorter than their spacing d)."""
    belt = cars.belt
    local = belt.to_belt_frame(points_w)                                      # (N, 2) in B
    base = p_b_m + cars.first_car_x_b_m                                       # car i: base - i d
    nearest = np.round((base - local[:, 0]) / cars.spacing_m)
    c, s = math.cos(cars.yaw_on_belt_rad), math.sin(cars.yaw_on_belt_rad)
    best = np.full(len(points_w), np.inf)
    for offset in (-1.0, 0.0, 1.0):
        centre_x_b = base - (nearest + offset) * cars.spacing_m
        dx, dy = local[:, 0] - centre_x_b, local[:, 1] - cars.lateral_y_b_m
        u, v = c * dx + s * dy, c * dy - s * dx                               # in the car's I
        gap = np.hypot(np.maximum(np.abs(u) - 0.5 * cars.car_length_m, 0.0),
                       np.maximum(np.abs(v) - 0.5 * cars.car_width_m, 0.0))
        on_belt = (centre_x_b >= belt.start_m) & (centre_x_b <= belt.end_m)
        best = np.minimum(best, np.where(on_belt, gap, np.inf))
    return best


def _map_segments_w(static_map: StaticMap) -> FloatArray:
    return np.array([s.points for s in static_map.features_w.segments],
                    dtype=float).reshape(-1, 2, 2)


def _as_points(points_w: ArrayLike) -> FloatArray:
    points = np.asarray(points_w, dtype=float)
    if points.size == 0:
        return np.zeros((0, 2))
    if points.ndim != 2 or points.shape[1] != 2:
        raise TrackingError(f"laser returns: expected an (N, 2) array of points in W, got "
                            f"shape {points.shape}")
    return points[np.isfinite(points).all(axis=1)]


def unexplained_returns(points_w: ArrayLike, static_map: StaticMap, p_b_m: float,
                        explained_m: float, segments_w: FloatArray | None = None) -> FloatArray:
    """The returns (K, 2) in W of ``points_w`` (N, 2) that the map does not explain (step 1):
    farther than ``explained_m`` from every static segment and every car at belt position
    ``p_b_m``. ``segments_w`` (M, 2, 2): the map's static segments, if already at hand."""
    points = _as_points(points_w)
    segments = _map_segments_w(static_map) if segments_w is None else segments_w
    keep = _segment_distances_m(points, segments) > explained_m
    if static_map.cars is not None and keep.any():
        keep[keep] = _car_distances_m(points[keep], static_map.cars, p_b_m) > explained_m
    return points[keep]


def single_linkage_clusters(points_w: ArrayLike, gap_m: float) -> list[NDArray[np.intp]]:
    """Step 2's clusters of ``points_w`` (N, 2): index arrays (ascending), in the order of
    their first index; two points at most ``gap_m`` apart share a cluster."""
    points = np.asarray(points_w, dtype=float).reshape(-1, 2)
    n = len(points)
    if n == 0:
        return []
    pairs = cKDTree(points).query_pairs(gap_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    order = np.argsort(labels, kind="stable")
    groups = np.split(order, np.flatnonzero(np.diff(labels[order])) + 1)
    return sorted(groups, key=lambda g: int(g[0]))


def cluster_width_m(points_w: FloatArray) -> float:
    """The largest distance (m) between two of the points (N, 2)."""
    if len(points_w) < 2:
        return 0.0
    difference = points_w[:, None, :] - points_w[None, :, :]
    return float(np.sqrt(np.einsum("ijk,ijk->ij", difference, difference).max()))


def fit_person_circle(points_w: ArrayLike, radius_m: float, viewpoint_w: ArrayLike,
                      range_sigma_m: float, iterations: int = 20,
                      tolerance_m: float = 1e-6) -> tuple[FloatArray, FloatArray]:
    """Step 3: the centre (2,) in W of the circle of radius ``radius_m`` fitted to the
    returns (N, 2) seen from ``viewpoint_w`` (2,), and its covariance (2, 2) in m^2."""
    points = np.asarray(points_w, dtype=float).reshape(-1, 2)
    mean = points.mean(axis=0)
    view = mean - np.asarray(viewpoint_w, dtype=float)
    distance = float(np.hypot(*view))
    u = view / distance if distance > 1e-9 else np.array([1.0, 0.0])
    start = mean + radius_m * u
    fallback = (start, np.eye(2) * radius_m ** 2)
    centre = start.copy()
    for _ in range(iterations):
        offsets = points - centre
        ranges = np.hypot(*offsets.T)
        if len(points) < 2 or np.any(ranges < 1e-9):
            return fallback
        jacobian = -offsets / ranges[:, None]
        normal = jacobian.T @ jacobian
        if np.linalg.cond(normal) > 1e8:
            return fallback
        step = np.linalg.solve(normal, jacobian.T @ (ranges - radius_m))
        centre = centre - step
        if float(np.hypot(*step)) < tolerance_m:
            break
    else:
        return fallback                                 # no convergence
    if np.hypot(*(centre - mean)) > 1.5 * radius_m or float(np.dot(centre - mean, u)) < 0.0:
        return fallback                                 # not this arc's circle, or its mirror
    return centre, range_sigma_m ** 2 * np.linalg.inv(normal)


def fit_person_centre(points_w: ArrayLike, radius_m: float, viewpoint_w: ArrayLike
                      ) -> FloatArray:
    """:func:`fit_person_circle`'s centre (2,) in W."""
    return fit_person_circle(points_w, radius_m, viewpoint_w, 1.0)[0]


def detect_people(points_w: ArrayLike, static_map: StaticMap, p_b_m: float,
                  viewpoint_w: ArrayLike, config: PeopleConfig,
                  segments_w: FloatArray | None = None) -> tuple[Detection, ...]:
    """Steps 1-3: the people in one sweep's returns (N, 2) in W, seen from ``viewpoint_w``."""
    points = unexplained_returns(points_w, static_map, p_b_m, config.explained_m, segments_w)
    detections = []
    for group in single_linkage_clusters(points, config.cluster_gap_m):
        if len(group) < config.min_points:
            continue
        cluster = points[group]
        if np.ptp(cluster, axis=0).max() > config.max_width_m:
            continue                                    # wider already along x or y
        width = cluster_width_m(cluster)
        if width > config.max_width_m:
            continue
        (x, y), covariance = fit_person_circle(cluster, config.person_radius_m, viewpoint_w,
                                               config.range_sigma_m)
        covariance.flags.writeable = False
        detections.append(Detection((float(x), float(y)), covariance, len(group), width))
    return tuple(detections)


# --------------------------------------------------------------------------- tracking


_H = np.hstack([np.eye(2), np.zeros((2, 2))])


class _Track:
    """One track's filter and life; ``records`` are (t, x, P, hit) per sweep."""

    def __init__(self, track_id: int, t_s: float, z: FloatArray, R: FloatArray,
                 config: PeopleConfig) -> None:
        self.track_id = track_id
        self.x = np.array([z[0], z[1], 0.0, 0.0])
        self.P = np.eye(4) * config.initial_speed_sigma_m_s ** 2
        self.P[:2, :2] = R
        self.hits = self.streak = 1
        self.confirmed = config.confirm_hits <= 1
        self.last_hit_s = t_s
        self.records: list[tuple[float, FloatArray, FloatArray, bool]] = [
            (t_s, self.x.copy(), self.P.copy(), True)]

    def predict(self, dt_s: float, q: float) -> None:
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt_s
        a, b, c = q * dt_s ** 3 / 3.0, q * dt_s ** 2 / 2.0, q * dt_s
        Q = np.array([[a, 0, b, 0], [0, a, 0, b], [b, 0, c, 0], [0, b, 0, c]])
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q

    def innovation(self, z: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray]:
        return z - self.x[:2], self.P[:2, :2] + R

    def correct(self, z: FloatArray, R: FloatArray) -> None:
        nu, S = self.innovation(z, R)
        K = self.P @ _H.T @ np.linalg.inv(S)
        A = np.eye(4) - K @ _H
        self.x = self.x + K @ nu
        self.P = A @ self.P @ A.T + K @ R @ K.T

    def estimate(self) -> PersonTrack:
        t_s = self.records[-1][0]
        P = self.P.copy()
        P.flags.writeable = False
        return PersonTrack(self.track_id, t_s, (float(self.x[0]), float(self.x[1])),
                           (float(self.x[2]), float(self.x[3])), P, self.hits, self.last_hit_s)

    def history(self, until_last_hit: bool) -> TrackHistory:
        records = self.records
        if until_last_hit:
            last = max(i for i, record in enumerate(records) if record[3])
            records = records[:last + 1]
        t = np.array([r[0] for r in records])
        x = np.array([r[1] for r in records])
        P = np.array([r[2] for r in records])
        hit = np.array([r[3] for r in records], dtype=bool)
        for array in (t, x, P, hit):
            array.flags.writeable = False
        return TrackHistory(self.track_id, t, x[:, :2], x[:, 2:], P, hit)


class PeopleTracker:
    """Detects and tracks people in laser sweeps against ``static_map``: call :meth:`update`
    once per sweep (or :meth:`track` with detections from elsewhere)."""

    def __init__(self, static_map: StaticMap, config: PeopleConfig = PeopleConfig()) -> None:
        self.static_map = static_map
        self.config = config
        self.detections: tuple[Detection, ...] = ()      # the last sweep's
        self._segments_w = _map_segments_w(static_map)
        self._R = np.eye(2) * config.measurement_sigma_m ** 2        # sigma_z^2 I
        self._tracks: list[_Track] = []
        self._finished: list[TrackHistory] = []           # confirmed tracks that died
        self._next_id = 0
        self._t_s: float | None = None

    def update(self, t_s: float, points_w: ArrayLike | None, viewpoint_w: ArrayLike,
               p_b_m: float = 0.0) -> tuple[PersonTrack, ...]:
        """One sweep at ``t_s`` (s): its returns (N, 2) in W, the robot's position (2,) in W
        (where the scanners look from), the belt position p_b (m) the robot estimates.
        ``points_w`` None means no sweep since the last call: nothing changes. An empty
        array is a sweep without returns: every track misses. Returns :attr:`tracks`."""
        if points_w is None:
            return self.tracks
        points = _as_points(points_w)
        self._check_time(t_s)
        self.detections = detect_people(points, self.static_map, p_b_m, viewpoint_w,
                                        self.config, self._segments_w)
        return self.track(t_s, np.array([d.centre_w for d in self.detections]),
                          np.array([d.covariance_w for d in self.detections]))

    def track(self, t_s: float, centres_w: ArrayLike,
              covariances_w: ArrayLike | None = None) -> tuple[PersonTrack, ...]:
        """Step 4 for one sweep at ``t_s`` (s) with detected centres (K, 2) in W and their
        fits' covariances (K, 2, 2) in m^2 (default 0: R = sigma_z^2 I)."""
        self._check_time(t_s)
        z = np.asarray(centres_w, dtype=float).reshape(-1, 2)
        R = self._R + (0.0 if covariances_w is None
                       else np.asarray(covariances_w, dtype=float).reshape(-1, 2, 2))
        R = np.broadcast_to(R, (len(z), 2, 2))
        if self._t_s is not None:
            for track in self._tracks:
                track.predict(t_s - self._t_s, self.config.accel_noise_m2_s3)
        self._t_s = t_s
        taken, gated = self._associate(z, R)
        for track in self._tracks:
            if track in taken:
                track.correct(z[taken[track]], R[taken[track]])
                track.hits += 1
                track.streak += 1
                track.last_hit_s = t_s
                track.confirmed = track.confirmed or track.streak >= self.config.confirm_hits
            else:
                track.streak = 0
            track.records.append((t_s, track.x.copy(), track.P.copy(), track in taken))
        self._retire(t_s)
        used = set(taken.values()) | gated
        for k in range(len(z)):
            if k not in used:
                self._tracks.append(_Track(self._next_id, t_s, z[k], R[k], self.config))
                self._next_id += 1
        return self.tracks

    def _check_time(self, t_s: float) -> None:
        if not math.isfinite(t_s) or (self._t_s is not None and not t_s > self._t_s):
            raise TrackingError(f"t_s: expected a finite time after the last sweep's "
                                f"({self._t_s} s), got {t_s!r}")

    def _associate(self, z: FloatArray, R: FloatArray) -> tuple[dict[_Track, int], set[int]]:
        """Greedy nearest neighbour in d^2 within the gate: {track: detection index}, and
        the detections in some track's gate (they start no track)."""
        pairs, gated = [], set()
        for i, track in enumerate(self._tracks):
            for k in range(len(z)):
                nu, S = track.innovation(z[k], R[k])
                d2 = float(nu @ np.linalg.solve(S, nu))
                if d2 <= self.config.gate_chi2:
                    pairs.append((d2, i, k))
                    gated.add(k)
        taken: dict[_Track, int] = {}
        used: set[int] = set()
        for _, i, k in sorted(pairs):
            track = self._tracks[i]
            if track not in taken and k not in used:
                taken[track] = k
                used.add(k)
        return taken, gated

    def _retire(self, t_s: float) -> None:
        """Tentative tracks die at a miss; confirmed ones lost_after_s after their last hit."""
        alive = []
        for track in self._tracks:
            if not track.confirmed:
                if track.streak > 0:
                    alive.append(track)
            elif t_s - track.last_hit_s > self.config.lost_after_s:
                self._finished.append(track.history(until_last_hit=True))
            else:
                alive.append(track)
        self._tracks = alive

    @property
    def tracks(self) -> tuple[PersonTrack, ...]:
        """The confirmed tracks alive after the last sweep, by id."""
        return tuple(t.estimate() for t in self._tracks if t.confirmed)

    def person(self) -> PersonTrack | None:
        """The person: the confirmed track with the most hits (the older on a tie)."""
        track = self._person_track()
        return None if track is None else track.estimate()

    def _person_track(self) -> _Track | None:
        confirmed = [t for t in self._tracks if t.confirmed]
        return max(confirmed, key=lambda t: (t.hits, -t.track_id)) if confirmed else None

    def person_history(self) -> TrackHistory | None:
        """:meth:`person`'s history from its birth (coasted samples included)."""
        track = self._person_track()
        return None if track is None else track.history(until_last_hit=False)

    def histories(self) -> tuple[TrackHistory, ...]:
        """Every confirmed track so far, by id: those that died (up to their last hit) and
        those alive (up to the last sweep)."""
        alive = [t.history(until_last_hit=False) for t in self._tracks if t.confirmed]
        return tuple(sorted([*self._finished, *alive], key=lambda h: h.track_id))
