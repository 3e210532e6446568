"""Time-indexed occupancy of the grid by people: where the planners must not be, and when.

A :class:`Prediction` gives, at times t_k after now, a person's mean position mu_k and
covariance Sigma_k. Step k of the occupancy covers the time interval [e_k, e_{k+1}) with

    e_0 = 0 (now),   e_k = (t_{k-1} + t_k) / 2,   e_T = t_{T-1} + (t_{T-1} - e_{T-1}),

i.e. each prediction time owns the half steps on either side of it, the first step reaches
back to now and the last one half a step past the horizon. The caller's offset ``t0_s`` is
added to every edge, so the edges are on the planner's clock. Outside [e_0, e_T) every cell
is free: the prediction says nothing there (SIPP's last safe interval is open-ended).

The body at step k is a convex set B_k, the Minkowski sum of three sets about mu_k:

* the n-sigma ellipse E_k = {x : x^T Sigma_k^-1 x <= n^2}, with each principal standard
  deviation sigma_i = sqrt(lambda_i) capped at ``max_sigma_m`` (semi-axes n sigma_i);
* the body disc of radius r = ``person_radius_m``;
* the segment S_k swept by the mean during the step, from m(e_k) to m(e_{k+1}), where m is
  the mean interpolated linearly between prediction times (extrapolated at both ends). A fast
  walker thus leaves no holes between steps (whatever its speed: the segment is always
  swept, not only beyond one radius per step); a person standing still has S_k = {0}.

For a person standing still B_k reaches r + n sigma_i along each principal axis, like the
ellipse with semi-axes r + n sigma_i, but it is larger between the axes: that ellipse lies
*inside* E (+) disc (it is not a superset) and misses up to 0.16 m of it for r = 0.25 m and
a 2-sigma ellipse of semi-axes 3 m x 0 m, so it is not used. Within a step the uncertainty
is the sample's, Sigma_k (not interpolated). At the defaults, n = 2 keeps out 86 % of a
Gaussian's mass, and sigma is capped at 1.5 m (semi-axes up to 3 m).

A cell (i, j) = (row, column), covering x in [x0 + j s, x0 + (j+1) s) and y in
[y0 + i s, y0 + (i+1) s) as in :mod:`navstack.planning.costmap`, is occupied at step k when
its centre lies in B_k (boundary included, to 1e-9 m). B_k is convex, so each grid row
meets it in one interval of x. With the support function h(n) = |diag(b) V^T n| + r |n| +
max(n.a, n.c) (V, b the ellipse's axes and semi-axes, a and c the segment's ends relative
to mu), the right end of the row at height y above mu is

    x_max(y) = min over slopes s of  g(s) = h((1, s)) - s y,

a convex 1-D minimisation; every slope gives a half-plane that contains B_k, so an
approximate minimum errs outwards. It is bracketed first, for all rows at once, between two
polygons at ~80 normals (evenly spaced, at evenly spaced points of the ellipse, and square
to the sweep): the one through B_k's support points (inside B_k) and the one of its tangent
lines (outside). Where no cell centre falls between the two (all but ~1 % of row ends) that
decides the row; elsewhere safeguarded Newton on g' from the polygons' bracket gives
x_max to rounding. The left end is the right end of -B_k at -y. Only rows within each
body's vertical extent are visited, and there is no Python loop over cells or steps.

The occupancy uses the prediction's own times: each step is an interval and the planner asks
about continuous times (:meth:`TimedOccupancy.is_free`, :meth:`TimedOccupancy.free_intervals`),
so resampling would add nothing but cut the corners of a curving prediction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humans.prediction.base import Prediction
from humans.trajectory import FloatArray
from navstack.config import StrictConfig, param
from navstack.planning.grid import GridFrame

BoolArray = NDArray[np.bool_]

_NORMALS = 64             # evenly spaced normals of the bounding polygons (a half turn)
_ELLIPSE_NORMALS = 16     # and normals at evenly spaced points of the ellipse
_OUTER_MARGIN_M = 1e-6    # on the outer polygon, for the rounding of its vertices
_NEWTON_STEPS = 40        # at most, for the exact ends (a few in practice)
_SLACK_M = 1e-9           # cell centres this close to the boundary count as inside
_STEEPEST = 0.5 * math.pi - 1e-6   # |s| <= 1e6: bounds the rounding of g(s) ~ |s| eps


@dataclass(frozen=True)
class OccupancyConfig(StrictConfig):
    person_radius_m: float = param(0.25, gt=0.0, le=3.0, unit="m",
                                   doc="the person's body: a disc of this radius, or her body "
                                       "grown by a robot and a clearance (<= 3 m)")
    n_sigma: float = param(2.0, ge=0.0, le=10.0, doc="uncertainty kept out: the n-sigma ellipse "
                           "of the position (2: 86 % of a Gaussian; 10: all of it)")
    max_sigma_m: float = param(1.5, ge=0.0, le=10.0, unit="m",
                               doc="cap on each principal standard deviation (<= 10 m: a third "
                                   "of a hall)")


@dataclass(frozen=True, eq=False)
class TimedOccupancy:
    """Occupied cells per time step on one grid.

    Step k covers [``edges_s[k]``, ``edges_s[k+1]``) (s, on the caller's clock: the
    prediction's times plus ``t0_s``); ``occupied`` (T, rows, cols) is read-only. Outside
    [edges_s[0], edges_s[-1]) every cell is free. T = 0 (a single edge) is the empty
    workstation.
    """

    edges_s: FloatArray
    origin_m: tuple[float, float]
    resolution_m: float
    occupied: BoolArray

    def __post_init__(self) -> None:
        edges = np.array(self.edges_s, dtype=float).reshape(-1)
        occupied = np.asarray(self.occupied)
        if occupied.dtype != np.bool_ or occupied.flags.writeable:
            occupied = occupied.astype(bool)
        if occupied.ndim != 3:
            raise ValueError(f"occupied: expected (T, rows, cols), got shape {occupied.shape}")
        if len(edges) != len(occupied) + 1:
            raise ValueError(f"edges_s: expected T + 1 = {len(occupied) + 1} edges, "
                             f"got {len(edges)}")
        if not (np.isfinite(edges).all() and (np.diff(edges) > 0.0).all()):
            raise ValueError("edges_s: expected finite, strictly increasing times")
        origin = tuple(float(v) for v in np.asarray(self.origin_m, float).reshape(-1))
        if len(origin) != 2 or not all(map(math.isfinite, origin)):
            raise ValueError(f"origin_m: expected finite (x, y), got {self.origin_m!r}")
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0.0):
            raise ValueError(f"resolution_m: expected > 0, got {self.resolution_m!r}")
        edges.flags.writeable = False
        occupied.flags.writeable = False
        object.__setattr__(self, "edges_s", edges)
        object.__setattr__(self, "origin_m", origin)
        object.__setattr__(self, "resolution_m", float(self.resolution_m))
        object.__setattr__(self, "occupied", occupied)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape[1], self.occupied.shape[2]

    @property
    def grid(self) -> GridFrame:
        """The cells' frame in W: the same type as the costmap's, so a planner can check
        that the two lie on the same cells."""
        return GridFrame(self.origin_m, self.resolution_m, self.shape)

    @property
    def n_steps(self) -> int:
        return len(self.occupied)

    def step_of(self, t_s: ArrayLike) -> NDArray[np.int_]:
        """The step holding each time (the rule above), -1 outside the occupancy's span."""
        k = np.searchsorted(self.edges_s, np.asarray(t_s, float), side="right") - 1
        return np.where(k < self.n_steps, k, -1)

    def occupied_at(self, t_s: float) -> BoolArray:
        """The (rows, cols) occupied cells at one time (all free outside the span)."""
        k = int(self.step_of(t_s))
        return self.occupied[k] if k >= 0 else np.zeros(self.shape, dtype=bool)

    def is_free(self, cells: ArrayLike, t_s: ArrayLike) -> BoolArray:
        """Whether cells (..., 2) of (row, col) are free at times t_s (broadcast against the
        cells' leading shape). Cells off the grid raise ValueError."""
        ij = np.asarray(cells)
        if ij.shape[-1:] != (2,) or not np.issubdtype(ij.dtype, np.integer):
            raise ValueError(f"cells: expected integer (row, col) pairs (..., 2), got "
                             f"{ij.dtype} {ij.shape}")
        if ((ij < 0) | (ij >= np.array(self.shape))).any():
            raise ValueError(f"cells: expected rows < {self.shape[0]} and cols < "
                             f"{self.shape[1]}, non-negative")
        k, row, col = np.broadcast_arrays(self.step_of(t_s), ij[..., 0], ij[..., 1])
        inside = k >= 0
        busy = np.zeros(k.shape, dtype=bool)
        busy[inside] = self.occupied[k[inside], row[inside], col[inside]]
        return ~busy

    def free_intervals(self, cell: tuple[int, int]) -> list[tuple[float, float]]:
        """The maximal intervals (start_s, end_s) from ``edges_s[0]`` on where the cell is
        free; the last is open-ended (end_s = inf). What SIPP calls the safe intervals."""
        i, j = cell
        if not (0 <= i < self.shape[0] and 0 <= j < self.shape[1]):
            raise ValueError(f"cell: expected a cell of the {self.shape} grid, got {cell!r}")
        busy = np.concatenate([[False], self.occupied[:, i, j], [False]])
        rises = np.flatnonzero(~busy[:-1] & busy[1:])       # step where an occupied run starts
        rises = rises[rises > 0]                            # not at edges_s[0]: no free run before
        falls = np.flatnonzero(busy[:-1] & ~busy[1:])       # step where a free run starts
        starts = [float(self.edges_s[0])] if not busy[1] else []
        starts += [float(self.edges_s[k]) for k in falls]
        ends = [float(self.edges_s[k]) for k in rises] + [math.inf]
        return list(zip(starts, ends, strict=True))

    def union(self, other: TimedOccupancy) -> TimedOccupancy:
        """Occupied by either: several people on one grid (edges need not agree)."""
        if (self.shape, self.origin_m, self.resolution_m) != \
                (other.shape, other.origin_m, other.resolution_m):
            raise ValueError(f"other: expected the same grid ({self.shape} cells of "
                             f"{self.resolution_m:g} m at {self.origin_m}), got {other.shape} "
                             f"of {other.resolution_m:g} m at {other.origin_m}")
        if not other.n_steps or not self.n_steps:
            return self if other.n_steps == 0 else other
        if np.array_equal(self.edges_s, other.edges_s):
            edges, occupied = self.edges_s, self.occupied | other.occupied
        else:
            edges = np.union1d(self.edges_s, other.edges_s)
            occupied = self._on_steps(edges[:-1]) | other._on_steps(edges[:-1])
        occupied.flags.writeable = False                    # ours: no defensive copy
        return TimedOccupancy(edges, self.origin_m, self.resolution_m, occupied)

    def _on_steps(self, starts_s: FloatArray) -> BoolArray:
        """Occupancy during intervals that start at ``starts_s`` and lie within one step."""
        k = self.step_of(starts_s)
        out = np.zeros((len(k), *self.shape), dtype=bool)
        out[k >= 0] = self.occupied[k[k >= 0]]
        return out


def occupancy_from_prediction(prediction: Prediction, origin_m: ArrayLike,
                              shape: tuple[int, int], resolution_m: float,
                              config: OccupancyConfig = OccupancyConfig(),
                              t0_s: float = 0.0) -> TimedOccupancy:
    """One person's occupancy of the grid (``origin_m`` the lower-left corner, ``shape``
    (rows, cols) of ``resolution_m`` cells), step edges offset by ``t0_s`` (module doc)."""
    origin, rows_cols, cell_m = _checked_grid(origin_m, shape, resolution_m)
    if not math.isfinite(t0_s):
        raise ValueError(f"t0_s: expected a finite time in s, got {t0_s!r}")
    t, mean, axes, semi_m = _checked_steps(prediction, config)
    edges = _step_edges(t)
    ends = _mean_at(edges, t, mean)
    bodies = _Bodies(axes, semi_m, config.person_radius_m, ends[:-1] - mean, ends[1:] - mean)
    occupied = _rasterise(mean, bodies, origin, rows_cols, cell_m)
    return TimedOccupancy(edges + t0_s, (origin[0], origin[1]), cell_m, occupied)


def occupancy_from_predictions(predictions: Sequence[Prediction], origin_m: ArrayLike,
                               shape: tuple[int, int], resolution_m: float,
                               config: OccupancyConfig = OccupancyConfig(),
                               t0_s: float = 0.0) -> TimedOccupancy:
    """Several people: the union of their occupancies (none: an all-free occupancy)."""
    origin, rows_cols, cell_m = _checked_grid(origin_m, shape, resolution_m)
    result = TimedOccupancy(np.array([t0_s]), (origin[0], origin[1]), cell_m,
                            np.zeros((0, *rows_cols), dtype=bool))
    for prediction in predictions:
        result = result.union(occupancy_from_prediction(prediction, origin, rows_cols, cell_m,
                                                        config, t0_s))
    return result


def _checked_grid(origin_m: ArrayLike, shape: tuple[int, int],
                  resolution_m: float) -> tuple[FloatArray, tuple[int, int], float]:
    origin = np.asarray(origin_m, float).reshape(-1)
    if origin.shape != (2,) or not np.isfinite(origin).all():
        raise ValueError(f"origin_m: expected finite (x, y), got {origin_m!r}")
    if len(shape) != 2 or not all(isinstance(n, (int, np.integer)) and n > 0 for n in shape):
        raise ValueError(f"shape: expected (rows, cols) positive integers, got {shape!r}")
    if not (isinstance(resolution_m, (int, float)) and math.isfinite(resolution_m)
            and resolution_m > 0.0):
        raise ValueError(f"resolution_m: expected a number > 0 in m, got {resolution_m!r}")
    return origin, (int(shape[0]), int(shape[1])), float(resolution_m)


def _checked_steps(prediction: Prediction, config: OccupancyConfig
                   ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Times, means, and the n-sigma ellipses: principal axes (T, 2, 2) (columns) and
    semi-axes n min(sigma_i, sigma_max) (T, 2)."""
    t, mean, cov = prediction.t_s, prediction.mean_m, prediction.cov_m2
    if not len(t):
        raise ValueError("prediction: expected at least one time, got none")
    if t[0] < 0.0 or (len(t) == 1 and t[0] == 0.0):
        raise ValueError(f"prediction.t_s: expected times after now (>= 0, and > 0 for a "
                         f"single one), got t_s[0] = {t[0]:g}")
    for name, value in (("t_s", t), ("mean_m", mean), ("cov_m2", cov)):
        if not np.isfinite(value).all():
            raise ValueError(f"prediction.{name}: expected finite values")
    if not np.allclose(cov, cov.transpose(0, 2, 1), rtol=1e-9, atol=1e-12):
        raise ValueError("prediction.cov_m2: expected symmetric matrices")
    eigenvalues, axes = np.linalg.eigh(cov)
    negative = eigenvalues < -1e-12 * (1.0 + np.abs(eigenvalues).max())
    if negative.any():
        k = int(np.flatnonzero(negative.any(axis=1))[0])
        raise ValueError(f"prediction.cov_m2: expected positive semi-definite matrices, "
                         f"step {k} has eigenvalue {eigenvalues[k].min():g} m^2")
    sigma = np.sqrt(np.clip(eigenvalues, 0.0, None))
    return t, mean, axes, config.n_sigma * np.minimum(sigma, config.max_sigma_m)


def _step_edges(t: FloatArray) -> FloatArray:
    middles = 0.5 * (t[1:] + t[:-1])
    last = 2.0 * t[-1] - (middles[-1] if len(middles) else 0.0)
    return np.concatenate([[0.0], middles, [last]])


def _mean_at(times: FloatArray, t: FloatArray, mean: FloatArray) -> FloatArray:
    """The mean at ``times`` (N, 2), linear between prediction times and extrapolated."""
    if len(t) == 1:
        return np.repeat(mean, len(times), axis=0)
    k = np.clip(np.searchsorted(t, times) - 1, 0, len(t) - 2)
    fraction = (times - t[k]) / (t[k + 1] - t[k])
    return mean[k] + fraction[:, None] * (mean[k + 1] - mean[k])


@dataclass(frozen=True)
class _Bodies:
    """N bodies B = E (+) disc(r) (+) [a, c] about their means: E with principal axes
    ``axes`` (N, 2, 2) (columns) and semi-axes ``semi_m`` (N, 2); a, c (N, 2) the ends of
    the swept segment. Kept in the principal frame: the support function of E is then a
    sum of squares, without the cancellation of n^T A n for a long, thin ellipse."""

    axes: FloatArray
    semi_m: FloatArray
    r: float
    a: FloatArray
    c: FloatArray

    def __getitem__(self, index: NDArray[np.int_]) -> _Bodies:
        return _Bodies(self.axes[index], self.semi_m[index], self.r, self.a[index],
                       self.c[index])

    def and_mirrored(self) -> _Bodies:
        """These bodies, then -B for each (the same ellipse and disc, the segment mirrored)."""
        return _Bodies(np.concatenate([self.axes, self.axes]),
                       np.concatenate([self.semi_m, self.semi_m]), self.r,
                       np.concatenate([self.a, -self.a]), np.concatenate([self.c, -self.c]))

    def ellipse_support(self, nx: FloatArray, ny: FloatArray
                        ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """h_E(n) and E's support point (x, y) for directions (N, ...) (n need not be unit)."""
        extra = (slice(None),) + (None,) * (np.ndim(nx) - 1)
        V, b = self.axes[extra], self.semi_m[extra]
        w0 = b[..., 0] ** 2 * (V[..., 0, 0] * nx + V[..., 1, 0] * ny)
        w1 = b[..., 1] ** 2 * (V[..., 0, 1] * nx + V[..., 1, 1] * ny)
        h = np.sqrt(w0 * (V[..., 0, 0] * nx + V[..., 1, 0] * ny)
                    + w1 * (V[..., 0, 1] * nx + V[..., 1, 1] * ny))
        with np.errstate(divide="ignore"):
            inverse = np.where(h > 0.0, 1.0 / h, 0.0)
        return h, (V[..., 0, 0] * w0 + V[..., 0, 1] * w1) * inverse, \
            (V[..., 1, 0] * w0 + V[..., 1, 1] * w1) * inverse


def _rasterise(mean: FloatArray, bodies: _Bodies, origin: FloatArray, shape: tuple[int, int],
               cell_m: float) -> BoolArray:
    """The (T, rows, cols) cells whose centres lie in each step's body B_k (read-only)."""
    k, row, dy = _rows(mean, bodies, origin, shape[0], cell_m)
    # both ends of every row at once: the left end of B at dy is minus the right end of -B
    # at -dy, and bodies T .. 2T-1 are the -B
    both = bodies.and_mirrored()
    body, height = np.concatenate([k, k + len(mean)]), np.concatenate([dy, -dy])
    sign = np.repeat([1.0, -1.0], len(k))
    centre = sign * ((mean[body % len(mean), 0] - origin[0]) / cell_m - 0.5)

    def cell_index(extent_m: FloatArray) -> FloatArray:
        """The last column inside (right ends), or minus the first one (left ends)."""
        return np.floor(extent_m / cell_m + centre + _SLACK_M / cell_m)

    inner, extent, low, high = _polygon_extents(both, body, height)
    unsure = cell_index(inner) != cell_index(extent)
    extent[unsure] = np.minimum(extent[unsure], _right_extent(
        both[body[unsure]], height[unsure], low[unsure], high[unsure]))
    index = cell_index(extent)
    j_first = np.maximum(-index[len(k):], 0).astype(int)
    width = np.maximum(np.minimum(index[:len(k)], shape[1] - 1) - j_first + 1, 0).astype(int)
    start = (k * shape[0] + row) * shape[1] + j_first
    occupied = np.zeros((len(mean), *shape), dtype=bool)
    occupied.reshape(-1)[np.repeat(start - np.cumsum(width) + width, width)
                         + np.arange(width.sum())] = True
    occupied.flags.writeable = False
    return occupied


def _rows(mean: FloatArray, bodies: _Bodies, origin: FloatArray, rows: int,
          cell_m: float) -> tuple[NDArray[np.int_], NDArray[np.int_], FloatArray]:
    """Every (step, row) whose centre line meets the step's body, and its height dy above
    the step's mean."""
    reach = bodies.ellipse_support(np.zeros(len(mean)), np.ones(len(mean)))[0] + bodies.r
    top = mean[:, 1] + reach + np.maximum(bodies.a[:, 1], bodies.c[:, 1])
    bottom = mean[:, 1] - reach + np.minimum(bodies.a[:, 1], bodies.c[:, 1])
    first = np.maximum(np.ceil((bottom - origin[1]) / cell_m - 0.5 - _SLACK_M), 0).astype(int)
    last = np.minimum(np.floor((top - origin[1]) / cell_m - 0.5 + _SLACK_M), rows - 1)
    counts = np.maximum(last.astype(int) - first + 1, 0)
    k = np.repeat(np.arange(len(mean)), counts)
    row = first[k] + np.arange(len(k)) - np.repeat(np.cumsum(counts) - counts, counts)
    return k, row, origin[1] + (row + 0.5) * cell_m - mean[k, 1]


def _polygon_extents(bodies: _Bodies, body: NDArray[np.int_], dy: FloatArray
                     ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Right ends of rows (body index, height dy) from inside and from outside: on the
    polygon through B's support points and on the polygon of its tangent lines, at the same
    normals (:func:`_right_normals`); and the normal angles between which the exact end's
    normal lies. Both ends are infinite where they cannot be trusted."""
    phi = _right_normals(bodies)
    nx, ny = np.cos(phi), np.sin(phi)                                       # (B, K)
    a, c = bodies.a[:, :, None], bodies.c[:, :, None]
    na, nc = nx * a[:, 0] + ny * a[:, 1], nx * c[:, 0] + ny * c[:, 1]
    on_a = na >= nc
    h, ex, ey = bodies.ellipse_support(nx, ny)
    h = h + bodies.r + np.maximum(na, nc)
    px = ex + bodies.r * nx + np.where(on_a, a[:, 0], c[:, 0])               # support points
    py = ey + bodies.r * ny + np.where(on_a, a[:, 1], c[:, 1])
    det = nx[:, :-1] * ny[:, 1:] - ny[:, :-1] * nx[:, 1:]
    parallel = det < 1e-8           # (nearly) the same line: a point of B on it will do
    with np.errstate(divide="ignore", invalid="ignore"):
        vx = np.where(parallel, px[:, :-1], (h[:, :-1] * ny[:, 1:] - h[:, 1:] * ny[:, :-1]) / det)
        vy = np.where(parallel, py[:, :-1], (nx[:, :-1] * h[:, 1:] - nx[:, 1:] * h[:, :-1]) / det)
    keys, query = _chain_keys(py, body, dy)
    inner = np.interp(query, keys, px.ravel())
    size = phi.shape[1]
    m = np.clip(np.searchsorted(keys, query, side="right") - 1 - body * size, 0, size - 2)
    outer = np.interp(*_chain_keys(vy, body, dy)[::-1], vx.ravel()) + _OUTER_MARGIN_M
    # the top and bottom rows may run along a flat side, where np.interp picks either end:
    # left to the exact solve
    fraction = query - 2.0 * body
    extreme = (fraction < 1e-9) | (fraction > 1.0 - 1e-9)
    inner[extreme], outer[extreme] = -np.inf, np.inf
    return inner, outer, phi[body, m], phi[body, m + 1]


def _right_normals(bodies: _Bodies) -> FloatArray:
    """Normal angles in [-pi/2, pi/2], sorted, for each body (B, K): evenly spaced (the
    disc), the normals at evenly spaced points of the ellipse (its flat sides when it is
    long and thin) and the normal of the swept segment (B's flat sides)."""
    even = np.linspace(-0.5 * math.pi, 0.5 * math.pi, _NORMALS + 1)
    V, b = bodies.axes, bodies.semi_m
    theta = np.arange(_ELLIPSE_NORMALS) * math.pi / _ELLIPSE_NORMALS
    # the normal at V (b1 cos t, b2 sin t) is V (cos t / b1, sin t / b2), i.e. V (b2 cos, b1 sin)
    normal = (V[:, :, :1] * (b[:, 1:] * np.cos(theta))[:, None]
              + V[:, :, 1:] * (b[:, :1] * np.sin(theta))[:, None])
    d = bodies.c - bodies.a
    angles = np.concatenate([np.broadcast_to(even, (len(b), len(even))),
                             np.arctan2(normal[:, 1], normal[:, 0]),
                             np.arctan2(d[:, :1], -d[:, 1:])], axis=1)
    return np.sort(angles - math.pi * np.round(angles / math.pi), axis=1)


def _chain_keys(y: FloatArray, body: NDArray[np.int_],
                dy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Search keys for the right chains (B, K) of vertex heights, bottom to top, of all
    bodies at once (body b's chain mapped onto [2b, 2b + 1]), and the rows' keys."""
    y = np.maximum.accumulate(y, axis=1)
    low, span = y[:, 0], np.maximum(y[:, -1] - y[:, 0], 1e-12)
    keys = 2.0 * np.arange(len(y))[:, None] + (y - low[:, None]) / span[:, None]
    return keys.ravel(), 2.0 * body + np.clip((dy - low[body]) / span[body], 0.0, 1.0)


def _right_extent(bodies: _Bodies, dy: FloatArray, low: FloatArray,
                  high: FloatArray) -> FloatArray:
    """max x over each body on the line y = dy (one row each): min over slopes s of
    g(s) = h((1, s)) - s dy (module doc), with the minimiser's normal angle in [low, high].
    Safeguarded Newton on g' in the angle; every slope tried bounds the extent from above,
    so the smallest g seen is kept."""
    g = _Section(bodies, dy)
    low, high = np.clip(low, -_STEEPEST, _STEEPEST), np.clip(high, -_STEEPEST, _STEEPEST)
    angle = 0.5 * (low + high)
    s = np.tan(angle)
    result = np.minimum.reduce([g.value(np.tan(low)), g.value(np.tan(high)), g.value(s),
                                *(g.value(kink) for kink in g.kinks())])
    # a corner of g at an end of the bracket (a flat side of B) is the minimiser when g
    # rises from it: that end's value is already exact
    done = (g.derivatives(np.tan(low + 1e-12))[0] >= 0.0) \
        | (g.derivatives(np.tan(high - 1e-12))[0] <= 0.0)
    for _ in range(_NEWTON_STEPS):
        slope, curvature = g.derivatives(s)
        rising = slope > 0.0
        low, high = np.where(rising, low, angle), np.where(rising, angle, high)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = angle - slope / (curvature * (1.0 + s * s))
        step = np.where((step >= low) & (step <= high), step, 0.5 * (low + high))
        done |= np.abs(step - angle) < 1e-13
        angle, s = step, np.tan(step)
        result = np.minimum(result, g.value(s))
        if done.all():
            break
    return result


@dataclass(frozen=True)
class _Section:
    """g(s) = h_E((1, s)) + r sqrt(1 + s^2) + max(a_x + s a_y, c_x + s c_y) - s dy for N
    rows at once (s of shape (N,)), h_E((1, s)) = sqrt(sum_i b_i^2 u_i^2), u_i = v_i.(1, s)."""

    bodies: _Bodies
    dy: FloatArray

    def value(self, s: FloatArray) -> FloatArray:
        a, c = self.bodies.a, self.bodies.c
        ends = np.maximum(a[:, 0] + s * a[:, 1], c[:, 0] + s * c[:, 1])
        return (self.bodies.ellipse_support(np.ones_like(s), s)[0]
                + self.bodies.r * np.hypot(1.0, s) + ends - s * self.dy)

    def derivatives(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """g'(s) and g''(s); at a corner, one side's."""
        V, b, r = self.bodies.axes, self.bodies.semi_m, self.bodies.r
        u0, u1 = V[:, 0, 0] + s * V[:, 1, 0], V[:, 0, 1] + s * V[:, 1, 1]
        root = np.sqrt((b[:, 0] * u0) ** 2 + (b[:, 1] * u1) ** 2)
        w = np.hypot(1.0, s)
        a, c = self.bodies.a, self.bodies.c
        on_a = a[:, 0] + s * a[:, 1] >= c[:, 0] + s * c[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            first = np.where(root > 0.0, (b[:, 0] ** 2 * u0 * V[:, 1, 0]
                                          + b[:, 1] ** 2 * u1 * V[:, 1, 1]) / root, 0.0)
            second = np.where(root > 0.0, (b[:, 0] * b[:, 1]) ** 2 / root**3, 0.0)
        slope = first + r * s / w + np.where(on_a, a[:, 1], c[:, 1]) - self.dy
        return slope, second + r / w**3

    def kinks(self) -> tuple[FloatArray, ...]:
        """The slopes where g may have a corner, where B has a flat side: normal to the swept
        segment, and normal to either axis of the ellipse (a corner when it is a segment).
        Candidates only (0 where undefined; any slope is a valid bound), no steeper than
        tan(_STEEPEST), beyond which rounding could cut B."""
        d = self.bodies.c - self.bodies.a
        V = self.bodies.axes
        steepest = math.tan(_STEEPEST)
        with np.errstate(divide="ignore", invalid="ignore"):
            slopes = (-d[:, 0] / d[:, 1], -V[:, 0, 0] / V[:, 1, 0], -V[:, 0, 1] / V[:, 1, 1])
        return tuple(np.clip(np.where(np.isnan(s), 0.0, s), -steepest, steepest)
                     for s in slopes)
