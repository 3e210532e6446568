"""Speed and separation monitoring (SSM) after ISO/TS 15066:2016, Sec. 5.5.4.

The protective separation distance, Eq. (1)-(2) of ISO/TS 15066 with constant speeds over
the reaction and stopping times (Marvel and Norcross, "Implementing speed and separation
monitoring in collaborative robot workcells", Robotics and Computer-Integrated
Manufacturing 44, 2017, Sec. 2)::

    S_p = S_h + S_r + S_s + C + Z_d + Z_r
        = v_h (T_r + T_s) + v_r T_r + B + C + Z_d + Z_r

v_h: the person's speed towards the robot (1.6 m/s, ISO 13855's walking speed, unless her
measured speed is allowed: then the component of her tracked velocity along the direction
u from her to the robot, and 1.6 m/s when no velocity is known);
v_r: the robot's speed towards her, max(0, v_c . u'), v_c the velocity in W of the point of
the footprint nearest her, u' the unit vector from that point to her centre;
T_r: the reaction time (sensing, tracking, a control cycle); T_s the stopping time and
B = S_s the stopping distance towards her. The robot brakes every footprint point's
velocity in proportion, its speed bound s = |v| + |omega| rho (rho: the footprint's
circumradius about R's origin) falling at a_brake, so::

    T_s = s / a_brake,   B = v_r T_s / 2   (= v_r^2 / (2 a_brake) for a straight approach)

C: the intrusion distance (ISO 13855: how far a body part reaches past the detection);
Z_d, Z_r: the position uncertainties of the person and the robot.

The separation S is the distance between the robot's footprint (a convex polygon in R, at
its pose in W) and the person's disc: d(centre, footprint) - radius, 0 when they touch.

States, per control cycle at time t::

    running  --(S <= S_p)-->  stopping  --(limit reaches 0)-->  stopped
    stopping, stopped  --(S > S_p' + h for resume_after_s)-->  running (replan)

Entering ``stopping`` is one safety stop (counted once per entry); its duration runs from
the entry to the resume. While stopping, the commanded speed bound is
limit(t) = max(0, s_0 - a_brake (t - t_0)) (s_0 the robot's speed bound at the entry t_0):
a controlled stop; stopped, it is 0 (a robot on a belt still rides the belt). S_p' is the
protective distance as if the robot drove straight at her at s_0, the speed it would resume
at: the hysteresis h and that choice keep a resume from being followed at once by another
stop. The output limits a commanded twist: ``command.limit(twist_r)`` scales (v_x, v_y,
omega) by min(1, limit / (|v| + |omega| rho)), so it sits between a tracker's twist and the
controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import NavstackError
from navstack.geometry import FloatArray, Pose2D, Twist2D


class SafetyError(NavstackError, ValueError):
    """The monitor got a cycle earlier than the last one."""


class SafetyState(Enum):
    RUNNING = "running"
    STOPPING = "stopping"
    STOPPED = "stopped"


@dataclass(frozen=True)
class SafetyConfig(StrictConfig):
    """The SSM terms and the monitor's resume rule; each default's source in its doc."""

    human_speed: str = param(
        "fixed", choices=("fixed", "measured"),
        doc="v_h: 'fixed' (human_speed_m_s, whatever she does) or 'measured' (her tracked "
            "speed towards the robot; ISO/TS 15066 5.5.4 allows it when monitored)")
    human_speed_m_s: float = param(
        1.6, unit="m/s", ge=0.0, le=3.0,
        doc="v_h when not measured: ISO 13855:2010's walking speed K = 1600 mm/s, which "
            "ISO/TS 15066 refers to; <= 3 m/s (a run)")
    reaction_time_s: float = param(
        0.1, unit="s", ge=0.0, le=2.0,
        doc="T_r: a 25 Hz sweep to see her (0.04 s), one to confirm the track's position "
            "(0.04 s), a 10 ms control cycle, rounded up (assumed: SICK's S300 alone has "
            "80 ms); <= 2 s")
    brake_decel_m_s2: float = param(
        1.0, unit="m/s^2", gt=0.0, le=10.0,
        doc="a_brake of the controlled stop: assumed twice the navigation's 0.5 m/s^2 "
            "(ElasticBandConfig.max_accel_m_s2), Rob@Work 3's is not published; <= 1 g")
    intrusion_m: float = param(
        0.87, unit="m", ge=0.0, le=2.0,
        doc="C: ISO 13855:2010 6.3, parallel approach, C = 1.2 m - 0.4 H (>= 0.85 m) with "
            "the scan plane at H = 0.2 m (assumed) is 1.12 m from her legs, less the body "
            "disc's 0.25 m the separation starts from; <= 2 m")
    person_uncertainty_m: float = param(
        0.15, unit="m", ge=0.0, le=1.0,
        doc="Z_d: 3 x the people tracker's 5 cm RMSE bound (tests/navstack/test_people.py); "
            "<= 1 m")
    robot_uncertainty_m: float = param(
        0.09, unit="m", ge=0.0, le=1.0,
        doc="Z_r: 3 x the EKF's 3 cm position RMSE bound "
            "(tests/hrc/test_localization_experiment.py); <= 1 m")
    person_radius_m: float = param(
        0.25, unit="m", gt=0.0, le=1.0,
        doc="her body disc, as the simulator and the tracker have it (PlaybackConfig, "
            "PeopleConfig); <= 1 m")
    hysteresis_m: float = param(
        0.2, unit="m", ge=0.0, le=2.0,
        doc="h: resume only beyond S_p' + h (assumed: 4 x a 5 cm tracking error, so a "
            "standing person's jitter does not toggle it); <= 2 m")
    resume_after_s: float = param(
        1.0, unit="s", ge=0.0, le=60.0,
        doc="the separation must stay beyond S_p' + h this long before resuming (assumed; "
            "ISO 10218-2 leaves automatic restart to the risk assessment); <= 60 s")


@dataclass(frozen=True)
class ProtectiveDistance:
    """The terms of S_p (m) and the speeds and stopping time they came from."""

    human_m: float                  # S_h = v_h (T_r + T_s)
    robot_reaction_m: float         # S_r = v_r T_r
    robot_stopping_m: float         # B = S_s = v_r T_s / 2
    intrusion_m: float              # C
    uncertainty_m: float            # Z_d + Z_r
    human_speed_m_s: float          # v_h
    robot_speed_m_s: float          # v_r
    stopping_time_s: float          # T_s

    @property
    def total_m(self) -> float:
        return (self.human_m + self.robot_reaction_m + self.robot_stopping_m
                + self.intrusion_m + self.uncertainty_m)


def protective_distance(config: SafetyConfig, human_speed_m_s: float,
                        robot_speed_m_s: float, robot_speed_bound_m_s: float
                        ) -> ProtectiveDistance:
    """S_p for v_h, v_r (both towards the other, m/s, clipped at 0) and the robot's speed
    bound s (m/s) that sets T_s = s / a_brake."""
    v_h, v_r = max(0.0, human_speed_m_s), max(0.0, robot_speed_m_s)
    t_r = config.reaction_time_s
    t_s = max(0.0, robot_speed_bound_m_s, v_r) / config.brake_decel_m_s2
    return ProtectiveDistance(
        human_m=v_h * (t_r + t_s), robot_reaction_m=v_r * t_r, robot_stopping_m=0.5 * v_r * t_s,
        intrusion_m=config.intrusion_m,
        uncertainty_m=config.person_uncertainty_m + config.robot_uncertainty_m,
        human_speed_m_s=v_h, robot_speed_m_s=v_r, stopping_time_s=t_s)


def nearest_on_polygon(polygon_w: FloatArray, point_w: FloatArray) -> tuple[FloatArray, bool]:
    """The point of a convex polygon's boundary (vertices (K, 2) counter-clockwise) nearest
    ``point_w`` (2,), and whether the point lies inside the polygon."""
    a = polygon_w
    ab = np.roll(a, -1, axis=0) - a
    ap = point_w - a
    inside = bool(np.all(ab[:, 0] * ap[:, 1] - ab[:, 1] * ap[:, 0] >= 0.0))
    t = np.clip(np.einsum("ki,ki->k", ap, ab) / np.maximum(np.einsum("ki,ki->k", ab, ab),
                                                           1e-30), 0.0, 1.0)
    candidates = a + t[:, None] * ab
    k = int(np.argmin(np.hypot(*(candidates - point_w).T)))
    return candidates[k], inside


@dataclass(frozen=True)
class SafetyCommand:
    """The monitor's verdict for one control cycle.

    ``separation_m`` S and ``protective_m`` S_p (inf and nan without a person);
    ``speed_limit_m_s``: the bound on |v| + |omega| rho (inf while running);
    ``stop_started``: this cycle began a safety stop; ``replan``: this cycle resumed after
    one (the caller should plan again: she may still stand on the old path).
    """

    t_s: float
    state: SafetyState
    separation_m: float
    protective_m: float
    speed_limit_m_s: float
    circumradius_m: float
    stop_started: bool = False
    replan: bool = False

    def limit(self, twist_r: Twist2D) -> Twist2D:
        """``twist_r`` scaled so that |v| + |omega| rho <= the speed limit."""
        if math.isinf(self.speed_limit_m_s):
            return twist_r
        bound = math.hypot(twist_r.vx, twist_r.vy) + abs(twist_r.omega) * self.circumradius_m
        if bound <= self.speed_limit_m_s:
            return twist_r
        scale = self.speed_limit_m_s / bound
        return Twist2D(twist_r.vx * scale, twist_r.vy * scale, twist_r.omega * scale)


@dataclass(frozen=True)
class SafetyStop:
    """One safety stop: entered at ``t_start_s``, resumed at ``t_end_s`` (inf: not yet),
    with the separation and S_p (m) that triggered it."""

    t_start_s: float
    t_end_s: float
    separation_m: float
    protective_m: float

    def duration_s(self, t_now_s: float) -> float:
        return min(self.t_end_s, t_now_s) - self.t_start_s


class SafetyMonitor:
    """SSM for a robot of footprint ``footprint_r`` (K, 2) in R, counter-clockwise (e.g.
    ``SwerveGeometry.footprint_r``); :meth:`step` once per control cycle."""

    def __init__(self, footprint_r: ArrayLike, config: SafetyConfig = SafetyConfig()) -> None:
        self.footprint_r = np.array(footprint_r, dtype=float).reshape(-1, 2)
        self.config = config
        self.circumradius_m = float(np.max(np.hypot(*self.footprint_r.T)))
        self.state = SafetyState.RUNNING
        self._stops: list[SafetyStop] = []
        self._t_s: float | None = None
        self._entry_speed_m_s = 0.0
        self._clear_since_s: float | None = None

    @property
    def stop_count(self) -> int:
        return len(self._stops)

    @property
    def stops(self) -> tuple[SafetyStop, ...]:
        return tuple(self._stops)

    @property
    def stopped_s(self) -> float:
        """Time (s) spent in safety stops up to the last cycle."""
        t = -math.inf if self._t_s is None else self._t_s
        return sum(stop.duration_s(t) for stop in self._stops)

    def _speed_bound(self, twist_w: Twist2D) -> float:
        return math.hypot(twist_w.vx, twist_w.vy) + abs(twist_w.omega) * self.circumradius_m

    def assess(self, pose_w: Pose2D, twist_w: Twist2D, person_xy_w: ArrayLike,
               person_v_w: ArrayLike | None = None) -> tuple[float, ProtectiveDistance]:
        """(S, S_p) for the robot at ``pose_w`` moving with ``twist_w`` (linear part in W)
        and the person at ``person_xy_w`` (m, W), velocity ``person_v_w`` (m/s, W) if known."""
        centre = np.asarray(person_xy_w, dtype=float).reshape(2)
        polygon = pose_w.transform(self.footprint_r)
        nearest, inside = nearest_on_polygon(polygon, centre)
        if inside:
            nearest = pose_w.position
        offset = centre - nearest
        distance = float(np.hypot(*offset))
        inside = inside or distance < 1e-9
        u = offset / distance if distance > 1e-9 else np.zeros(2)
        separation = 0.0 if inside else max(0.0, distance - self.config.person_radius_m)
        lever = nearest - pose_w.position                        # omega x r, in W
        v_c = np.array([twist_w.vx - twist_w.omega * lever[1],
                        twist_w.vy + twist_w.omega * lever[0]])
        bound = self._speed_bound(twist_w)
        v_r = bound if inside else float(v_c @ u)
        v_h = self.config.human_speed_m_s
        if self.config.human_speed == "measured" and person_v_w is not None:
            v_h = float(-np.asarray(person_v_w, dtype=float).reshape(2) @ u) if not inside \
                else float(np.hypot(*np.asarray(person_v_w, dtype=float).reshape(2)))
        return separation, protective_distance(self.config, v_h, v_r, bound)

    def step(self, t_s: float, pose_w: Pose2D, twist_w: Twist2D,
             person_xy_w: ArrayLike | None = None,
             person_v_w: ArrayLike | None = None) -> SafetyCommand:
        """One control cycle at ``t_s`` (s): the robot's pose and velocity in W (from the
        localizer), the person's position and velocity in W (from the tracker; None when
        no person is known, which reads as far away)."""
        if self._t_s is not None and not t_s >= self._t_s:
            raise SafetyError(f"t_s: expected >= the last cycle's {self._t_s} s, got {t_s!r}")
        self._t_s = t_s
        separation, terms = math.inf, None
        if person_xy_w is not None:
            separation, terms = self.assess(pose_w, twist_w, person_xy_w, person_v_w)
        protective = math.nan if terms is None else terms.total_m
        started = replan = False
        if self.state is SafetyState.RUNNING:
            if separation <= protective:
                self.state = SafetyState.STOPPING
                self._entry_speed_m_s = self._speed_bound(twist_w)
                self._clear_since_s = None
                self._stops.append(SafetyStop(t_s, math.inf, separation, protective))
                started = True
        elif self._clear(t_s, twist_w, separation, terms):
            last = self._stops[-1]
            self._stops[-1] = SafetyStop(last.t_start_s, t_s, last.separation_m,
                                         last.protective_m)
            self.state, replan = SafetyState.RUNNING, True
        limit = math.inf
        if self.state is not SafetyState.RUNNING:
            elapsed = t_s - self._stops[-1].t_start_s
            limit = max(0.0, self._entry_speed_m_s - self.config.brake_decel_m_s2 * elapsed)
            if limit == 0.0:
                self.state = SafetyState.STOPPED
        return SafetyCommand(t_s, self.state, separation, protective, limit,
                             self.circumradius_m, started, replan)

    def _clear(self, t_s: float, twist_w: Twist2D, separation_m: float,
               terms: ProtectiveDistance | None) -> bool:
        """Whether the stop ends now: S > S_p' + h (S_p' with the robot at its entry speed
        straight at her) since at least resume_after_s; without a person S is inf."""
        resume_m = -math.inf if terms is None else protective_distance(
            self.config, terms.human_speed_m_s,
            max(terms.robot_speed_m_s, self._entry_speed_m_s),
            max(self._speed_bound(twist_w), self._entry_speed_m_s)).total_m
        if not separation_m > resume_m + self.config.hysteresis_m:
            self._clear_since_s = None
            return False
        if self._clear_since_s is None:
            self._clear_since_s = t_s
        return t_s - self._clear_since_s >= self.config.resume_after_s
