"""Local planning with an Elastic Band for a holonomic base (Quinlan & Khatib, "Elastic bands:
connecting path planning and control", ICRA 1993).

The band is a chain of bubbles with centres b_0 ... b_{N-1} in W, from the robot (b_0) to the goal
(b_{N-1}). Positions only: the swerve base can move in any direction, its heading is handled
elsewhere. A bubble is the free disc around its centre::

    r_i = min(rho(b_i), r_max)

with rho the clearance field (how far the robot centre can move from a point before it collides;
<= 0 in collision) and r_max ``max_bubble_m``. Every iteration moves each interior bubble under
the internal contraction (tension), which shortens the band, and the external repulsion from
obstacles closer than rho_0 (``influence_distance_m``)::

    f_c,i = k_c ( (b_{i-1} - b_i) / |b_{i-1} - b_i| + (b_{i+1} - b_i) / |b_{i+1} - b_i| )
    f_r,i = k_r (rho_0 - rho(b_i)) grad rho(b_i)      if rho(b_i) < rho_0,  else 0
    grad rho(b) = ( rho(b + h e_x) - rho(b - h e_x),  rho(b + h e_y) - rho(b - h e_y) ) / 2h

As in Quinlan & Khatib the tangential part of the total force is removed, so that bubbles do
not slide along the band (spacing is left to insertion and removal)::

    f_i = f - (f . t_i) t_i,        t_i = (b_{i+1} - b_{i-1}) / |b_{i+1} - b_{i-1}|

and a bubble moves by a step proportional to its size, at most the fraction s (``step_fraction``)
of its radius, so a free bubble stays inside its old free disc::

    b_i <- b_i + s max(r_i, r_min) f_i / max(1, |f_i|)

(r_min = ``min_bubble_m``: the floor lets a bubble that is in collision still move out.)
The end bubbles are pinned: b_0 to the robot (bubbles it has passed are dropped first) and
b_{N-1} to the goal, which may move between updates.

Neighbours are kept overlapping, |b_i - b_{i+1}| <= o (r_i + r_{i+1}) with o ``overlap``: a bubble
is inserted at the midpoint of every pair that is not (unless the pair is already closer than
r_min: the band cannot be resolved finer), and bubble i is removed when its neighbours overlap
without it, |b_{i-1} - b_{i+1}| <= o (r_{i-1} + r_{i+1}). The band is feasible when every pair
overlaps and no bubble is smaller than r_min.

The command heads for the point where the band leaves the robot's own bubble, at arc length
r_0 along the band (or the goal, if nearer): the straight line there lies in free space. With
d the band length, the speed is::

    v = min(v_max, sqrt(2 a_max d), v_max clip((rho_min - r_min) / (rho_slow - r_min), 0, 1))

where rho_min is the smallest clearance of the bubbles within the braking distance
v_max^2 / (2 a_max) ahead of the robot and rho_slow ``slowdown_clearance_m``; v = 0 when the
robot is within ``goal_tolerance_m`` of the goal or the band is infeasible.

A band that is not connected at the start of an iteration (a sparse global plan, a goal
that jumped) is filled in first, so no force acts across a gap the clearance field has not
seen. Cost: one call of the clearance field per iteration (the bubbles and their four gradient
points together), one for the final radii and one per insertion pass, if any; the forces, the
overlap tests, insertion, removal and the command are compiled loops (numba) over the (N, 2)
bubble centres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray

ClearanceField = Callable[[FloatArray], FloatArray]
"""points (N, 2) in W (m) -> clearance (N,) in m of the robot centre; <= 0 in collision."""

MAX_INSERTION_PASSES = 12   # each pass halves every gap that is too long: 2^12 splits at most
_TINY_M = 1e-12


@dataclass(frozen=True)
class ElasticBandConfig(StrictConfig):
    # the gains weigh forces against each other: beyond 100 one swamps the other
    contraction_gain: float = param(1.0, gt=0.0, le=100.0,
                                    doc="k_c: weight of the internal tension force")
    repulsion_gain: float = param(1.0, ge=0.0, le=100.0, unit="1/m",
                                  doc="k_r: weight of the obstacle repulsion")
    influence_distance_m: float = param(0.6, gt=0.0, le=10.0, unit="m",
                                        doc="rho_0: obstacles farther than this exert no force "
                                            "(<= 10 m, a third of a hall)")
    min_bubble_m: float = param(0.02, gt=0.0, le=1.0, unit="m",
                                doc="r_min: a smaller bubble means the band is blocked "
                                    "(<= 1 m: wider than the base)")
    max_bubble_m: float = param(0.6, gt=0.0, le=10.0, unit="m",
                                doc="r_max: bubbles are capped at this radius (<= 10 m)")
    overlap: float = param(0.7, gt=0.0, lt=1.0,
                           doc="o: neighbours keep |b_i - b_i+1| <= o (r_i + r_i+1)")
    iterations: int = param(8, ge=1, le=1000, doc="force iterations per update")
    step_fraction: float = param(0.3, gt=0.0, lt=1.0,
                                 doc="s: a bubble moves at most s times its radius per iteration")
    max_speed_m_s: float = param(0.5, gt=0.0, le=3.0, unit="m/s",
                                 doc="v_max (<= 3 m/s: beyond AMR speeds near people)")
    max_accel_m_s2: float = param(0.5, gt=0.0, le=10.0, unit="m/s^2",
                                  doc="a_max of the braking profile to the goal (<= 10: ~1 g)")
    goal_tolerance_m: float = param(0.02, gt=0.0, le=1.0, unit="m",
                                    doc="arrived within this distance (<= 1 m: a base length)")
    slowdown_clearance_m: float = param(0.3, gt=0.0, le=10.0, unit="m",
                                        doc="rho_slow: below it the speed scales down linearly "
                                            "(<= 10 m)")
    gradient_step_m: float = param(0.02, gt=0.0, le=1.0, unit="m",
                                   doc="h: central-difference step of the clearance gradient "
                                       "(<= 1 m, the coarsest costmap cell)")

    def validate(self) -> None:
        if self.max_bubble_m <= self.min_bubble_m:
            raise ConfigError(f"max_bubble_m: expected > min_bubble_m ({self.min_bubble_m:g}), "
                              f"got {self.max_bubble_m:g}")
        if self.slowdown_clearance_m <= self.min_bubble_m:
            raise ConfigError("slowdown_clearance_m: expected > min_bubble_m "
                              f"({self.min_bubble_m:g}), got {self.slowdown_clearance_m:g}")


@dataclass(frozen=True)
class BandCommand:
    """What the band asks of the base in one control cycle."""

    velocity_w: tuple[float, float]  # m/s in W
    distance_to_goal_m: float        # along the band
    min_clearance_m: float           # smallest bubble radius, before the max_bubble_m cap
    feasible: bool                   # every neighbour pair overlaps, no bubble below min_bubble_m
    arrived: bool                    # within goal_tolerance_m of the goal


class ElasticBand:
    """Elastic Band local planner: a global plan in, a velocity in W out, every control cycle."""

    def __init__(self, config: ElasticBandConfig) -> None:
        self.config = config
        self._bubbles = np.empty((0, 2))
        self._clearance = np.empty(0)

    def reset(self, path_w: ArrayLike) -> None:
        """Start from a global plan, (N >= 2, 2) waypoints in W: first the robot, last the goal.

        Without a reset the first update starts from the straight line robot -> goal.
        """
        path = np.array(path_w, dtype=float)
        if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2 or not np.isfinite(path).all():
            raise ValueError(f"path_w: expected (N >= 2, 2) finite waypoints, got {path.shape}")
        self._bubbles = path
        self._clearance = np.zeros(len(path))

    def update(self, robot_xy_m: ArrayLike, goal_xy_m: ArrayLike,
               clearance: ClearanceField) -> BandCommand:
        """Pin the ends, deform the band, keep it connected and turn it into a command."""
        cfg = self.config
        robot, goal = _point(robot_xy_m, "robot_xy_m"), _point(goal_xy_m, "goal_xy_m")
        if len(self._bubbles) < 2:
            self._bubbles = np.array([robot, goal])
        forces = (cfg.contraction_gain, cfg.repulsion_gain, cfg.influence_distance_m,
                  cfg.gradient_step_m, cfg.min_bubble_m, cfg.max_bubble_m, cfg.step_fraction,
                  cfg.overlap)
        bubbles = pin_ends(self._bubbles, robot, goal)
        probes = _probe_points(bubbles, cfg.gradient_step_m)
        for _ in range(cfg.iterations):
            rho = _field_values(clearance, probes).reshape(5, -1)     # NaN: in the kernel
            probes = _moved_probes(bubbles, rho, True, *forces)
            if not len(probes):        # a gap to fill first: fill it, probe again, then move
                bubbles, _ = self._insert(bubbles, _nan_as_blocked(rho[0]), clearance)
                probes = _moved_probes(bubbles, self._probe(bubbles, clearance), False, *forces)
            bubbles = probes[:len(bubbles)]
        rho_b = _field(clearance, bubbles)
        arrived = math.dist(goal, robot) <= cfg.goal_tolerance_m
        speeds = (cfg.overlap, cfg.min_bubble_m, cfg.max_bubble_m, cfg.max_speed_m_s,
                  cfg.max_accel_m_s2, cfg.slowdown_clearance_m)
        settled = _settled(bubbles, rho_b, True, arrived, *speeds)
        if not len(settled[0]):        # a gap to fill first
            bubbles, rho_b = self._insert(bubbles, rho_b, clearance)
            settled = _settled(bubbles, rho_b, False, arrived, *speeds)
        keep, vx, vy, length_m, feasible = settled
        self._bubbles, self._clearance = bubbles[keep], rho_b[keep]
        return BandCommand((vx, vy), length_m, float(self._clearance.min()), feasible, arrived)

    def carry(self, displacement_m: ArrayLike) -> None:
        """Move the bubbles by (N, 2) displacements before the next update: the part of the
        band on a moving floor rides along with the obstacles there (the cars)."""
        displacement = np.asarray(displacement_m, float).reshape(self._bubbles.shape)
        self._bubbles = self._bubbles + displacement

    @property
    def bubbles_m(self) -> FloatArray:
        """(N, 2) bubble centres in W."""
        return self._bubbles.copy()

    @property
    def radii_m(self) -> FloatArray:
        """(N,) bubble radii in m, min(clearance, max_bubble_m); zeros before the first update."""
        return np.minimum(self._clearance, self.config.max_bubble_m)

    @property
    def length_m(self) -> float:
        segment = self._bubbles[1:] - self._bubbles[:-1]
        return float(np.hypot(segment[:, 0], segment[:, 1]).sum())

    def _probe(self, bubbles: FloatArray, clearance: ClearanceField) -> FloatArray:
        """(5, N) clearance at the bubbles and at their +x, -x, +y, -y neighbours: one call."""
        probes = _probe_points(bubbles, self.config.gradient_step_m)
        return _field(clearance, probes).reshape(5, -1)

    def _insert(self, bubbles: FloatArray, rho: FloatArray,
                clearance: ClearanceField) -> tuple[FloatArray, FloatArray]:
        """Midpoints into every gap that does not overlap, one clearance call per pass."""
        cfg = self.config
        for _ in range(MAX_INSERTION_PASSES):
            at = _gaps_to_split(bubbles, rho, cfg.overlap, cfg.max_bubble_m, cfg.min_bubble_m)
            if not len(at):
                break
            mid = 0.5 * (bubbles[at] + bubbles[at + 1])
            bubbles = np.insert(bubbles, at + 1, mid, axis=0)
            rho = np.insert(rho, at + 1, _field(clearance, mid))
        return bubbles, rho


def _point(xy: ArrayLike, name: str) -> FloatArray:
    p = np.asarray(xy, dtype=float).reshape(-1)
    if p.shape != (2,) or not (math.isfinite(p[0]) and math.isfinite(p[1])):
        raise ValueError(f"{name}: expected a finite point (x, y) in m, got {xy!r}")
    return p


def _field(clearance: ClearanceField, points: FloatArray) -> FloatArray:
    """The field at points (N, 2); +inf (no obstacle in range) stays, NaN counts as blocked."""
    return _nan_as_blocked(_field_values(clearance, points))


def _field_values(clearance: ClearanceField, points: FloatArray) -> FloatArray:
    """The field's values at points (N, 2), as it gives them (NaN included)."""
    rho = np.asarray(clearance(points), dtype=float).reshape(-1)
    if rho.shape != (len(points),):
        raise ValueError(f"clearance field: expected {len(points)} values, got {rho.shape}")
    return rho


# ---------------------------------------------------------------------- kernels

@njit(cache=True)
def pin_ends(bubbles: FloatArray, robot: FloatArray, goal: FloatArray) -> FloatArray:
    """The band from the robot to the goal: bubbles behind the robot's projection are dropped."""
    s = closest_segment(bubbles, robot)
    band = np.empty((len(bubbles) - s, 2))
    band[0], band[1:-1], band[-1] = robot, bubbles[s + 1:-1], goal
    return band


@njit(cache=True)
def closest_segment(polyline: FloatArray, point: FloatArray) -> int:
    """Index s of the segment polyline[s] -> polyline[s + 1] nearest to point (the first of
    equally near ones)."""
    best, nearest = 0, np.inf
    for k in range(len(polyline) - 1):
        ax, ay = polyline[k, 0], polyline[k, 1]
        ex, ey = polyline[k + 1, 0] - ax, polyline[k + 1, 1] - ay
        along = ((point[0] - ax) * ex + (point[1] - ay) * ey) / max(ex * ex + ey * ey, _TINY_M)
        t = min(max(along, 0.0), 1.0)
        dx, dy = ax + t * ex - point[0], ay + t * ey - point[1]
        if dx * dx + dy * dy < nearest:
            best, nearest = k, dx * dx + dy * dy
    return best


@njit(cache=True)
def _probe_points(bubbles: FloatArray, h: float) -> FloatArray:
    """(5 N, 2): the bubbles (as they are), then b + h e_x, b - h e_x, b + h e_y, b - h e_y."""
    n = len(bubbles)
    probes = np.empty((5 * n, 2))
    probes[:n] = bubbles
    for k, (dx, dy) in enumerate(((h, 0.0), (-h, 0.0), (0.0, h), (0.0, -h)), 1):
        for i in range(n):
            probes[k * n + i, 0] = bubbles[i, 0] + dx
            probes[k * n + i, 1] = bubbles[i, 1] + dy
    return probes


@njit(cache=True)
def _nan_as_blocked(rho: np.ndarray) -> np.ndarray:
    """A copy of rho (any shape) with NaN replaced by 0."""
    out = rho.copy()
    flat = out.reshape(-1)
    for i in range(len(flat)):
        if math.isnan(flat[i]):
            flat[i] = 0.0
    return out


@njit(cache=True)
def _moved_probes(bubbles: FloatArray, rho: FloatArray, split_first: bool, k_c: float,
                  k_r: float, rho_0: float, h: float, r_min: float, r_max: float, s: float,
                  o: float) -> FloatArray:
    """One force iteration (:func:`_move`) and the probes of the moved band
    (:func:`_probe_points`: its first N rows are the moved bubbles); none if ``split_first``
    and a gap must be split first (:func:`_gaps_to_split`). NaN in rho counts as blocked."""
    rho = _nan_as_blocked(rho)
    if split_first and len(_gaps_to_split(bubbles, rho[0], o, r_max, r_min)):
        return np.empty((0, 2))
    return _probe_points(_move(bubbles, rho, k_c, k_r, rho_0, h, r_min, r_max, s), h)


@njit(cache=True)
def _settled(bubbles: FloatArray, rho: FloatArray, split_first: bool, halt: bool, o: float,
             r_min: float, r_max: float, v_max: float, a_max: float,
             rho_slow: float) -> tuple[np.ndarray, float, float, float, bool]:
    """The band's end of an update: (the bubbles :func:`_kept`, and the command of
    :func:`_velocity` on them); no bubbles if ``split_first`` and a gap must be split first."""
    if split_first and len(_gaps_to_split(bubbles, rho, o, r_max, r_min)):
        return np.empty(0, dtype=np.int64), 0.0, 0.0, 0.0, False
    keep = _kept(bubbles, rho, o, r_max)
    vx, vy, length_m, feasible = _velocity(bubbles[keep], rho[keep], halt, o, r_min, r_max,
                                           v_max, a_max, rho_slow)
    return keep, vx, vy, length_m, feasible


@njit(cache=True)
def _overlap_reach(bubbles: FloatArray, rho: FloatArray, a: int, b: int, o: float,
                   r_max: float) -> tuple[float, float]:
    """(|b_a - b_b|, o (r_a + r_b)) with each radius capped at r_max: they overlap when the
    first is at most the second."""
    gap = math.hypot(bubbles[b, 0] - bubbles[a, 0], bubbles[b, 1] - bubbles[a, 1])
    return gap, o * (min(rho[a], r_max) + min(rho[b], r_max))


@njit(cache=True)
def _pairs(bubbles: FloatArray, rho: FloatArray, o: float,
           r_max: float) -> tuple[FloatArray, np.ndarray]:
    """The neighbours' gaps |b_i - b_{i+1}| (N - 1,) and whether they overlap,
    gap <= o (r_i + r_{i+1})."""
    gap = np.empty(len(bubbles) - 1)
    overlaps = np.empty(len(bubbles) - 1, dtype=np.bool_)
    for i in range(len(bubbles) - 1):
        gap[i], reach = _overlap_reach(bubbles, rho, i, i + 1, o, r_max)
        overlaps[i] = gap[i] <= reach
    return gap, overlaps


@njit(cache=True)
def _gaps_to_split(bubbles: FloatArray, rho: FloatArray, o: float, r_max: float,
                   r_min: float) -> np.ndarray:
    """The pairs i, i + 1 to bisect: those that do not overlap and are more than r_min apart."""
    gap, overlaps = _pairs(bubbles, rho, o, r_max)
    return np.flatnonzero(~overlaps & (gap > r_min))


@njit(cache=True)
def _move(bubbles: FloatArray, rho: FloatArray, k_c: float, k_r: float, rho_0: float,
          h: float, r_min: float, r_max: float, s: float) -> FloatArray:
    """One force iteration: every interior bubble moves by f_c + f_r less its tangential part,
    the ends stay. rho (5, N): the field at the bubbles and at b + h e_x, b - h e_x, b + h e_y,
    b - h e_y. A gradient term that is not finite (inf - inf, no obstacle in range) is 0."""
    moved = bubbles.copy()
    for i in range(1, len(bubbles) - 1):
        prev_x, prev_y = bubbles[i, 0] - bubbles[i - 1, 0], bubbles[i, 1] - bubbles[i - 1, 1]
        next_x, next_y = bubbles[i + 1, 0] - bubbles[i, 0], bubbles[i + 1, 1] - bubbles[i, 1]
        prev_n = max(math.hypot(prev_x, prev_y), _TINY_M)
        next_n = max(math.hypot(next_x, next_y), _TINY_M)
        grad_x, grad_y = rho[1, i] - rho[2, i], rho[3, i] - rho[4, i]     # 2h grad rho
        grad_x = grad_x if math.isfinite(grad_x) else 0.0
        grad_y = grad_y if math.isfinite(grad_y) else 0.0
        push = k_r / (2.0 * h) * max(rho_0 - rho[0, i], 0.0)
        fx = k_c * (next_x / next_n - prev_x / prev_n) + push * grad_x
        fy = k_c * (next_y / next_n - prev_y / prev_n) + push * grad_y
        tx, ty = next_x + prev_x, next_y + prev_y                          # b_{i+1} - b_{i-1}
        t_n = max(math.hypot(tx, ty), _TINY_M)
        tx, ty = tx / t_n, ty / t_n
        along = fx * tx + fy * ty
        fx, fy = fx - along * tx, fy - along * ty
        size = min(max(rho[0, i], r_min), r_max)
        scale = s * size / max(1.0, math.hypot(fx, fy))
        moved[i, 0] += scale * fx
        moved[i, 1] += scale * fy
    return moved


@njit(cache=True)
def _kept(bubbles: FloatArray, rho: FloatArray, o: float, r_max: float) -> np.ndarray:
    """The bubbles left after dropping each one whose kept predecessor p already overlaps its
    successor n, |b_p - b_n| <= o (r_p + r_n)."""
    keep = np.zeros(len(bubbles), dtype=np.int64)
    kept = 1
    for i in range(1, len(bubbles) - 1):
        p, n = keep[kept - 1], i + 1
        gap, reach = _overlap_reach(bubbles, rho, p, n, o, r_max)
        if gap > reach:
            keep[kept] = i
            kept += 1
    keep[kept] = len(bubbles) - 1
    return keep[:kept + 1]


@njit(cache=True)
def _velocity(bubbles: FloatArray, rho: FloatArray, halt: bool, o: float, r_min: float,
              r_max: float, v_max: float, a_max: float,
              rho_slow: float) -> tuple[float, float, float, bool]:
    """(v_x, v_y, band length d, feasible): towards the point at arc length r_0 along the band,
    at the speed of the module docstring; 0 when halted or infeasible."""
    gap, overlaps = _pairs(bubbles, rho, o, r_max)
    arc = np.zeros(len(bubbles))
    arc[1:] = np.cumsum(gap)
    feasible = overlaps.all() and rho.min() >= r_min
    aim = point_at_arc(bubbles, arc, min(max(rho[0], 0.0), r_max)) - bubbles[0]
    norm = math.hypot(aim[0], aim[1])
    if halt or not feasible or norm <= _TINY_M:
        return 0.0, 0.0, arc[-1], feasible
    braking_m = v_max**2 / (2.0 * a_max)
    rho_ahead = rho[arc <= braking_m].min()
    ramp = (rho_ahead - r_min) / (rho_slow - r_min)
    speed = min(v_max, math.sqrt(2.0 * a_max * arc[-1]), v_max * min(max(ramp, 0.0), 1.0))
    if speed <= 0.0:
        return 0.0, 0.0, arc[-1], feasible
    return speed / norm * aim[0], speed / norm * aim[1], arc[-1], feasible


@njit(cache=True)
def point_at_arc(bubbles: FloatArray, arc_m: FloatArray, s_m: float) -> FloatArray:
    """The point at arc length s_m along the band (arc_m: cumulative lengths, arc_m[0] = 0)."""
    k = min(max(np.searchsorted(arc_m, s_m, side="right") - 1, 0), len(bubbles) - 2)
    seg = arc_m[k + 1] - arc_m[k]
    t = 0.0 if seg <= _TINY_M else min(max((s_m - arc_m[k]) / seg, 0.0), 1.0)
    return bubbles[k] + t * (bubbles[k + 1] - bubbles[k])
