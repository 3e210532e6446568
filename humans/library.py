"""The motion library: recorded walks retargeted onto the workstation's goals, and task episodes.

As in the simulation study of Unhelkar et al. (IEEE RAM 2018), a simulated person does a
task made of walks between four goal locations; each walk is a recorded trajectory of a real
person, and a trial is a random sequence of eight of them.

**Selecting walks.** A recording is first trimmed of its standing: with step speeds
``v_i = |p_{i+1} - p_i| / (t_{i+1} - t_i)``, the samples before the first and after the last
step with ``v_i > v_stand`` are dropped and the times re-based to 0. It is *goal-directed*
when its chord ``c = |p_N - p_0| >= c_min`` and its detour ``L / c <= r_max`` (L the path
length); a walk that comes back to its start or wanders is not.

**Retargeting.** A walk from ``a = p_0`` to ``b = p_N`` is mapped onto new end points
``a', b'`` by a rigid transform plus scaling along the path. In the chord frame of the
recording (origin a, ``e = (b - a) / |b - a|``, ``n`` = e rotated by +90 deg) sample k is
``s_k = (p_k - a) . e`` along and ``l_k = (p_k - a) . n`` across; the retargeted sample is

    p'_k = a' + k s_k e' + l_k n',    k = |b' - a'| / |b - a|,

so the lateral wobble is kept in metres, the along-path coordinate is scaled, ``p'_0 = a'``
and ``p'_N = b'``. Because the wobble is kept in metres, a walk that bent round other people
(up to 2 m off its chord in the drone recordings) would make a short pair's walk a detour: a
walk serves the pair (a', b') only if ``max_k |l_k| <= f_lat |b' - a'|``
(``max_lateral_fraction``). Timing: ``keep="duration"`` keeps the recorded times; ``keep="speed"``
re-times every step so that it keeps its recorded speed,
``dt'_i = dt_i |p'_{i+1} - p'_i| / |p_{i+1} - p_i|`` (a step of zero length keeps dt_i), so
the speed profile, and with it the speed distribution, is the recorded one; for a straight
walk the duration scales by k.

**Episodes.** The goal sequence has ``motions_per_trial + 1`` goals: the first uniform (or
given); then, from goal g, with probability ``follow_order_probability`` the successor of g in
the cycle ``task_order``, else one drawn uniformly among the goals that are neither g nor that
successor (so the fraction of steps that follow the order is the probability itself); never
the same goal twice in a row. The person dwells at the first goal, then for each pair walks
(a motion drawn uniformly from the library for that pair) and dwells at its end; each dwell is
drawn uniformly from [``dwell_min_s``, ``dwell_max_s``]. Every arrival, and the end of the
final dwell, is then moved to the nearest time on the trace's grid ``k / rate_hz`` that keeps
the dwell before it in range (by less than one period), so that the uniformly sampled trace
has a sample exactly at each arrival, on the goal. The trace is the piecewise-linear
path (standing at a goal while dwelling) sampled at ``t_k = k / rate_hz``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from humans.episodes import Episode, Goal, Walk
from humans.errors import DataError
from humans.trajectory import FloatArray, Trajectory
from navstack.config import StrictConfig, param
from navstack.errors import ConfigError

MIN_CHORD_M = 0.01          # below this a walk (or a pair of goals) has no direction
KEEPS = ("speed", "duration")


def _where(walk: Trajectory) -> str:
    return f"{walk.source or '<trajectory>'}: agent {walk.agent_id}"


def trim_standing(walk: Trajectory, speed_m_s: float = 0.2) -> Trajectory:
    """The walk without its standing at either end, times re-based to 0.

    Keeps the samples from the start of the first step faster than ``speed_m_s`` to the end
    of the last one; raises :class:`DataError` if no step is that fast.
    """
    fast = np.flatnonzero(walk.speeds_m_s > speed_m_s)
    if not len(fast):
        raise DataError(f"{_where(walk)}: never faster than {speed_m_s:g} m/s")
    first, last = int(fast[0]), int(fast[-1]) + 1
    t = walk.t_s[first:last + 1]
    return Trajectory(walk.agent_id, t - t[0], walk.xy_m[first:last + 1], walk.source)


def _not_goal_directed_because(walk: Trajectory, min_chord_m: float,
                               max_detour: float) -> str | None:
    chord_m = float(np.hypot(*(walk.end_m - walk.start_m)))
    if chord_m < min_chord_m:
        return f"chord {chord_m:.3g} m < min_chord_m {min_chord_m:g} m"
    detour = walk.path_length_m / chord_m
    if detour > max_detour:
        return f"detour (path length / chord) {detour:.3g} > max_detour {max_detour:g}"
    return None


def is_goal_directed(walk: Trajectory, min_chord_m: float = 1.0, max_detour: float = 1.6
                     ) -> bool:
    """Whether the walk goes somewhere: chord >= min_chord_m and path / chord <= max_detour."""
    return _not_goal_directed_because(walk, min_chord_m, max_detour) is None


def _chord_frame(start: FloatArray, end: FloatArray, what: str) -> tuple[FloatArray,
                                                                          FloatArray, float]:
    """(e, n, |end - start|): unit chord direction, its left normal, chord length."""
    chord = np.asarray(end, float) - np.asarray(start, float)
    length_m = float(np.hypot(*chord))
    if not length_m >= MIN_CHORD_M:
        raise DataError(f"{what}: chord {length_m:.3g} m is shorter than "
                        f"{MIN_CHORD_M * 100:g} cm; it has no direction to retarget")
    e = chord / length_m
    return e, np.array([-e[1], e[0]]), length_m


def peak_lateral_m(walk: Trajectory) -> float:
    """The largest distance (m) of the walk from its chord, max_k |l_k|."""
    _e, n, _length = _chord_frame(walk.start_m, walk.end_m, _where(walk))
    return float(np.abs((walk.xy_m - walk.start_m) @ n).max())


def retarget(walk: Trajectory, start_xy_m: ArrayLike, end_xy_m: ArrayLike,
             keep: str = "speed") -> Trajectory:
    """The walk moved onto new end points: along-path coordinate scaled, wobble kept in m.

    ``keep="speed"`` re-times every step to its recorded speed, ``keep="duration"`` keeps
    the recorded times; times start at 0 (module docstring for the equations).
    """
    if keep not in KEEPS:
        raise DataError(f"{_where(walk)}: keep: expected one of {', '.join(KEEPS)}, "
                        f"got {keep!r}")
    start_new = np.asarray(start_xy_m, float).reshape(2)
    end_new = np.asarray(end_xy_m, float).reshape(2)
    e, n, length_m = _chord_frame(walk.start_m, walk.end_m, _where(walk))
    e_new, n_new, length_new_m = _chord_frame(start_new, end_new, f"{_where(walk)}: target")
    offsets = walk.xy_m - walk.start_m
    s, lateral = offsets @ e, offsets @ n
    xy = start_new + np.outer(length_new_m / length_m * s, e_new) + np.outer(lateral, n_new)
    xy[0], xy[-1] = start_new, end_new          # exact, not merely to rounding
    t = walk.t_s - walk.t_s[0]
    if keep == "speed":
        dt = np.diff(t)
        steps_m = walk.steps_m
        steps_new_m = np.hypot(*np.diff(xy, axis=0).T)
        ratio = np.divide(steps_new_m, steps_m, out=np.ones_like(dt), where=steps_m > 0.0)
        t = np.r_[0.0, np.cumsum(dt * ratio)]
    return Trajectory(walk.agent_id, t, xy, walk.source)


@dataclass(frozen=True)
class LibraryConfig(StrictConfig):
    """Which recorded walks the library uses and how it retargets them."""

    standing_speed_m_s: float = param(0.2, gt=0.0, le=2.0, unit="m/s",
                                      doc="slower than this at either end is standing, trimmed")
    min_chord_m: float = param(1.0, ge=MIN_CHORD_M, le=100.0, unit="m",
                               doc="a goal-directed walk ends at least this far from its start")
    max_detour: float = param(1.6, ge=1.0, le=100.0,
                              doc="path length / chord at most this for a goal-directed walk")
    max_lateral_fraction: float = param(
        0.2, gt=0.0, le=10.0, doc="a walk serves a goal pair only if it strays at most this "
        "fraction of the pair's distance from its chord (the wobble is kept in metres)")
    keep: str = param("speed", choices=KEEPS,
                      doc="speed: every step keeps its recorded speed; duration: the times")


@dataclass(frozen=True)
class WalkVerdict:
    """Whether recorded walk ``index`` is in the library, and why not."""

    index: int
    agent_id: str
    source: str
    kept: bool
    reason: str = ""


def as_goals(places: Iterable[Any]) -> tuple[Goal, ...]:
    """Goals from :class:`Goal` values or anything with ``.name`` and ``.position_w`` (m)
    (the layout's human goals), in order."""
    goals = []
    for place in places:
        if isinstance(place, Goal):
            goals.append(place)
            continue
        x, y = np.asarray(place.position_w, float).reshape(2)
        goals.append(Goal(str(place.name), float(x), float(y)))
    return tuple(goals)


def _check_goals(goals: tuple[Goal, ...]) -> None:
    if len(goals) < 2:
        raise DataError(f"motion library: expected at least 2 goals, got {len(goals)}")
    for i, a in enumerate(goals):
        for b in goals[i + 1:]:
            if math.dist(a.xy_m, b.xy_m) < MIN_CHORD_M:
                raise DataError(f"motion library: goals {a.name!r} and {b.name!r} are less "
                                f"than {MIN_CHORD_M * 100:g} cm apart")


def _select(walks: Sequence[Trajectory], config: LibraryConfig
            ) -> tuple[tuple[Trajectory, ...], tuple[WalkVerdict, ...]]:
    """The trimmed goal-directed walks, and a verdict on every walk."""
    kept, verdicts = [], []
    for index, walk in enumerate(walks):
        try:
            trimmed = trim_standing(walk, config.standing_speed_m_s)
        except DataError:
            reason = f"never faster than {config.standing_speed_m_s:g} m/s"
        else:
            reason = _not_goal_directed_because(trimmed, config.min_chord_m, config.max_detour)
            if reason is None:
                kept.append(trimmed)
        verdicts.append(WalkVerdict(index, walk.agent_id, walk.source, reason is None,
                                    reason or ""))
    return tuple(kept), tuple(verdicts)


class MotionLibrary:
    """Every goal-directed recorded walk retargeted onto every ordered pair of goals.

    ``walks`` are the recordings (trimmed here); ``kept`` are the trimmed walks in use,
    ``verdicts`` say for every recording whether it is used and why not, ``dropped`` the
    ones that are not. ``motions(i, j)`` holds one motion per kept walk that is straight
    enough for the pair (``max_lateral_fraction``), in their order.
    """

    def __init__(self, walks: Sequence[Trajectory], goals: Iterable[Any],
                 config: LibraryConfig = LibraryConfig()) -> None:
        self.goals = as_goals(goals)
        _check_goals(self.goals)
        self.config = config
        if not walks:
            raise DataError("motion library: expected at least one recorded walk, got none")
        self.kept, self.verdicts = _select(walks, config)
        if not self.kept:
            raise DataError(f"motion library: none of the {len(walks)} walks is usable: "
                            + "; ".join(f"walk {v.index} ({v.source or v.agent_id}): "
                                        f"{v.reason}" for v in self.verdicts[:3]))
        strays_m = [peak_lateral_m(w) for w in self.kept]
        self._motions = {
            (i, j): self._retargeted(a, b, strays_m)
            for i, a in enumerate(self.goals) for j, b in enumerate(self.goals) if i != j}

    def _retargeted(self, a: Goal, b: Goal, strays_m: list[float]) -> tuple[Trajectory, ...]:
        """The kept walks that stray little enough for the pair (a, b), retargeted onto it."""
        allowed_m = self.config.max_lateral_fraction * math.dist(a.xy_m, b.xy_m)
        fits = [w for w, stray in zip(self.kept, strays_m, strict=True) if stray <= allowed_m]
        if not fits:
            raise DataError(f"motion library: no walk is straight enough for {a.name} -> "
                            f"{b.name}: the straightest strays {min(strays_m):.2f} m from "
                            f"its chord, max_lateral_fraction allows {allowed_m:.2f} m")
        return tuple(retarget(w, a.xy_m, b.xy_m, self.config.keep) for w in fits)

    @property
    def dropped(self) -> tuple[WalkVerdict, ...]:
        return tuple(v for v in self.verdicts if not v.kept)

    def __len__(self) -> int:
        """The number of motions: at most kept walks x G (G - 1) (see max_lateral_fraction)."""
        return sum(len(m) for m in self._motions.values())

    def motions(self, start_goal: int, end_goal: int) -> tuple[Trajectory, ...]:
        """The motions from goal ``start_goal`` to goal ``end_goal`` (indices into goals)."""
        try:
            return self._motions[(start_goal, end_goal)]
        except KeyError:
            raise DataError(f"motion library: no motions from goal {start_goal!r} to "
                            f"{end_goal!r}; expected two different indices in "
                            f"0..{len(self.goals) - 1}") from None

    def sample(self, start_goal: int, end_goal: int, rng: np.random.Generator) -> Trajectory:
        """One motion from ``start_goal`` to ``end_goal``, drawn uniformly."""
        options = self.motions(start_goal, end_goal)
        return options[int(rng.integers(len(options)))]


@dataclass(frozen=True)
class TaskConfig(StrictConfig):
    """A simulated person's task: which goals in which order, how long the work at each."""

    motions_per_trial: int = param(8, ge=1, le=1000,
                                   doc="walks per trial (eight in the paper)")
    # 9 dwells of 15 s on average and 8 walks of about 3 s: a trial of about 160 s, the
    # paper's human task time (160.3 s beside the freely moving robot)
    dwell_min_s: float = param(8.0, ge=0.0, le=3600.0, unit="s",
                               doc="shortest work at a goal")
    dwell_max_s: float = param(22.0, ge=0.0, le=3600.0, unit="s",
                               doc="longest work at a goal")
    rate_hz: float = param(10.0, gt=0.0, le=1000.0, unit="Hz",
                           doc="sampling rate of the episode's trace")
    task_order: tuple[int, ...] = param(
        (0, 1, 2, 3), ge=0, le=999,
        doc="the usual cycle over the goals (indices, a permutation of 0..n-1): rack, table, "
            "line-upstream, line-downstream, back to rack")
    follow_order_probability: float = param(
        0.75, ge=0.0, le=1.0, doc="chance the next goal is the next in task_order; else "
                                  "uniform among the other goals")

    def validate(self) -> None:
        if self.dwell_max_s < self.dwell_min_s:
            raise ConfigError(f"dwell_max_s: expected >= dwell_min_s ({self.dwell_min_s:g} s), "
                              f"got {self.dwell_max_s:g} s")
        if len(self.task_order) < 2 or sorted(self.task_order) != list(
                range(len(self.task_order))):
            raise ConfigError(f"task_order: expected a permutation of 0..n-1 (n >= 2), got "
                              f"{list(self.task_order)}")

    def check_goals(self, n_goals: int) -> None:
        """Raise :class:`ConfigError` unless task_order orders exactly ``n_goals`` goals."""
        if len(self.task_order) != n_goals:
            raise ConfigError(f"task_order: expected a permutation of the {n_goals} goals "
                              f"0..{n_goals - 1}, got {list(self.task_order)}")


def _successors(order: tuple[int, ...]) -> dict[int, int]:
    return {g: order[(k + 1) % len(order)] for k, g in enumerate(order)}


def goal_sequence(config: TaskConfig, n_goals: int, rng: np.random.Generator,
                  first_goal: int | None = None) -> list[int]:
    """``motions_per_trial + 1`` goal indices, never the same twice in a row."""
    config.check_goals(n_goals)
    if first_goal is None:
        first_goal = int(rng.integers(n_goals))
    elif not 0 <= first_goal < n_goals:
        raise DataError(f"goal_sequence: first_goal: expected an index in 0..{n_goals - 1}, "
                        f"got {first_goal!r}")
    successor = _successors(config.task_order)
    sequence = [first_goal]
    for _ in range(config.motions_per_trial):
        here = sequence[-1]
        others = [g for g in range(n_goals) if g not in (here, successor[here])]
        follows = rng.random() < config.follow_order_probability or not others
        sequence.append(successor[here] if follows else others[int(rng.integers(len(others)))])
    return sequence


def _on_grid(nominal_s: float, lo_s: float, hi_s: float, rate_hz: float) -> float:
    """The time k / rate_hz in [lo, hi] nearest ``nominal_s`` (nominal if there is none)."""
    k_lo, k_hi = math.ceil(lo_s * rate_hz - 1e-9), math.floor(hi_s * rate_hz + 1e-9)
    if k_lo > k_hi:
        return nominal_s
    return min(max(round(nominal_s * rate_hz), k_lo), k_hi) / rate_hz


def _dwell_end(t_s: float, extra_s: float, config: TaskConfig, rng: np.random.Generator
               ) -> float:
    """When a dwell starting at ``t_s`` (and followed by ``extra_s`` of walking) ends on the
    grid: a uniform dwell, moved by less than one period to put the end on the grid."""
    dwell_s = float(rng.uniform(config.dwell_min_s, config.dwell_max_s))
    return _on_grid(t_s + dwell_s + extra_s, t_s + config.dwell_min_s + extra_s,
                    t_s + config.dwell_max_s + extra_s, config.rate_hz)


def _strictly_increasing(t_s: FloatArray, xy_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Drop knots that repeat a time (a walk's first sample on the dwell before it)."""
    before = np.maximum.accumulate(t_s)[:-1]
    keep = np.r_[True, t_s[1:] > before + 1e-12]
    return t_s[keep], xy_m[keep]


def make_episode(library: MotionLibrary, config: TaskConfig, rng: np.random.Generator,
                 agent_id: str = "person") -> Episode:
    """One trial: dwell, then ``motions_per_trial`` times walk and dwell; see the module."""
    points = [g.xy_m for g in library.goals]
    sequence = goal_sequence(config, len(points), rng)
    knots_t, knots_xy = [np.zeros(1)], [points[sequence[0]][None]]
    walks, t_s = [], 0.0
    for a, b in pairwise(sequence):
        motion = library.sample(a, b, rng)
        arrive_s = _dwell_end(t_s, motion.duration_s, config, rng)
        depart_s = arrive_s - motion.duration_s
        walks.append(Walk(a, b, depart_s, arrive_s, motion.source))
        knots_t.append(motion.t_s + depart_s)
        knots_xy.append(motion.xy_m)
        t_s = arrive_s
    end_s = _dwell_end(t_s, 0.0, config, rng)
    knots_t.append(np.array([end_s]))
    knots_xy.append(points[sequence[-1]][None])
    path = Trajectory(agent_id, *_strictly_increasing(np.concatenate(knots_t),
                                                      np.concatenate(knots_xy)))
    times = np.arange(math.ceil(end_s * config.rate_hz - 1e-9) + 1) / config.rate_hz
    trace = Trajectory(agent_id, times, path.position_at(times), "humans.library.make_episode")
    return Episode(trace, library.goals, tuple(walks))
