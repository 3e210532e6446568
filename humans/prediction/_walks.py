"""Shared parts of the predictors: windows over a history (all four), and for the
structure-aware ones (``goal``, ``sequence``, ``mps``) the task's goals, phases and walks.

**Goals.** The predictors assume one workstation: every training episode has the same goals
(within ``goal_radius_m``); fitting takes their mean positions.

**Where she is in her task** (:func:`locate`). With step speeds
``v_i = |p_{i+1} - p_i| / (t_{i+1} - t_i)``, step i *stands at goal g* when ``v_i < v_stand``
and both of its samples are within ``r_goal`` of g. She is *dwelling* at g now when the last
sample is within ``r_goal`` of g and her speed over the last ``speed_window_s`` (displacement
over time) is below ``v_stand``; the dwell began at the start of the first standing step of
the trailing run of samples near g. Otherwise she is *walking*: she left the goal of the last
standing step at the end of that step (its last sample is the walk's first); when no step of
the history stands at a goal, she left the goal g nearest the first sample p_0, at
``t_0 - |p_0 - g| / v_typ``, and had already walked ``|p_0 - g|``.

**Templates** (:class:`Templates`). Every training walk from its departure to its arrival,
resampled at U points of normalised time ``u = (t - t_depart) / T`` (T its duration), with its
path length s(u) and, for matching by progress, its position and u at the path lengths
0, ds, 2 ds, ... (held at its end beyond its length). A pair of goals no training walk joins
gets a straight stand-in at the typical speed v_typ (mean of path length / duration).

**Following a path to a goal** (:func:`follow`). A path P(u), entered at u_0 with T_rem s to
go, seen from her position q: t s later

    a = clip(t / T_rem, 0, 1),   u = u_0 + (1 - u_0) a,
    mu(t) = P(u) + (1 - a) (q - P(u_0)) + a (g - P(1)),

so the prediction starts at her, moves along the path at its pace and ends, standing, on the
goal g (t < 0: still at q).

**Mixtures** (:func:`mixture`). Components with weights w_i, means mu_i, covariances C_i:
``mu = sum w_i mu_i``, ``C = sum w_i (C_i + (mu_i - mu)(mu_i - mu)^T)`` at every time.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from humans.episodes import Episode
from humans.errors import DataError, HumansError
from humans.prediction.base import MAX_HORIZON_S, Prediction, prediction_times
from humans.trajectory import FloatArray, Trajectory
from navstack.config import StrictConfig, param

T = TypeVar("T")
IntArray = NDArray[np.int64]
ComplexArray = NDArray[np.complex128]
DEFAULT_SPEED_M_S = 1.4
# a followed walk gives her at least |g - q| / (CATCH_UP v_typ) to reach its goal g, so a walk
# whose time is up (she is slower than it) does not jump onto the goal
CATCH_UP = 1.5
# locate looks at the last minute first, and further back only when the answer needs it
LOOKBACK_S = 60.0


@dataclass(frozen=True)
class PhaseConfig(StrictConfig):
    """How a history is cut into dwelling at a goal and walking from one."""

    goal_radius_m: float = param(0.5, gt=0.0, le=10.0, unit="m",
                                 doc="within this distance of a goal she is at it")
    stand_speed_m_s: float = param(0.3, gt=0.0, le=5.0, unit="m/s",
                                   doc="slower than this she stands")
    speed_window_s: float = param(0.3, gt=0.0, le=10.0, unit="s",
                                  doc="her current speed is her displacement over this window")


@dataclass(frozen=True)
class Phase:
    """Where she is in her task at the history's last sample (see the module docstring)."""

    dwelling: bool
    goal: int               # the goal she dwells at, or the one she left
    since_s: float          # when the dwell began, or when she left (history clock)
    now_s: float
    here_m: FloatArray      # her position (while dwelling: mean over the speed window)
    walk_from: int          # index in the history of the walk's first sample (walking) or
    #                         of the dwell's run near the goal (dwelling)
    progress0_m: float      # path walked before that sample (0 unless she left before it)

    @property
    def elapsed_s(self) -> float:
        return self.now_s - self.since_s


def window_start(t_s: FloatArray, window_s: float) -> int:
    """Index of the first sample within ``window_s`` of the last one, keeping at least two."""
    return min(int(np.searchsorted(t_s, t_s[-1] - window_s - 1e-9)), len(t_s) - 2)


def window_sums(x: FloatArray, start: IntArray, stop: IntArray) -> FloatArray:
    """Sums of x (N, ...) over the rows start:stop of each window, by prefix sums."""
    prefix = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    return prefix[stop] - prefix[start]


def fitted(value: T | None, name: str) -> T:
    """What ``fit`` learned, or a HumansError saying the predictor is not fitted yet."""
    if value is None:
        raise HumansError(f"{name} predictor: not fitted; call fit(train, validation) first")
    return value


class PhasePredictor(ABC):
    """What ``goal`` and ``sequence`` share: the goals they fitted, locating her phase
    (dwelling at a goal, or walking since one) and predicting for it. A subclass sets
    ``name``, ``config`` (with ``config.phase``), ``_goals`` and ``_speed`` in ``fit`` and
    implements ``predict_in_phase``."""

    name: str
    config: Any               # the subclass's config dataclass, with a ``phase`` table
    _goals: FloatArray | None
    _speed: float

    @property
    def goals_m(self) -> FloatArray:
        return fitted(self._goals, self.name)

    def phase(self, history: Trajectory) -> Phase:
        return locate(history, self.goals_m, self.config.phase, self._speed)

    def predict(self, history: Trajectory, horizon_s: float = MAX_HORIZON_S,
                step_s: float = 0.1) -> Prediction:
        t_k = prediction_times(horizon_s, step_s)
        return self.predict_in_phase(history, self.phase(history), t_k)

    @abstractmethod
    def predict_in_phase(self, history: Trajectory, phase: Phase, t_k: FloatArray
                         ) -> Prediction:
        """:meth:`predict` at times t_k with her phase already located."""


def task_goals(episodes: Sequence[Episode], tolerance_m: float) -> FloatArray:
    """The goals (G, 2) shared by every episode (mean positions)."""
    if not episodes:
        raise DataError("fit: expected at least one training episode, got none")
    points = [e.goal_points_m for e in episodes]
    if len({len(p) for p in points}) != 1 or len(points[0]) < 2:
        raise DataError("fit: expected the same goals (at least 2) in every episode, got "
                        f"{sorted({len(p) for p in points})} goals")
    stack = np.stack(points)
    spread = float(np.max(np.linalg.norm(stack - stack[0], axis=2)))
    if spread > tolerance_m:
        raise DataError(f"fit: the episodes' goals differ by up to {spread:.2f} m (> "
                        f"{tolerance_m:g} m): the predictors assume one workstation")
    return stack.mean(axis=0)


def locate(history: Trajectory, goals_m: FloatArray, config: PhaseConfig,
           typical_speed_m_s: float) -> Phase:
    """Dwelling at a goal, or walking since leaving one (see the module docstring)."""
    t, xy = history.t_s, history.xy_m
    # the answer rarely needs more than the last minute; look further back only if it does
    begin = min(int(np.searchsorted(t, t[-1] - LOOKBACK_S)), len(t) - 2)
    phase = _locate(t[begin:], xy[begin:], goals_m, config, typical_speed_m_s, begin)
    if begin and phase.walk_from == begin:
        phase = _locate(t, xy, goals_m, config, typical_speed_m_s, 0)
    return phase


def _locate(t: FloatArray, xy: FloatArray, goals_m: FloatArray, config: PhaseConfig,
            typical_speed_m_s: float, offset: int) -> Phase:
    """:func:`locate` on samples that start at index ``offset`` of the history (walk_from is
    ``offset`` when the answer may depend on earlier samples)."""
    dist = np.hypot(xy[:, None, 0] - goals_m[None, :, 0], xy[:, None, 1] - goals_m[None, :, 1])
    nearest = dist.argmin(axis=1)
    near = dist[np.arange(len(t)), nearest] < config.goal_radius_m
    step_speed = np.hypot(*np.diff(xy, axis=0).T) / np.diff(t)
    standing = ((step_speed < config.stand_speed_m_s) & near[:-1] & near[1:]
                & (nearest[:-1] == nearest[1:]))
    first = window_start(t, config.speed_window_s)
    speed = float(np.hypot(*(xy[-1] - xy[first])) / (t[-1] - t[first]))
    if near[-1] and speed < config.stand_speed_m_s:
        goal = int(nearest[-1])
        away = np.flatnonzero(~(near & (nearest == goal)))
        run = int(away[-1]) + 1 if len(away) else 0
        steps = np.flatnonzero(standing[run:])
        since = float(t[run + steps[0]]) if len(steps) else float(t[-1])
        return Phase(True, goal, since, float(t[-1]), xy[first:].mean(axis=0), offset + run,
                     0.0)
    steps = np.flatnonzero(standing)
    if len(steps):
        k = int(steps[-1]) + 1
        return Phase(False, int(nearest[k]), float(t[k]), float(t[-1]), xy[-1], offset + k, 0.0)
    goal = int(dist[0].argmin())
    walked = float(dist[0, goal])
    return Phase(False, goal, float(t[0]) - walked / typical_speed_m_s, float(t[-1]), xy[-1],
                 offset, walked)


def walked_progress(history: Trajectory, phase: Phase) -> tuple[FloatArray, FloatArray]:
    """The walk's samples (M, 2) since she left and their path lengths (M,) from the goal."""
    xy = history.xy_m[phase.walk_from:]
    steps = np.hypot(*np.diff(xy, axis=0).T)
    return xy, phase.progress0_m + np.concatenate([[0.0], np.cumsum(steps)])


@dataclass(frozen=True)
class Templates:
    """Training walks (N of them) on normalised time (see the module docstring); positions
    are complex numbers x + i y (m), which numpy vectorises better than (..., 2) arrays."""

    start: IntArray             # (N,)
    end: IntArray               # (N,)
    duration_s: FloatArray      # (N,)
    path_m: ComplexArray        # (N, U) at u = 0 .. 1
    progress_m: FloatArray      # (N, U) path length from the start
    recorded: NDArray[np.bool_]  # (N,) False for the straight stand-ins
    progress_step_m: float
    at_progress_m: ComplexArray  # (N, S) position at path length k ds
    u_at_progress: FloatArray   # (N, S)

    def __len__(self) -> int:
        return len(self.start)

    @property
    def typical_speed_m_s(self) -> float:
        rec = self.recorded
        if not rec.any():
            return DEFAULT_SPEED_M_S
        return float(np.mean(self.progress_m[rec, -1] / self.duration_s[rec]))

    def pace_spread(self, default: float = 0.1) -> float:
        """RMS relative deviation of a walk's duration from its pair's mean duration."""
        deviations = []
        for pair in set(zip(self.start[self.recorded], self.end[self.recorded], strict=True)):
            durations = self.duration_s[self.recorded & (self.start == pair[0])
                                        & (self.end == pair[1])]
            if len(durations) >= 2:
                deviations.extend(durations / durations.mean() - 1.0)
        return float(np.sqrt(np.mean(np.square(deviations)))) if deviations else default

    def of_pair(self, start: int, end: int) -> IntArray:
        return np.flatnonzero((self.start == start) & (self.end == end))


def as_complex(xy_m: FloatArray) -> ComplexArray:
    """(..., 2) positions as x + i y."""
    xy = np.asarray(xy_m, float)
    return xy[..., 0] + 1j * xy[..., 1]


def as_xy(z_m: ComplexArray) -> FloatArray:
    return np.stack([z_m.real, z_m.imag], axis=-1)


def walk_templates(episodes: Sequence[Episode], goals_m: FloatArray, samples: int,
                   progress_step_m: float) -> Templates:
    """Every walk of the episodes, plus straight stand-ins for the pairs none joins."""
    u = np.linspace(0.0, 1.0, samples)
    start, end, duration, paths = [], [], [], []
    for episode in episodes:
        for walk in episode.walks:
            start.append(walk.start_goal)
            end.append(walk.end_goal)
            duration.append(walk.duration_s)
            paths.append(as_complex(episode.trajectory.position_at(
                walk.depart_s + u * walk.duration_s)))
    recorded = len(start)
    speed = (float(np.mean([np.abs(np.diff(p)).sum() / d
                            for p, d in zip(paths, duration, strict=True)]))
             if recorded else DEFAULT_SPEED_M_S)
    goals = as_complex(goals_m)
    joined = set(zip(start, end, strict=True))
    for a in range(len(goals)):
        for b in range(len(goals)):
            if a != b and (a, b) not in joined:
                start.append(a)
                end.append(b)
                duration.append(max(abs(goals[b] - goals[a]) / speed, 1e-3))
                paths.append(goals[a] + u * (goals[b] - goals[a]))
    path = np.array(paths, complex).reshape(-1, samples)
    progress = np.concatenate([np.zeros((len(path), 1)),
                               np.cumsum(np.abs(np.diff(path, axis=1)), axis=1)], axis=1)
    at_progress, u_at = _by_progress(path, progress, u, progress_step_m)
    return Templates(np.array(start, dtype=np.int64), np.array(end, dtype=np.int64),
                     np.array(duration, float), path, progress,
                     np.arange(len(path)) < recorded, progress_step_m, at_progress, u_at)


def _by_progress(path: ComplexArray, progress: FloatArray, u: FloatArray, step_m: float
                 ) -> tuple[ComplexArray, FloatArray]:
    count = int(np.ceil(progress[:, -1].max() / step_m)) + 2
    grid = np.arange(count) * step_m
    # a zero-length step would repeat a path length; a tiny ramp keeps interp's abscissa rising
    ramp = 1e-9 * np.arange(len(u))
    u_at = np.array([np.interp(grid, s + ramp, u) for s in progress])
    return interpolate(path, u_at), u_at


def _cells(table: NDArray, x: FloatArray) -> tuple[IntArray, FloatArray]:
    """Flat indices of the left entries of rows of ``table`` (N, U) at fractional column
    positions x (N, T) (clipped to the table), and the fractions."""
    x = np.clip(x, 0.0, table.shape[1] - 1.0)
    i = np.minimum(x.astype(np.int64), table.shape[1] - 2)
    return i + (np.arange(len(table)) * table.shape[1])[:, None], x - i


def interpolate(table: NDArray, u: FloatArray) -> NDArray:
    """Rows of ``table`` (N, U), sampled at u = 0 .. 1, at u (N, T) (clipped to [0, 1])."""
    j, f = _cells(table, u * (table.shape[1] - 1))
    lo, hi = np.take(table, j), np.take(table, j + 1)
    return lo + (hi - lo) * f


def _slope(table: ComplexArray, u: FloatArray) -> ComplexArray:
    """d table / du (N, T) of the piecewise-linear rows at u (N, T)."""
    j, _f = _cells(table, u * (table.shape[1] - 1))
    return (np.take(table, j + 1) - np.take(table, j)) * (table.shape[1] - 1)


@dataclass(frozen=True)
class Followed:
    """Component means (N, T), velocities (N, T) (complex, m and m/s) and normalised times
    u (N, T)."""

    mean_m: ComplexArray
    velocity_m_s: ComplexArray
    u: FloatArray


def follow(path_m: ComplexArray, u0: FloatArray, remaining_s: FloatArray, t_s: FloatArray,
           here_m: complex, goal_m: ComplexArray) -> Followed:
    """Paths (N, U) entered at u0 (N,) with remaining_s (N,) to go, at times t_s (N, T) or
    (T,), starting from ``here_m`` and ending on goal_m (N,)."""
    rem = remaining_s[:, None]
    t = np.broadcast_to(t_s, (len(path_m), np.shape(t_s)[-1]))
    a = np.clip(t / rem, 0.0, 1.0)
    u = u0[:, None] + (1.0 - u0[:, None]) * a
    shift = (here_m - interpolate(path_m, u0[:, None])[:, 0])[:, None]
    land = (goal_m - path_m[:, -1])[:, None]
    mean = interpolate(path_m, u) + shift + a * (land - shift)
    moving = (t > 0.0) & (t < rem)
    velocity = (_slope(path_m, u) * ((1.0 - u0[:, None]) / rem) + (land - shift) / rem) * moving
    return Followed(mean, velocity, u)


@dataclass(frozen=True)
class Covariance:
    """2 x 2 covariances by their entries xx, xy, yy (m^2), each (N, T)."""

    xx: FloatArray
    xy: FloatArray
    yy: FloatArray

    @classmethod
    def of(cls, cov_m2: FloatArray) -> Covariance:
        """From matrices (..., 2, 2)."""
        return cls(cov_m2[..., 0, 0], 0.5 * (cov_m2[..., 0, 1] + cov_m2[..., 1, 0]),
                   cov_m2[..., 1, 1])

    @classmethod
    def isotropic(cls, var_m2: FloatArray) -> Covariance:
        return cls(var_m2, np.zeros_like(var_m2), var_m2)

    def matrices(self) -> FloatArray:
        return np.stack([np.stack([self.xx, self.xy], -1), np.stack([self.xy, self.yy], -1)],
                        -2)


def concat(covs: Sequence[Covariance]) -> Covariance:
    return Covariance(*(np.concatenate([getattr(c, k) for c in covs]) for k in ("xx", "xy", "yy")))


def component_cov(followed: Followed, t_s: FloatArray, pace_spread: float, stand_var_m2: float,
                  extra_var_m2: FloatArray | float = 0.0) -> Covariance:
    """Standing variance and ``extra_var_m2`` isotropic, plus the pace uncertainty along the
    motion, (rho t)^2 v v^T (rho: relative spread of the pace)."""
    v = followed.velocity_m_s
    k = (pace_spread * np.clip(t_s, 0.0, None)) ** 2
    iso = stand_var_m2 + np.broadcast_to(extra_var_m2, v.shape)
    return Covariance(iso + k * v.real**2, k * v.real * v.imag, iso + k * v.imag**2)


def mixture(weights: FloatArray, means_m: ComplexArray, covs: Covariance
            ) -> tuple[FloatArray, FloatArray]:
    """Mean (T, 2) and covariance (T, 2, 2) of components (N, T) with weights (N,) or (N, T)."""
    w = weights if np.ndim(weights) == 2 else np.asarray(weights)[:, None]
    w = np.broadcast_to(w, means_m.shape) / np.sum(np.broadcast_to(w, means_m.shape), axis=0)
    mean = np.sum(w * means_m, axis=0)
    d = means_m - mean
    xx = np.sum(w * (covs.xx + d.real**2), axis=0)
    xy = np.sum(w * (covs.xy + d.real * d.imag), axis=0)
    yy = np.sum(w * (covs.yy + d.imag**2), axis=0)
    return as_xy(mean), Covariance(xx, xy, yy).matrices()


def standing_variance(episodes: Sequence[Episode], floor_m: float) -> float:
    """Per-axis variance (m^2) of her position while dwelling, about each dwell's mean."""
    deviations = []
    for episode in episodes:
        t, xy = episode.trajectory.t_s, episode.trajectory.xy_m
        bounds = [t[0], *[x for w in episode.walks for x in (w.depart_s, w.arrive_s)], t[-1]]
        for lo, hi in zip(bounds[::2], bounds[1::2], strict=True):
            inside = xy[(t >= lo) & (t <= hi)]
            if len(inside) >= 2:
                deviations.append(inside - inside.mean(axis=0))
    if not deviations:
        return floor_m**2
    return max(float(np.mean(np.square(np.concatenate(deviations)))), floor_m**2)


def transition_probabilities(episodes: Sequence[Episode], n_goals: int) -> FloatArray:
    """P(next | current) (G, G) from the goal sequences, add-one smoothed:
    ``(n_cg + 1) / (n_c + G)`` with n_cg the transitions c -> g and n_c those from c."""
    counts = np.zeros((n_goals, n_goals))
    for episode in episodes:
        sequence = episode.goal_sequence
        for a, b in pairwise(sequence):
            counts[a, b] += 1.0
    return (counts + 1.0) / (counts.sum(axis=1, keepdims=True) + n_goals)


def dwell_durations(episodes: Sequence[Episode]) -> list[tuple[int, float]]:
    """(goal, duration s) of every complete dwell: from an arrival to the next departure."""
    return [(a.end_goal, b.depart_s - a.arrive_s) for e in episodes
            for a, b in pairwise(e.walks)]
