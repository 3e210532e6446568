"""The factory task as a state machine: Start -> Goal-A -> task -> [Goal-B -> task] -> Start.

Unhelkar et al. (IEEE RAM 2018), "System Evaluation on Factory Floor": each car that comes to
the workstation gets one iteration. The robot waits at Start (static floor) until the next car
reaches the departure point ``depart_car_x_b_m`` (its centre's x_B), navigates to Goal-A (in
the car's frame I, on the belt), keeps station there relative to the moving car for
``task_duration_s``, optionally goes round the car to Goal-B (every K-th iteration) and does a
second task there, and returns to Start. A task must end while the car is still at the station
(its centre x_B <= ``station_exit_x_b_m``); a car that cannot be served in time is skipped and
reported.

Phases::

    wait -> to_a -> task_a -> [to_b -> task_b] -> to_start -> wait

Navigating (``to_*``): the Elastic Band of :mod:`navstack.planning.navigator` aims at the goal
moving with the belt velocity u (the EKF's belt-speed estimate along the belt direction, so a
belt stop stops the goal with its car); within the band's tolerance the pose tracker takes
over and settles position and heading; the task starts once |p - g| <= ``goal_tolerance_m``
and the heading is within ``heading_tolerance_deg``. Station keeping is the tracking law of
:mod:`navstack.tracking` with the goal pose g(p_b) as reference and u as feed-forward.

Exceptions, which keep the phase and hold the robot:

* ``blocked``   - the band cannot be kept collision-free (a person in the way): hold; every
                  ``blocked_wait_s`` try a new global plan with the newest scan, go on when one
                  exists;
* ``safe_stop`` - the belt speed is stale while the robot touches the belt, or the position
                  1-sigma exceeds ``max_position_sigma_m``: hold until healthy for
                  ``recover_s``, then replan.

To *hold* on a moving floor is to move with the floor under the robot (v^W = the sensed floor
velocity at its centre, no rotation): locked wheels do the same, so nothing scrubs, and the
robot keeps its place relative to the cars beside it. But the floor carries it down the line,
out of the station, so a hold that rides the belt is bounded (nav2's recovery behaviours are
the model): after ``max_belt_hold_s``, or as soon as the robot's centre comes within
``limit_margin_m`` of the station's downstream limit x_B (a layout value: the next station
begins there), the robot *recovers*::

    any leg -> recover (static floor beside the belt, or Start) -> the leg again, or give up

The ``recover`` leg goes through the normal planner to a goal on the static floor (beside the
belt near Start, else Start itself), which also backs the robot off a person it was waiting
for. Back on the static floor, the interrupted leg is taken up again if the car's time in the
station still allows it (a task cut short is redone); otherwise, or after ``max_recoveries``
recoveries, the iteration is given up as ``aborted: <reason>``. Where no recovery route exists
right now, or the hold is a safe stop, the robot stands still in W instead of riding on
(Algorithm 1 cancels the belt under the wheels), so it is never carried past the limit.
Every recovery is an event of the iteration, with its reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError, PlanningError
from navstack.geometry import Pose2D, Twist2D, norm_xy, wrap_scalar
from navstack.map import CarLine
from navstack.planning.navigator import FloorDisplacement, Navigator, Obstacles
from navstack.tracking import TrackerConfig, track

PHASES = ("wait", "to_a", "task_a", "to_b", "task_b", "to_start", "recover")
NAVIGATING = ("to_a", "to_b", "to_start", "recover")
_LEG_OF_TASK = {"task_a": "to_a", "task_b": "to_b"}    # the leg that leads to each task


@dataclass(frozen=True)
class ExecutiveConfig(StrictConfig):
    task_duration_s: float = param(35.0, gt=0.0, le=3600.0, unit="s",
                                   doc="work at Goal-A, station keeping beside the car")
    task_b_duration_s: float = param(10.0, gt=0.0, le=3600.0, unit="s",
                                     doc="work at Goal-B")
    depart_car_x_b_m: float = param(-2.5, ge=-100.0, le=100.0, unit="m",
                                    doc="leave Start when the next car's centre passes this x_B "
                                        "(within 100 m of the station)")
    station_exit_x_b_m: float = param(6.0, ge=-100.0, le=100.0, unit="m",
                                      doc="a car whose centre passes this x_B has left the station "
                                          "(within 100 m)")
    goal_tolerance_m: float = param(0.02, gt=0.0, le=1.0, unit="m")
    heading_tolerance_deg: float = param(3.0, gt=0.0, le=180.0, unit="deg")
    settle_radius_m: float = param(0.10, gt=0.0, le=2.0, unit="m",
                                   doc="closer than this to the goal, the pose tracker settles")
    planning_speed_m_s: float = param(0.25, gt=0.0, le=2.0, unit="m/s",
                                      doc="mean speed assumed when judging if a car can be served")
    blocked_wait_s: float = param(2.0, gt=0.0, le=60.0, unit="s")
    recover_s: float = param(1.0, ge=0.0, le=60.0, unit="s")
    max_position_sigma_m: float = param(0.05, gt=0.0, le=10.0, unit="m")
    local_rate_hz: float = param(20.0, gt=0.0, le=1000.0, unit="Hz",
                                 doc="Elastic Band cycles per second")
    max_belt_hold_s: float = param(8.0, gt=0.0, le=10.0, unit="s",
                                   doc="longest hold riding the belt; then recover off it")
    limit_margin_m: float = param(1.0, ge=0.6, le=10.0, unit="m",
                                  doc="recover when the centre is this near the downstream "
                                      "limit: half the footprint diagonal (0.59 m) + braking")
    retreat_offset_m: float = param(0.9, ge=0.6, le=10.0, unit="m",
                                    doc="recovery goal: the centre this far off the belt's "
                                        "near edge, on the static floor")
    retreat_span_m: float = param(1.5, ge=0.0, le=50.0, unit="m",
                                  doc="recovery goal: at most this far from Start along the "
                                      "line")
    max_recoveries: int = param(2, ge=0, le=100,
                                doc="recoveries in an iteration before its task is given up")
    tracker: TrackerConfig = TrackerConfig()

    def validate(self) -> None:
        if not self.depart_car_x_b_m < self.station_exit_x_b_m:
            raise ConfigError(f"depart_car_x_b_m: expected < station_exit_x_b_m "
                              f"({self.station_exit_x_b_m:g} m: a car must reach the departure "
                              f"point before it leaves the station), got {self.depart_car_x_b_m:g}")


@dataclass(frozen=True)
class Observation:
    """What the executive is told each control cycle (all estimates, frames in the names)."""

    t_s: float
    pose_w: Pose2D
    position_sigma_m: float
    p_b_m: float                          # belt position: where the cars are (Eq. 2)
    belt_speed_m_s: float
    belt_speed_fresh: bool
    floor_velocity_w: tuple[float, float]  # sensed floor velocity under the robot's centre
    touches_belt: bool                    # some wheel or the footprint is on the belt
    obstacles: Obstacles | None = None    # None: no new scan since the last cycle


@dataclass
class Iteration:
    """One car's iteration; times in s on the robot's clock (None: did not happen).
    ``navigation_time_s`` is the time spent in the ``to_*`` phases, holds included."""

    number: int
    car: int
    goal_b: bool
    depart_s: float
    events: list[tuple[float, str]] = field(default_factory=list)
    navigation_time_s: float = 0.0
    task_started_s: float | None = None
    task_ended_s: float | None = None
    returned_s: float | None = None
    outcome: str = "running"              # completed | skipped: ... | aborted: ... | running
    blocked: int = 0
    safe_stops: int = 0
    recoveries: int = 0

    @property
    def task_time_s(self) -> float | None:
        return None if self.returned_s is None else self.returned_s - self.depart_s


class Executive:
    """Runs the iterations; :meth:`step` returns the body twist command in R."""

    def __init__(self, cars: CarLine, start_w: Pose2D, goal_a_i: Pose2D,
                 goal_b_i: Pose2D | None, navigator: Navigator, config: ExecutiveConfig,
                 goal_b_every: int = 0, downstream_limit_x_b_m: float = math.inf) -> None:
        self.cars, self.start_w = cars, start_w
        self.downstream_limit_x_b_m = downstream_limit_x_b_m
        self.goal_a_i, self.goal_b_i = goal_a_i, goal_b_i
        self.navigator, self.config = navigator, config
        self.goal_b_every = goal_b_every
        self.phase = "wait"
        self.hold_reason: str | None = None      # blocked | safe_stop | None
        self.hold_mode: str | None = None        # this cycle: ride (the floor) | stand (in W)
        self.iterations: list[Iteration] = []
        self.next_car = self._first_car()
        self._velocity_w = np.zeros(2)
        self._travel_heading = start_w.theta
        self._pending: Obstacles | None = None     # sensed since the last local cycle
        self._newest: Obstacles | None = None      # the newest sensed, in any phase
        self._last_local_s: float | None = None
        self._next_local_s = -math.inf
        self._phase_start_s = 0.0
        self._hold_since_s = 0.0
        self._healthy_since_s: float | None = None
        self._last_t_s: float | None = None
        self._belt_hold_since_s: float | None = None
        self._resume = "to_start"                  # the leg a recovery takes up again
        self._retreat_w = start_w                  # the recovery's goal

    # ------------------------------------------------------------------ geometry

    def _first_car(self) -> int:
        """The car nearest the departure point at p_b = 0 (it may be up to half a spacing
        past it: whether it can still be served is judged when the robot would leave)."""
        return math.ceil((self.cars.first_car_x_b_m - self.config.depart_car_x_b_m)
                         / self.cars.spacing_m - 0.5)

    def car_x_b_m(self, car: int, p_b_m: float) -> float:
        return p_b_m + self.cars.first_car_x_b_m - car * self.cars.spacing_m

    def goal_w(self, p_b_m: float, phase: str | None = None) -> Pose2D:
        phase = phase or self.phase
        if phase in ("to_start", "wait"):
            return self.start_w
        if phase == "recover":
            return self._retreat_w
        goal_i = self.goal_a_i if phase in ("to_a", "task_a") else self.goal_b_i
        assert goal_i is not None
        return self.cars.car_pose_w(self.current.car, p_b_m).compose(goal_i)

    def goal_velocity_w(self, obs: Observation, phase: str | None = None) -> tuple[float, float]:
        """u (m/s in W): the belt velocity the car, and a goal on it, moves with."""
        if (phase or self.phase) in ("to_start", "wait", "recover"):
            return 0.0, 0.0
        x, y = self.cars.belt.direction_w.tolist()
        return obs.belt_speed_m_s * x, obs.belt_speed_m_s * y

    @property
    def current(self) -> Iteration:
        return self.iterations[-1]

    # ------------------------------------------------------------------ the cycle

    def step(self, obs: Observation) -> Twist2D:
        self.hold_mode = None
        twist = self._step(obs)
        if self.hold_mode is None:
            self._belt_hold_since_s = None
        return twist

    def _step(self, obs: Observation) -> Twist2D:
        dt = 0.0 if self._last_t_s is None else obs.t_s - self._last_t_s
        self._last_t_s = obs.t_s
        if obs.obstacles is not None:
            self._pending = self._newest = obs.obstacles
        if self.phase in NAVIGATING:
            self.current.navigation_time_s += dt
        if self.phase == "wait":
            return self._wait(obs)
        if self._car_gone(obs):
            task = "Goal-B task" if self._leg == "to_b" else "task"
            self._finish(f"aborted: the car left the station before the {task} could start",
                         obs)
        if self.phase != "recover" and self._near_downstream_limit(obs):
            self._recover("near the station's downstream limit", obs)
        if self._must_stop(obs):
            return self._hold(obs)
        if self.hold_reason is not None and not self._release(obs):
            return self._hold(obs)
        if self.phase in NAVIGATING:
            return self._navigate(obs)
        return self._task(obs)

    def _wait(self, obs: Observation) -> Twist2D:
        x_car = self.car_x_b_m(self.next_car, obs.p_b_m)
        if x_car >= self.config.depart_car_x_b_m and obs.belt_speed_fresh:
            self._begin_iteration(obs, x_car)
        return track(self.start_w, Twist2D(), obs.pose_w, self.config.tracker)

    def _begin_iteration(self, obs: Observation, x_car_b_m: float) -> None:
        number = len(self.iterations) + 1
        goal_b = bool(self.goal_b_every) and self.goal_b_i is not None and \
            number % self.goal_b_every == 0
        self.iterations.append(Iteration(number, self.next_car, goal_b, obs.t_s))
        self.next_car += 1
        if not self._car_can_be_served(obs, x_car_b_m, include_travel=True):
            self._finish("skipped: the car would leave the station before the task ends", obs)
            return
        self._enter("to_a", obs)

    def _car_can_be_served(self, obs: Observation, x_car_b_m: float,
                           include_travel: bool) -> bool:
        c = self.config
        work = c.task_duration_s if self.phase in ("wait", "to_a") else 0.0
        if self.current.goal_b and self.phase != "task_b":
            work += c.task_b_duration_s
        travel = 0.0
        if include_travel:
            goal = self.goal_w(obs.p_b_m, "to_b" if self.phase == "to_b" else "to_a")
            distance = norm_xy(goal.x - obs.pose_w.x, goal.y - obs.pose_w.y)
            travel = distance / c.planning_speed_m_s
        if obs.belt_speed_m_s <= 1e-3:
            return x_car_b_m <= c.station_exit_x_b_m
        return x_car_b_m + obs.belt_speed_m_s * (travel + work) <= c.station_exit_x_b_m

    def _enter(self, phase: str, obs: Observation) -> None:
        self.phase = phase
        self._phase_start_s = obs.t_s
        self.current.events.append((obs.t_s, phase))
        if phase in NAVIGATING:
            self._replan(obs)
        elif phase in ("task_a", "task_b") and self.current.task_started_s is None:
            self.current.task_started_s = obs.t_s

    def _finish(self, outcome: str, obs: Observation) -> None:
        """Record the outcome; back to Start (or, when there already, wait for a car)."""
        self._record_outcome(outcome, obs)
        if self.phase == "wait":
            return
        self._enter("to_start", obs)

    def _record_outcome(self, outcome: str, obs: Observation) -> None:
        self.current.outcome = outcome
        self.current.events.append((obs.t_s, outcome))

    def end_run(self, t_s: float, reason: str) -> None:
        """The run stops here: an iteration still under way is aborted with ``reason``."""
        if self.iterations and self.current.outcome == "running":
            self.current.outcome = f"aborted: {reason}"
            self.current.events.append((t_s, self.current.outcome))

    def _back_at_start(self, obs: Observation) -> None:
        if self.current.outcome == "running":
            self.current.outcome = "completed"
            self.current.returned_s = obs.t_s
        self.current.events.append((obs.t_s, "at start"))
        self.phase = "wait"

    # ------------------------------------------------------------------ navigation

    def _replan(self, obs: Observation) -> bool:
        """A new global plan for the leg (for a recovery: to the first retreat goal that has
        one); none is a blocked hold."""
        goals = self._retreat_goals(obs) if self.phase == "recover" else \
            [self.goal_w(obs.p_b_m)]
        for goal in goals:
            try:
                self.navigator.plan(obs.pose_w.position, goal.position,
                                    self.goal_velocity_w(obs), self._newest, obs.pose_w.theta)
            except PlanningError:
                continue
            if self.phase == "recover":
                self._retreat_w = goal
            self._travel_heading = obs.pose_w.theta
            self._next_local_s = -math.inf
            self._last_local_s = None
            return True
        self._start_hold("blocked", obs)
        return False

    def _navigate(self, obs: Observation) -> Twist2D:
        goal = self.goal_w(obs.p_b_m)
        u = self.goal_velocity_w(obs)
        error = norm_xy(goal.x - obs.pose_w.x, goal.y - obs.pose_w.y)
        if error <= self.config.settle_radius_m:
            if error <= self.config.goal_tolerance_m and self._heading_ok(obs, goal):
                self._arrived(obs)
            return self._keep_station(obs, goal, u)
        if obs.t_s + 1e-9 >= self._next_local_s:
            self._next_local_s = obs.t_s + 1.0 / self.config.local_rate_hz
            velocity, band = self.navigator.step(obs.pose_w.position, goal.position, u,
                                                 self._pending, self._belt_carry(obs))
            self._pending = None
            self._last_local_s = obs.t_s
            if not band.feasible:
                self._start_hold("blocked", obs)
                return self._hold(obs)
            self._velocity_w = velocity
        omega = self.config.tracker.heading_gain_1_s * \
            wrap_scalar(self._travel_heading - obs.pose_w.theta)
        vx, vy = self._velocity_w.tolist()
        return Twist2D(vx, vy, float(omega)).rotated(-obs.pose_w.theta)

    def _belt_carry(self, obs: Observation) -> FloorDisplacement:
        """How far the belt carried each point since the last local cycle (0 off the belt)."""
        dt = 0.0 if self._last_local_s is None else obs.t_s - self._last_local_s
        step = obs.belt_speed_m_s * dt * self.cars.belt.direction_w
        belt = self.cars.belt
        return lambda points: belt.contains(points)[:, None] * step

    def _heading_ok(self, obs: Observation, goal: Pose2D) -> bool:
        return abs(wrap_scalar(goal.theta - obs.pose_w.theta)) <= \
            math.radians(self.config.heading_tolerance_deg)

    def _keep_station(self, obs: Observation, goal: Pose2D, u: tuple[float, float]) -> Twist2D:
        return track(goal, Twist2D(u[0], u[1], 0.0), obs.pose_w, self.config.tracker)

    def _arrived(self, obs: Observation) -> None:
        if self.phase == "to_start":
            self._back_at_start(obs)
            return
        if self.phase == "recover":
            self._after_recovery(obs)
            return
        x_car = self.car_x_b_m(self.current.car, obs.p_b_m)
        if self.phase == "to_a" and not self._car_can_be_served(obs, x_car, False):
            self._finish("skipped: the car left the station before the task could start", obs)
            return
        self._enter("task_a" if self.phase == "to_a" else "task_b", obs)

    # ------------------------------------------------------------------ tasks

    def _task(self, obs: Observation) -> Twist2D:
        c = self.config
        duration = c.task_duration_s if self.phase == "task_a" else c.task_b_duration_s
        if obs.t_s - self._phase_start_s >= duration:
            self.current.task_ended_s = obs.t_s
            self._enter("to_b" if self.phase == "task_a" and self.current.goal_b
                        else "to_start", obs)
            return self._hold(obs) if self.hold_reason else self._navigate(obs)
        if self.car_x_b_m(self.current.car, obs.p_b_m) > c.station_exit_x_b_m:
            self._finish("aborted: the car left the station during the task", obs)
            return self._hold(obs)
        goal = self.goal_w(obs.p_b_m)
        return self._keep_station(obs, goal, self.goal_velocity_w(obs))

    # ------------------------------------------------------------------ holding

    def _must_stop(self, obs: Observation) -> bool:
        lost = obs.position_sigma_m > self.config.max_position_sigma_m
        stale = obs.touches_belt and not obs.belt_speed_fresh
        if lost or stale:
            if self.hold_reason != "safe_stop":
                self._start_hold("safe_stop", obs)
            self._healthy_since_s = None
            return True
        return False

    def _start_hold(self, reason: str, obs: Observation) -> None:
        if self.hold_reason == reason:
            return
        self.hold_reason = reason
        self._hold_since_s = obs.t_s
        self._healthy_since_s = None
        self.current.events.append((obs.t_s, reason))
        if reason == "blocked":
            self.current.blocked += 1
        else:
            self.current.safe_stops += 1

    def _release(self, obs: Observation) -> bool:
        """Whether a hold ends now (and the leg is replanned)."""
        c = self.config
        if self.hold_reason == "safe_stop":
            if self._healthy_since_s is None:
                self._healthy_since_s = obs.t_s
            if obs.t_s - self._healthy_since_s < c.recover_s:
                return False
        elif obs.t_s - self._hold_since_s < c.blocked_wait_s:
            return False
        self._hold_since_s = obs.t_s
        reason, self.hold_reason = self.hold_reason, None
        if self.phase in NAVIGATING and not self._replan(obs):
            return False
        self.current.events.append((obs.t_s, f"resume after {reason}"))
        return True

    def _hold(self, obs: Observation) -> Twist2D:
        """Ride the floor; on the belt for at most ``max_belt_hold_s`` and never near the
        downstream limit: then a blocked robot recovers, and one that cannot (a safe stop,
        or no route off the belt right now) stands still in W."""
        if obs.touches_belt:
            if self._belt_hold_since_s is None:
                self._belt_hold_since_s = obs.t_s
            held_s = obs.t_s - self._belt_hold_since_s
            if held_s >= self.config.max_belt_hold_s - 1e-6 or self._near_downstream_limit(obs):
                if self.phase != "recover" and self.hold_reason == "blocked":
                    self._recover(f"blocked for {held_s:.1f} s on the belt", obs)
                    if self.hold_reason is None:
                        return self._navigate(obs)
                self.hold_mode = "stand"
                return Twist2D()
        self.hold_mode = "ride"
        vx, vy = obs.floor_velocity_w
        return Twist2D(float(vx), float(vy), 0.0).rotated(-obs.pose_w.theta)

    # ------------------------------------------------------------------ recovery

    @property
    def _leg(self) -> str:
        """The leg or task under way; during a recovery, the one it will take up again."""
        return self._resume if self.phase == "recover" else self.phase

    def _car_gone(self, obs: Observation) -> bool:
        """Whether the car left the station while its task was still to come (a task under
        way checks this itself)."""
        return self.current.outcome == "running" and self._leg in ("to_a", "to_b") and \
            self.car_x_b_m(self.current.car, obs.p_b_m) > self.config.station_exit_x_b_m

    def _near_downstream_limit(self, obs: Observation) -> bool:
        """Whether the robot is on the belt with its centre within ``limit_margin_m`` of the
        station's downstream limit."""
        return obs.touches_belt and self.cars.belt.x_b_m(obs.pose_w.x, obs.pose_w.y) >= \
            self.downstream_limit_x_b_m - self.config.limit_margin_m

    def _recover(self, why: str, obs: Observation) -> None:
        """Leave the belt for the static floor (phase ``recover``), to take the interrupted
        leg up again from there, or give the task up after ``max_recoveries``."""
        it = self.current
        it.recoveries += 1
        it.events.append((obs.t_s, f"recovery: {why}"))
        self._resume = _LEG_OF_TASK.get(self.phase, self.phase)
        if it.recoveries > self.config.max_recoveries and it.outcome == "running":
            self._record_outcome(f"aborted: {why}, after {self.config.max_recoveries} "
                                 f"recoveries", obs)
        self.hold_reason = None
        self._enter("recover", obs)

    def _retreat_goals(self, obs: Observation) -> list[Pose2D]:
        """Where a recovery may go, nearest first: beside the belt's near edge (at the
        robot's x_B, within ``retreat_span_m`` of Start's), then Start."""
        belt, c = self.cars.belt, self.config
        start_x_b = belt.x_b_m(self.start_w.x, self.start_w.y)
        x_b = min(max(belt.x_b_m(obs.pose_w.x, obs.pose_w.y), start_x_b - c.retreat_span_m),
                  start_x_b + c.retreat_span_m)
        beside = belt.frame_w.transform(np.array([[x_b, -c.retreat_offset_m]]))[0]
        return [Pose2D(float(beside[0]), float(beside[1]), self.start_w.theta), self.start_w]

    def _after_recovery(self, obs: Observation) -> None:
        """Off the belt: take the interrupted leg up again if the car's time in the station
        still allows it, else give the task up."""
        self.current.events.append((obs.t_s, "recovered"))
        leg = self._resume if self.current.outcome == "running" else "to_start"
        if leg in ("to_a", "to_b"):
            self.phase = leg              # the work left is judged from the leg
            x_car = self.car_x_b_m(self.current.car, obs.p_b_m)
            if not self._car_can_be_served(obs, x_car, include_travel=True):
                task = "task" if leg == "to_a" else "Goal-B task"
                self._finish(f"aborted: after a recovery, the car would leave the station "
                             f"before the {task} ends", obs)
                return
        self._enter(leg, obs)
