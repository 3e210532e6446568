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
points together), one for the final radii and one per insertion pass, if any.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray

ClearanceField = Callable[[FloatArray], FloatArray]
"""points (N, 2) in W (m) -> clearance (N,) in m of the robot centre; <= 0 in collision."""

MAX_INSERTION_PASSES = 12   # each pass halves every gap that is too long: 2^12 splits at most
_PROBE_OFFSETS = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
_TINY_M = 1e-12


@dataclass(frozen=True)
class ElasticBandConfig(StrictConfig):
    contraction_gain: float = param(1.0, gt=0.0, doc="k_c: weight of the internal tension force")
    repulsion_gain: float = param(1.0, ge=0.0, unit="1/m",
                                  doc="k_r: weight of the obstacle repulsion")
    influence_distance_m: float = param(0.6, gt=0.0, unit="m",
                                        doc="rho_0: obstacles farther than this exert no force")
    min_bubble_m: float = param(0.02, gt=0.0, unit="m",
                                doc="r_min: a smaller bubble means the band is blocked")
    max_bubble_m: float = param(0.6, gt=0.0, unit="m",
                                doc="r_max: bubbles are capped at this radius")
    overlap: float = param(0.7, gt=0.0, lt=1.0,
                           doc="o: neighbours keep |b_i - b_i+1| <= o (r_i + r_i+1)")
    iterations: int = param(8, ge=1, le=1000, doc="force iterations per update")
    step_fraction: float = param(0.3, gt=0.0, lt=1.0,
                                 doc="s: a bubble moves at most s times its radius per iteration")
    max_speed_m_s: float = param(0.5, gt=0.0, unit="m/s", doc="v_max")
    max_accel_m_s2: float = param(0.5, gt=0.0, unit="m/s^2",
                                  doc="a_max of the braking profile to the goal")
    goal_tolerance_m: float = param(0.02, gt=0.0, unit="m", doc="arrived within this distance")
    slowdown_clearance_m: float = param(0.3, gt=0.0, unit="m",
                                        doc="rho_slow: below it the speed scales down linearly")
    gradient_step_m: float = param(0.02, gt=0.0, unit="m",
                                   doc="h: central-difference step of the clearance gradient")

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


def _norms(vectors: FloatArray) -> FloatArray:
    return np.hypot(vectors[:, 0], vectors[:, 1])


def _unit(vectors: FloatArray) -> FloatArray:
    """Rows scaled to length 1; zero rows stay zero."""
    return vectors / np.maximum(_norms(vectors), _TINY_M)[:, None]


def _point(xy: ArrayLike, name: str) -> FloatArray:
    p = np.asarray(xy, dtype=float).reshape(-1)
    if p.shape != (2,) or not np.isfinite(p).all():
        raise ValueError(f"{name}: expected a finite point (x, y) in m, got {xy!r}")
    return p


def _field(clearance: ClearanceField, points: FloatArray) -> FloatArray:
    """The field at points (N, 2); +inf (no obstacle in range) stays, NaN counts as blocked."""
    rho = np.asarray(clearance(points), dtype=float).reshape(-1)
    if rho.shape != (len(points),):
        raise ValueError(f"clearance field: expected {len(points)} values, got {rho.shape}")
    return np.where(np.isnan(rho), 0.0, rho)


def closest_segment(polyline: FloatArray, point: FloatArray) -> int:
    """Index s of the segment polyline[s] -> polyline[s + 1] nearest to point."""
    a, ab = polyline[:-1], polyline[1:] - polyline[:-1]
    length2 = np.einsum("ij,ij->i", ab, ab)
    along = np.einsum("ij,ij->i", point - a, ab) / np.maximum(length2, _TINY_M)
    t = np.minimum(np.maximum(along, 0.0), 1.0)          # np.clip's floats, at less cost
    return int(np.argmin(np.sum((a + t[:, None] * ab - point) ** 2, axis=1)))


def pin_ends(bubbles: FloatArray, robot: FloatArray, goal: FloatArray) -> FloatArray:
    """The band from the robot to the goal: bubbles behind the robot's projection are dropped."""
    s = closest_segment(bubbles, robot)
    return np.vstack([robot, bubbles[s + 1:-1], goal])


def point_at_arc(bubbles: FloatArray, arc_m: FloatArray, s_m: float) -> FloatArray:
    """The point at arc length s_m along the band (arc_m: cumulative lengths, arc_m[0] = 0)."""
    k = min(max(int(np.searchsorted(arc_m, s_m, side="right")) - 1, 0), len(bubbles) - 2)
    seg = arc_m[k + 1] - arc_m[k]
    t = 0.0 if seg <= _TINY_M else min(max((s_m - arc_m[k]) / seg, 0.0), 1.0)
    return bubbles[k] + t * (bubbles[k + 1] - bubbles[k])


class ElasticBand:
    """Elastic Band local planner: a global plan in, a velocity in W out, every control cycle."""

    def __init__(self, config: ElasticBandConfig) -> None:
        self.config = config
        self._bubbles = np.empty((0, 2))
        self._clearance = np.empty(0)
        self._probe_steps = config.gradient_step_m * _PROBE_OFFSETS[:, None, :]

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
        robot, goal = _point(robot_xy_m, "robot_xy_m"), _point(goal_xy_m, "goal_xy_m")
        if len(self._bubbles) < 2:
            self._bubbles = np.array([robot, goal])
        bubbles = pin_ends(self._bubbles, robot, goal)
        for _ in range(self.config.iterations):
            rho = self._probe(bubbles, clearance)
            segment = bubbles[1:] - bubbles[:-1]
            gap = _norms(segment)
            if not (gap <= self._reach(rho[0, :-1], rho[0, 1:])).all():
                bubbles, _ = self._insert(bubbles, rho[0], clearance)
                rho = self._probe(bubbles, clearance)
                segment = bubbles[1:] - bubbles[:-1]
                gap = _norms(segment)
            bubbles = self._move(bubbles, rho, segment, gap)
        bubbles, rho_b = self._insert(bubbles, _field(clearance, bubbles), clearance)
        self._bubbles, self._clearance = self._remove(bubbles, rho_b)
        return self._command(robot, goal)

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
        return float(_norms(self._bubbles[1:] - self._bubbles[:-1]).sum())

    def _probe(self, bubbles: FloatArray, clearance: ClearanceField) -> FloatArray:
        """(5, N) clearance at the bubbles and at their +x, -x, +y, -y neighbours: one call."""
        probes = bubbles + self._probe_steps
        return _field(clearance, probes.reshape(-1, 2)).reshape(len(_PROBE_OFFSETS), -1)

    def _move(self, bubbles: FloatArray, rho: FloatArray, segment: FloatArray,
              gap: FloatArray) -> FloatArray:
        """One force iteration: every interior bubble moves, the ends stay. ``segment`` and
        ``gap``: the neighbour differences b_{i+1} - b_i and their lengths."""
        if len(bubbles) < 3:
            return bubbles
        cfg = self.config
        rho = rho[:, 1:-1]
        with np.errstate(invalid="ignore"):          # inf - inf where no obstacle is in range
            difference = rho[1::2] - rho[2::2]        # rows: rho(+x) - rho(-x), rho(+y) - rho(-y)
        difference[~np.isfinite(difference)] = 0.0
        grad = difference.T
        push = (cfg.repulsion_gain / (2.0 * cfg.gradient_step_m)
                * np.maximum(cfg.influence_distance_m - rho[0], 0.0))
        along = segment / np.maximum(gap, _TINY_M)[:, None]
        force = cfg.contraction_gain * (along[1:] - along[:-1]) + push[:, None] * grad
        tangent = _unit(segment[1:] + segment[:-1])
        force -= np.einsum("ij,ij->i", force, tangent)[:, None] * tangent
        size = np.minimum(np.maximum(rho[0], cfg.min_bubble_m), cfg.max_bubble_m)
        scale = cfg.step_fraction * size / np.maximum(1.0, _norms(force))
        moved = bubbles.copy()
        moved[1:-1] += scale[:, None] * force
        return moved

    def _reach(self, rho_a: FloatArray, rho_b: FloatArray) -> FloatArray:
        """o (r_a + r_b): how far apart two bubbles may be and still overlap."""
        r_max = self.config.max_bubble_m
        return self.config.overlap * (np.minimum(rho_a, r_max) + np.minimum(rho_b, r_max))

    def _overlapping(self, a: FloatArray, b: FloatArray, rho_a: FloatArray,
                     rho_b: FloatArray) -> FloatArray:
        return _norms(b - a) <= self._reach(rho_a, rho_b)

    def _insert(self, bubbles: FloatArray, rho: FloatArray,
                clearance: ClearanceField) -> tuple[FloatArray, FloatArray]:
        """Midpoints into every gap that does not overlap, one clearance call per pass."""
        for _ in range(MAX_INSERTION_PASSES):
            gap = _norms(bubbles[1:] - bubbles[:-1])
            split = ~(gap <= self._reach(rho[:-1], rho[1:]))
            split &= gap > self.config.min_bubble_m
            if not split.any():
                break
            at = np.flatnonzero(split)
            mid = 0.5 * (bubbles[at] + bubbles[at + 1])
            bubbles = np.insert(bubbles, at + 1, mid, axis=0)
            rho = np.insert(rho, at + 1, _field(clearance, mid))
        return bubbles, rho

    def _remove(self, bubbles: FloatArray, rho: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Drop each bubble whose kept predecessor already overlaps its successor."""
        if len(bubbles) < 3 or not self._overlapping(bubbles[:-2], bubbles[2:],
                                                     rho[:-2], rho[2:]).any():
            return bubbles, rho
        o, r_max = self.config.overlap, self.config.max_bubble_m
        xy, r = bubbles.tolist(), np.minimum(rho, r_max).tolist()
        keep = [0]
        for i in range(1, len(xy) - 1):
            p, n = keep[-1], i + 1
            if math.dist(xy[p], xy[n]) > o * (r[p] + r[n]):
                keep.append(i)
        keep.append(len(xy) - 1)
        return bubbles[keep], rho[keep]

    def _command(self, robot: FloatArray, goal: FloatArray) -> BandCommand:
        cfg = self.config
        bubbles, rho = self._bubbles, self._clearance
        gap = _norms(bubbles[1:] - bubbles[:-1])
        arc = np.concatenate([[0.0], np.cumsum(gap)])
        feasible = bool((gap <= self._reach(rho[:-1], rho[1:])).all()
                        and rho.min() >= cfg.min_bubble_m)
        arrived = bool(math.dist(goal, robot) <= cfg.goal_tolerance_m)
        aim = point_at_arc(bubbles, arc, min(max(rho[0], 0.0), cfg.max_bubble_m)) - robot
        norm = math.hypot(aim[0], aim[1])
        speed = 0.0 if arrived or not feasible or norm <= _TINY_M else self._speed_m_s(arc, rho)
        vx, vy = (speed / norm) * aim if speed > 0.0 else (0.0, 0.0)
        return BandCommand((float(vx), float(vy)), float(arc[-1]), float(rho.min()), feasible,
                           arrived)

    def _speed_m_s(self, arc: FloatArray, rho: FloatArray) -> float:
        """min(v_max, braking to the goal, slow-down for the clearance within braking distance)."""
        cfg = self.config
        braking_m = cfg.max_speed_m_s**2 / (2.0 * cfg.max_accel_m_s2)
        ramp = ((float(rho[arc <= braking_m].min()) - cfg.min_bubble_m)
                / (cfg.slowdown_clearance_m - cfg.min_bubble_m))
        return min(cfg.max_speed_m_s, math.sqrt(2.0 * cfg.max_accel_m_s2 * float(arc[-1])),
                   cfg.max_speed_m_s * min(max(ramp, 0.0), 1.0))
