"""A person replaying an episode in the simulated workstation, pausing for the robot.

The person follows a :class:`humans.episodes.Episode` on her own progress clock tau (s of
episode time): her position is the episode's trace at tau. Each step of ``dt`` advances tau
by dt unless she is *blocked*: she is walking, or departs within ``look_ahead_s``, and the
robot's footprint comes within ``clearance_m`` of her body (a disc of ``radius_m``) somewhere
on her path over [tau, tau + look_ahead_s] and nearer than it is now. With
``gap(p) = d(p, footprint) - radius_m`` (d the point-polygon distance, 0 inside) at points
p_0 (where she is) .. p_M along that path,

    blocked  <=>  min_{m >= 1} gap(p_m) < min(clearance_m, gap(p_0)),

so a robot standing on or near her path stops her and she resumes when it has gone, while a
robot close behind her (her path leads away from it) does not freeze her. While blocked tau
stands still, ``paused_s`` grows by dt and a new pause counts in ``pauses``. A robot that
stays in her way does not hold her for ever: once a pause has lasted ``patience_s`` she
squeezes past, blocked only where her path comes within ``squeeze_clearance_m`` of it, until
it is out of her way at the full clearance. While she dwells
at a goal (working) and does not depart within the look-ahead she never pauses. Her task time
is the simulated time until tau reaches the episode's end: the episode duration plus every
pause. Her path is the trace between its samples, checked at points at most
``PATH_STEP_M`` apart: the distance to a convex footprint is convex along each piece, so
this overestimates the least gap by at most ``PATH_STEP_M^2 / (8 (radius_m + clearance_m))``
(2 mm with the defaults) where it matters, at the clearance. Exact gaps are computed only
where the footprint's bounding circle cannot decide (the robot is near her path).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from humans.episodes import Episode
from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, point_polygon_distance_m

PATH_STEP_M = 0.1        # spacing of the points where her path is checked against the robot


@dataclass(frozen=True)
class PlaybackConfig(StrictConfig):
    radius_m: float = param(0.25, gt=0.0, le=1.0, unit="m",
                            doc="her body, a disc, to the laser scanners and the gap")
    look_ahead_s: float = param(1.5, ge=0.0, le=10.0, unit="s",
                                doc="how far along her own path (episode time) she looks")
    clearance_m: float = param(0.3, ge=0.0, le=5.0, unit="m",
                               doc="she pauses when the robot's footprint comes within this "
                                   "gap of her body on her path over the look-ahead")
    patience_s: float = param(5.0, gt=0.0, le=600.0, unit="s",
                              doc="after pausing this long she squeezes past, keeping only "
                                  "squeeze_clearance_m (<= 10 min)")
    squeeze_clearance_m: float = param(0.05, ge=0.0, le=5.0, unit="m",
                                       doc="the gap she keeps when she squeezes past a robot "
                                           "in her way (0: she brushes it)")


def _densified(points_w: FloatArray, step_m: float) -> FloatArray:
    """The polyline with points inserted so that none are more than ``step_m`` apart."""
    pieces = [points_w[:1]]
    for a, b in pairwise(points_w):
        count = max(1, int(np.ceil(np.hypot(*(b - a)) / step_m)))
        pieces.append(a + np.outer(np.arange(1, count + 1) / count, b - a))
    return np.concatenate(pieces)


class PlaybackPerson:
    """One person replaying ``episode``; :meth:`step` moves her by dt."""

    def __init__(self, episode: Episode, config: PlaybackConfig = PlaybackConfig()) -> None:
        self.episode = episode
        self.config = config
        self._trace = episode.trajectory
        self._start_s = float(self._trace.t_s[0])
        self._end_s = float(self._trace.t_s[-1])
        self.progress_s = self._start_s      # tau: episode time she has reached
        self.elapsed_s = 0.0                 # simulated time since her start (until done)
        self.paused_s = 0.0
        self.pauses = 0
        self.paused = False
        self._pause_s = 0.0                  # how long the current pause has lasted
        self.squeezing = False

    @property
    def position_w(self) -> FloatArray:
        """Where she is (m, W), shape (2,)."""
        return self._trace.position_at(self.progress_s)[0]

    @property
    def done(self) -> bool:
        return self.progress_s >= self._end_s

    @property
    def task_time_s(self) -> float:
        """Simulated time from her start to the end of her final dwell (so far, until done)."""
        return self.elapsed_s

    def circle_w(self) -> FloatArray:
        """[[x, y, radius]] (m, W) for the laser scanners, like the scripted worker."""
        x, y = self.position_w
        return np.array([[x, y, self.config.radius_m]])

    def step(self, dt_s: float, robot_footprint_w: FloatArray | None) -> None:
        """Advance by ``dt_s`` (s); the robot's footprint corners (K, 2) counter-clockwise in
        W, or None when there is no robot."""
        if self.done:
            return
        blocked = robot_footprint_w is not None and self._still_blocked(
            np.asarray(robot_footprint_w, float))
        if blocked:
            self.pauses += not self.paused
            self._pause_s = self._pause_s + dt_s if self.paused else dt_s
            self.paused = True
            self.paused_s += dt_s
            self.elapsed_s += dt_s
            return
        self.paused = False
        left_s = self._end_s - self.progress_s
        if dt_s >= left_s - 1e-9:         # the end, not a rounding error short of it
            self.progress_s, self.elapsed_s = self._end_s, self.elapsed_s + left_s
        else:
            self.progress_s += dt_s
            self.elapsed_s += dt_s

    def _still_blocked(self, footprint_w: FloatArray) -> bool:
        """Blocked at ``clearance_m``; once a pause has lasted ``patience_s`` she squeezes
        past, blocked only at ``squeeze_clearance_m``, until the robot is out of her way."""
        c = self.config
        if not self._blocked(footprint_w, c.clearance_m):
            self.squeezing = False
            return False
        if self.paused and self._pause_s >= c.patience_s - 1e-9:
            self.squeezing = True
        return not self.squeezing or self._blocked(footprint_w, c.squeeze_clearance_m)

    def _walks_within_look_ahead(self) -> bool:
        """Whether she walks at some time in [tau, tau + look_ahead_s]."""
        horizon_s = self.progress_s + self.config.look_ahead_s
        return any(w.depart_s <= horizon_s and w.arrive_s > self.progress_s
                   for w in self.episode.walks)

    def _path_ahead_w(self) -> FloatArray:
        """Her path from where she is over the look-ahead, as points <= PATH_STEP_M apart."""
        t0 = self.progress_s
        t1 = min(t0 + self.config.look_ahead_s, self._end_s)
        t = self._trace.t_s
        times = np.r_[t0, t[(t > t0) & (t < t1)], t1]
        return _densified(self._trace.position_at(times), PATH_STEP_M)

    def _gap_m(self, footprint_w: FloatArray, point_w: FloatArray) -> float:
        return point_polygon_distance_m(footprint_w, point_w) - self.config.radius_m

    def _blocked(self, footprint_w: FloatArray, clearance_m: float) -> bool:
        """min_{m >= 1} gap(p_m) < min(clearance, gap(p_0)), with the exact gaps computed
        only where a cheap lower bound (the footprint's bounding circle) cannot decide."""
        if not self._walks_within_look_ahead():
            return False
        path_w = self._path_ahead_w()
        centre = footprint_w.mean(axis=0)             # inside the convex footprint
        bound_m = float(np.max(np.hypot(*(footprint_w - centre).T)))
        lower_m = np.hypot(*(path_w - centre).T) - bound_m - self.config.radius_m
        if lower_m.min() >= clearance_m:
            return False
        threshold_m = min(clearance_m, self._gap_m(footprint_w, path_w[0]))
        for m in np.argsort(lower_m[1:], kind="stable") + 1:
            if lower_m[m] >= threshold_m:
                return False
            if self._gap_m(footprint_w, path_w[m]) < threshold_m:
                return True
        return False
