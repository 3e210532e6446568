"""The executive on scripted events, with an ideal robot (it moves exactly as commanded).

A belt along +x_W (0 <= y <= 5) carries cars 4.5 x 1.8 m, 6 m apart; Start is at (0, -3)
facing the belt; Goal-A is 1.65 m beside the car's centre on the near side, Goal-B on the far
side. The harness integrates the commanded twist at 100 Hz and tells the executive the truth,
except where a test scripts otherwise (a belt stop, a stale belt speed, a lost pose, a person).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from navstack.executive import Executive, ExecutiveConfig, Observation
from navstack.geometry import Pose2D, point_polygon_distance_m
from navstack.map import CarLine
from navstack.planning.costmap import Costmap, CostmapConfig
from navstack.planning.navigator import Navigator, NavigatorConfig, Obstacles
from navstack.robot import ROB_AT_WORK_3
from navstack.surface import Belt, SpeedSchedule

DT = 0.01
LIMIT_NEAR_BLOCKING_X_B_M = 1.1    # m: limit_margin_m (1 m) + 0.4 m past where the robot is blocked
BELT = Belt(Pose2D(), 5.0, SpeedSchedule.constant(0.0789), -60.0, 60.0)
CARS = CarLine(BELT, 4.5, 1.8, 6.0, -1.0, 2.5)
START = Pose2D(0.0, -3.0, math.pi / 2)
GOAL_A = Pose2D(0.0, -1.65, math.pi / 2)
GOAL_B = Pose2D(0.0, 1.65, -math.pi / 2)


@dataclass
class Script:
    """What the world does: belt speed over time, and the scripted faults."""

    speed_m_s: Callable[[float], float] = lambda t: 0.0789
    stale: Callable[[float], bool] = lambda t: False
    sigma_m: Callable[[float], float] = lambda t: 0.005
    person_w: Callable[[float, Pose2D], object] = lambda t, pose: None   # (x, y) or None
    log: dict = field(default_factory=lambda: {"t": [], "phase": [], "hold": [], "dev": [],
                                               "pose": [], "mode": [], "person": []})


def make_executive(config: ExecutiveConfig | None = None, goal_b_every: int = 0,
                   planner: str = "astar", downstream_limit_x_b_m: float = math.inf
                   ) -> Executive:
    config = config or ExecutiveConfig()
    costmap_config = CostmapConfig(resolution_m=0.05)
    static = Costmap.covering((-8.0, -4.5), (8.0, 5.5), costmap_config)
    nav = NavigatorConfig(costmap=costmap_config)
    nav = replace(nav, planner=replace(nav.planner, global_planner=planner))
    navigator = Navigator(static, ROB_AT_WORK_3.footprint_r, nav, START.theta)
    return Executive(CARS, START, GOAL_A, GOAL_B, navigator, config, goal_b_every,
                     downstream_limit_x_b_m)


def run(executive: Executive, script: Script, duration_s: float) -> Script:
    pose, p_b, t = START, 0.0, 0.0
    for k in range(round(duration_s / DT)):
        speed = script.speed_m_s(t)
        cars = np.array([CARS.belt.frame_w.transform(_car_corners(CARS.car_pose_w(i, p_b)))
                         for i in range(-2, 4)])
        person = script.person_w(t, pose)
        points = np.zeros((0, 2)) if person is None else \
            np.asarray(person) + 0.25 * np.stack([np.cos(np.linspace(0, 6.2, 24)),
                                                  np.sin(np.linspace(0, 6.2, 24))], axis=1)
        footprint = pose.transform(ROB_AT_WORK_3.footprint_r)
        on_belt = bool(BELT.contains(footprint).any())
        obs = Observation(t, pose, script.sigma_m(t), p_b, speed, not script.stale(t),
                          (speed if BELT.contains(pose.position[None])[0] else 0.0, 0.0),
                          on_belt, Obstacles(cars, points) if k % 4 == 0 else None)
        twist = executive.step(obs).rotated(pose.theta)
        pose = Pose2D(pose.x + twist.vx * DT, pose.y + twist.vy * DT,
                      pose.theta + twist.omega * DT)
        if executive.phase == "task_a":
            goal = executive.goal_w(p_b)
            script.log["dev"].append(float(np.linalg.norm(goal.position - pose.position)))
        script.log["t"].append(t)
        script.log["pose"].append(pose)
        script.log["phase"].append(executive.phase)
        script.log["hold"].append(executive.hold_reason)
        script.log["mode"].append(executive.hold_mode)
        script.log["person"].append(person)
        p_b += speed * DT
        t += DT
    return script


def _car_corners(pose: Pose2D) -> np.ndarray:
    return pose.transform([[2.25, 0.9], [-2.25, 0.9], [-2.25, -0.9], [2.25, -0.9]])


def phases_in_order(script: Script) -> list[str]:
    seen: list[str] = []
    for phase in script.log["phase"]:
        if not seen or seen[-1] != phase:
            seen.append(phase)
    return seen


@pytest.fixture(scope="module")
def nominal():
    executive = make_executive()
    return executive, run(executive, Script(), 60.0)


def test_one_iteration_goes_start_goal_a_task_start(nominal):
    executive, script = nominal
    # car 0 is 1.5 m past the departure point at t = 0, and can still be served: go at once
    assert phases_in_order(script)[:4] == ["to_a", "task_a", "to_start", "wait"]
    first = executive.iterations[0]
    assert first.outcome == "completed"
    assert first.task_ended_s - first.task_started_s == pytest.approx(35.0, abs=0.02)
    assert 5.0 < first.navigation_time_s < 30.0


def test_station_keeping_relative_to_the_moving_car_is_below_a_centimetre(nominal):
    _, script = nominal
    deviation = np.array(script.log["dev"])
    assert len(deviation) > 3000
    assert deviation.mean() < 0.01
    assert deviation.max() < 0.03


def test_belt_stops_during_approach_and_task_the_task_still_completes():
    executive = make_executive()

    def speed(t: float) -> float:
        return 0.0 if 3.0 <= t < 9.0 or 25.0 <= t < 35.0 else 0.0789

    script = run(executive, Script(speed_m_s=speed), 70.0)
    first = executive.iterations[0]
    assert first.outcome == "completed"
    phase = np.array(script.log["phase"])
    t = np.array(script.log["t"])
    assert "to_a" in phase[(t >= 3.0) & (t < 9.0)]          # a stop during the approach
    assert "task_a" in phase[(t >= 25.0) & (t < 35.0)]      # and one during the task
    assert np.mean(script.log["dev"]) < 0.01


def test_a_person_in_the_way_is_kept_clear_of_and_the_task_completes():
    executive = make_executive()
    person = np.array([-0.6, -1.0])      # steps into the lane between Start and the belt

    script = run(executive, Script(person_w=lambda t, _: person if 1.0 <= t < 8.0 else None),
                 60.0)
    first = executive.iterations[0]
    assert first.outcome == "completed"
    t = np.array(script.log["t"])
    there = (t >= 1.0) & (t < 8.0)
    gaps = [point_polygon_distance_m(pose.transform(ROB_AT_WORK_3.footprint_r), person) - 0.25
            for pose in np.array(script.log["pose"], dtype=object)[there]]
    # a return the map does not explain gets 0.3 m more clearance than a wall
    assert min(gaps) > 0.3 - 0.05          # (less half a cell on each side of the grid)
    assert first.blocked >= 1 or min(gaps) < 1.0   # it either waited or went round close by


def test_stale_belt_speed_on_the_belt_stops_safely_and_recovers():
    executive = make_executive()
    script = run(executive, Script(stale=lambda t: 20.0 <= t < 23.0), 60.0)
    hold = np.array(script.log["hold"], dtype=object)
    t = np.array(script.log["t"])
    assert (hold[(t >= 20.05) & (t < 23.0)] == "safe_stop").all()
    assert (hold[t > 24.5] != "safe_stop").all()
    first = executive.iterations[0]
    assert first.safe_stops == 1 and first.outcome == "completed"


def test_lost_localization_stops_safely():
    executive = make_executive()
    script = run(executive, Script(sigma_m=lambda t: 0.2 if 4.0 <= t < 6.0 else 0.005), 8.0)
    hold = np.array(script.log["hold"], dtype=object)
    t = np.array(script.log["t"])
    assert (hold[(t >= 4.0) & (t < 6.0)] == "safe_stop").all()
    assert executive.iterations[0].safe_stops == 1


def test_a_car_that_would_leave_the_station_is_skipped_and_reported():
    config = ExecutiveConfig(station_exit_x_b_m=0.0)    # car 0 (x_B = -1) has 12 s left
    executive = make_executive(config)
    run(executive, Script(), 3.0)
    first = executive.iterations[0]
    assert first.outcome.startswith("skipped")
    assert first.navigation_time_s == 0.0


@pytest.mark.parametrize("planner", ["astar", "ompl"])
def test_goal_b_iteration_goes_round_the_car(planner):
    executive = make_executive(goal_b_every=1, planner=planner)
    script = run(executive, Script(), 110.0)
    order = phases_in_order(script)
    assert order[:6] == ["to_a", "task_a", "to_b", "task_b", "to_start", "wait"]
    assert executive.iterations[0].outcome == "completed"


# --------------------------------------------------------------------------- liveness


def riding_spells_s(script: Script) -> list[float]:
    """The durations (s) of the unbroken holds that rode the belt."""
    t = np.array(script.log["t"])
    on_belt = np.array([bool(BELT.contains(p.transform(ROB_AT_WORK_3.footprint_r)).any())
                        for p in script.log["pose"]])
    riding = (np.array(script.log["mode"], dtype=object) == "ride") & on_belt
    edges = np.flatnonzero(np.diff(np.concatenate([[0], riding.astype(int), [0]])))
    return [float(t[min(b, len(t) - 1)] - t[a])
            for a, b in zip(edges[::2], edges[1::2], strict=True)]


def person_at_goal_a_while_the_robot_is_on_the_belt(executive: Executive
                                                    ) -> Callable[[float, Pose2D], object]:
    """A person who steps onto Goal-A (riding the belt with the car) whenever the robot,
    on its way there, has come onto the belt, and leaves when it is off the belt."""
    def person_w(t: float, pose: Pose2D) -> np.ndarray | None:
        if executive.phase == "to_a" and pose.y > 0.0:
            return np.array([CARS.car_pose_w(executive.current.car, 0.0789 * t).x, 0.85])
        return None
    return person_w


def test_a_person_on_the_robots_path_on_the_belt_bounds_the_hold_and_aborts_with_a_reason():
    """Each time the robot comes onto the belt a person stands on Goal-A: it waits riding the
    belt for at most max_belt_hold_s, backs off to the static floor, tries again, and after
    max_recoveries gives the task up with a reason, back at Start; never past the limit."""
    config = ExecutiveConfig(max_belt_hold_s=5.0, max_recoveries=2)
    executive = make_executive(config, downstream_limit_x_b_m=7.5)
    script = run(executive, Script(person_w=person_at_goal_a_while_the_robot_is_on_the_belt(
        executive)), 120.0)
    first = executive.iterations[0]
    spells = riding_spells_s(script)
    assert len(spells) >= 3 and max(spells) <= config.max_belt_hold_s + 1e-6
    assert first.recoveries == config.max_recoveries + 1
    assert first.outcome.startswith("aborted: blocked for 5.0 s on the belt, after 2 ")
    reasons = [e for _, e in first.events if e.startswith("recovery: ")]
    assert len(reasons) == first.recoveries
    assert max(p.x for p in script.log["pose"]) < 7.5 - config.limit_margin_m
    assert script.log["phase"][-1] == "wait"          # back at Start, the run goes on


def test_a_hold_near_the_downstream_limit_recovers_before_it():
    """With the limit just downstream of where the robot is blocked, a robot riding the belt
    recovers as soon as its centre is within limit_margin_m of it, before max_belt_hold_s,
    and its footprint never passes the limit."""
    config = ExecutiveConfig(max_belt_hold_s=10.0)
    limit = LIMIT_NEAR_BLOCKING_X_B_M
    executive = make_executive(config, downstream_limit_x_b_m=limit)
    script = run(executive, Script(person_w=person_at_goal_a_while_the_robot_is_on_the_belt(
        executive)), 60.0)
    first = executive.iterations[0]
    fronts = [float(p.transform(ROB_AT_WORK_3.footprint_r)[:, 0].max())
              for p in script.log["pose"]]
    assert max(fronts) < limit
    # the centre stops within the margin's braking part (margin less half the diagonal)
    half_diagonal_m = 0.5 * math.hypot(1.03, 0.57)
    assert max(p.x for p in script.log["pose"]) <= limit - half_diagonal_m
    assert "recovery: near the station's downstream limit" in [e for _, e in first.events]
    assert max(riding_spells_s(script)) < 0.6 * config.max_belt_hold_s
    assert first.outcome.startswith("aborted: ")
