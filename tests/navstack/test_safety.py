"""Speed and separation monitoring: S_p against hand computations, the stop at the crossing
of S_p and not before, the braking ramp, hysteresis, counting and durations, and the cases
that must never stop the robot."""

import math

import numpy as np
import pytest

from navstack.geometry import Pose2D, Twist2D
from navstack.robot import ROB_AT_WORK_3
from navstack.safety import (
    SafetyConfig,
    SafetyError,
    SafetyMonitor,
    SafetyState,
    protective_distance,
)

FOOTPRINT = ROB_AT_WORK_3.footprint_r            # 1.03 x 0.57 m: front at x_R = 0.515
CONFIG = SafetyConfig()                          # 1.6 m/s, 0.1 s, 1 m/s^2, C 0.87, Z 0.24
DT = 0.01                                        # a 100 Hz control cycle
STILL = Twist2D()
# a stationary robot: S_p = v_h T_r + C + Z_d + Z_r = 1.6 * 0.1 + 0.87 + 0.15 + 0.09
S_P_STANDING = 1.27


def _monitor(**changes) -> SafetyMonitor:
    return SafetyMonitor(FOOTPRINT, SafetyConfig(**changes))


def _person_at(separation_m: float) -> tuple[float, float]:
    """Her centre on the robot's x axis (robot at W's origin, heading 0) at a separation."""
    return (0.515 + 0.25 + separation_m, 0.0)


# --------------------------------------------------------------------------- S_p by hand


def test_the_defaults_and_a_stationary_robot_s_distance():
    assert (CONFIG.human_speed, CONFIG.human_speed_m_s, CONFIG.reaction_time_s,
            CONFIG.brake_decel_m_s2, CONFIG.intrusion_m, CONFIG.person_uncertainty_m,
            CONFIG.robot_uncertainty_m) == ("fixed", 1.6, 0.1, 1.0, 0.87, 0.15, 0.09)
    separation, terms = SafetyMonitor(FOOTPRINT).assess(Pose2D(), STILL, (3.0, 0.0))
    assert separation == pytest.approx(3.0 - 0.515 - 0.25)
    assert terms.total_m == pytest.approx(S_P_STANDING)
    assert (terms.robot_speed_m_s, terms.stopping_time_s, terms.robot_stopping_m) == (0, 0, 0)


def test_a_robot_driving_at_her_against_a_hand_computation():
    # v_r = 0.5 m/s, T_s = 0.5 / 1 = 0.5 s: S_h = 1.6 (0.1 + 0.5) = 0.96, S_r = 0.5 * 0.1
    # = 0.05, B = 0.5 * 0.5 / 2 = 0.125 = 0.5^2 / (2 * 1), C = 0.87, Z = 0.24: S_p = 2.245
    monitor = SafetyMonitor(FOOTPRINT)
    for pose, twist, person in ((Pose2D(), Twist2D(0.5, 0.0), (3.0, 0.0)),
                                (Pose2D(1.0, 2.0, math.pi / 2), Twist2D(0.0, 0.5), (1.0, 5.0))):
        separation, terms = monitor.assess(pose, twist, person)
        assert separation == pytest.approx(2.235)
        assert (terms.human_m, terms.robot_reaction_m, terms.robot_stopping_m,
                terms.intrusion_m, terms.uncertainty_m) == pytest.approx(
            (0.96, 0.05, 0.125, 0.87, 0.24))
        assert terms.stopping_time_s == pytest.approx(0.5)
        assert terms.total_m == pytest.approx(2.245)


def test_an_oblique_approach_and_a_turn_on_the_spot_by_hand():
    monitor = SafetyMonitor(FOOTPRINT)
    # off the front-left corner (0.515, 0.285), 1 m away along (0.6, 0.8): v_r = 0.5 * 0.6
    # = 0.3, T_s = 0.5 s: S_h = 0.96, S_r = 0.03, B = 0.3 * 0.5 / 2 = 0.075: S_p = 2.175
    separation, terms = monitor.assess(Pose2D(), Twist2D(0.5, 0.0), (1.115, 1.085))
    assert separation == pytest.approx(0.75)
    assert terms.robot_speed_m_s == pytest.approx(0.3)
    assert terms.total_m == pytest.approx(0.96 + 0.03 + 0.075 + 0.87 + 0.24)
    # turning at 0.5 rad/s on the spot, she 1 m ahead: the front moves sideways (v_r = 0) but
    # the base needs T_s = 0.5 rho / a = 0.2943 s (rho = |(0.515, 0.285)| = 0.5886 m) to stop:
    # S_p = 1.6 (0.1 + 0.2943) + 0.87 + 0.24 = 1.7409
    separation, terms = monitor.assess(Pose2D(1.0, 2.0, 0.0), Twist2D(0.0, 0.0, 0.5),
                                       (2.765, 2.0))
    assert separation == pytest.approx(1.0)
    assert terms.robot_speed_m_s == pytest.approx(0.0, abs=1e-12)
    assert terms.stopping_time_s == pytest.approx(0.5 * math.hypot(0.515, 0.285))
    assert terms.total_m == pytest.approx(1.7409, abs=5e-5)


def test_her_measured_speed_replaces_1_6_m_s_only_when_allowed_and_known():
    person = (3.0, 0.0)
    measured = SafetyMonitor(FOOTPRINT, SafetyConfig(human_speed="measured"))
    fixed = SafetyMonitor(FOOTPRINT)
    assert measured.assess(Pose2D(), STILL, person, (-1.0, 0.5))[1].human_m == \
        pytest.approx(1.0 * 0.1)                       # her speed towards the robot: 1 m/s
    assert measured.assess(Pose2D(), STILL, person, (1.0, 0.0))[1].human_m == 0.0   # away
    assert measured.assess(Pose2D(), STILL, person)[1].human_m == pytest.approx(0.16)
    assert fixed.assess(Pose2D(), STILL, person, (1.0, 0.0))[1].human_m == pytest.approx(0.16)
    assert protective_distance(CONFIG, 1.6, 0.0, 0.0).total_m == pytest.approx(S_P_STANDING)


def test_inside_the_footprint_the_separation_is_zero():
    separation, terms = SafetyMonitor(FOOTPRINT).assess(Pose2D(), Twist2D(0.3, 0.4),
                                                        (0.2, 0.1))
    assert separation == 0.0 and terms.robot_speed_m_s == pytest.approx(0.5)


# --------------------------------------------------------------------------- the stop


def test_the_stop_fires_when_she_crosses_s_p_and_not_before():
    monitor = SafetyMonitor(FOOTPRINT)
    speed = 1.0                                            # she walks at the robot, 1 cm/cycle
    separations = []
    for k in range(400):
        command = monitor.step(k * DT, Pose2D(), STILL, (5.0 - speed * k * DT, 0.0))
        if command.state is not SafetyState.RUNNING:
            break
        separations.append(command.separation_m)
    assert command.stop_started and monitor.stop_count == 1
    assert command.protective_m == pytest.approx(S_P_STANDING)
    assert min(separations) > S_P_STANDING                 # not before
    assert S_P_STANDING - speed * DT < command.separation_m <= S_P_STANDING
    assert command.state is SafetyState.STOPPED            # it stands: nothing to brake
    assert command.limit(Twist2D(0.3, 0.0, 0.2)) == Twist2D(0.0, 0.0, 0.0)


def test_a_driving_robot_brakes_at_a_brake_and_stops_short_of_her():
    monitor = SafetyMonitor(FOOTPRINT)
    pose, wanted, person = Pose2D(), Twist2D(0.5, 0.0), (6.0, 0.0)
    twist_w, limits, states, entry = wanted, [], [], None
    for k in range(800):                                   # S reaches S_p after ~6 s
        t = k * DT
        command = monitor.step(t, pose, twist_w, person)
        if command.stop_started:
            entry = (t, command.separation_m, command.protective_m)
        twist_w = command.limit(wanted)                   # heading 0: R and W agree
        pose = pose.advanced(twist_w, DT)
        if entry is not None:
            limits.append(command.speed_limit_m_s)
            states.append(command.state)
    t0, separation0, protective0 = entry
    assert protective0 == pytest.approx(2.245)
    assert t0 == pytest.approx((6.0 - 0.765 - 2.245) / 0.5, abs=DT)  # 2.99 m driven at 0.5
    assert protective0 - 0.5 * DT < separation0 <= protective0        # within a cycle's travel
    np.testing.assert_allclose(limits[:50], 0.5 - 1.0 * DT * np.arange(50), atol=1e-9)
    assert states[:50] == [SafetyState.STOPPING] * 50                 # 0.5 s to standstill
    assert set(states[50:]) == {SafetyState.STOPPED} and monitor.stop_count == 1
    braked_m = separation0 - monitor.assess(pose, STILL, person)[0]
    assert braked_m == pytest.approx(0.5 ** 2 / 2.0, abs=0.5 * DT)   # B = v^2 / (2 a)


def test_she_standing_at_s_p_does_not_make_it_chatter():
    rng = np.random.default_rng(0)
    monitor = SafetyMonitor(FOOTPRINT)
    states, replans, t = [], 0, 0.0
    plan = [(3.0, 1.0), (S_P_STANDING - 0.01, 10.0),        # in, then stand at S_p
            (S_P_STANDING + 0.1, 10.0)]                     # and at S_p + h / 2
    for separation, duration in plan:
        for _ in range(round(duration / DT)):
            jitter = 0.02 * rng.standard_normal()           # a tracker's 2 cm
            command = monitor.step(t, Pose2D(), STILL, _person_at(separation + jitter))
            states.append(command.state)
            replans += command.replan
            t += DT
    assert monitor.stop_count == 1 and replans == 0
    assert states[round(1.0 / DT) + 5:] == [SafetyState.STOPPED] * (len(states) - 105)
    for _ in range(round(3.0 / DT)):                        # she leaves at 0.5 m/s
        separation = S_P_STANDING + 0.1 + 0.5 * (t - 21.0)
        command = monitor.step(t, Pose2D(), STILL, _person_at(separation))
        replans += command.replan
        if command.replan:
            # clear beyond S_p + h = 1.47 m from t = 21.2 s, resumed 1 s later
            assert t == pytest.approx(22.2, abs=1.5 * DT)
        t += DT
    assert replans == 1 and command.state is SafetyState.RUNNING and monitor.stop_count == 1
    chattering = _monitor(hysteresis_m=0.0, resume_after_s=0.0)
    for k in range(1000):                                   # the same jitter, no hysteresis
        chattering.step(k * DT, Pose2D(), STILL,
                        _person_at(S_P_STANDING + 0.02 * rng.standard_normal()))
    assert chattering.stop_count > 100


def test_stops_are_counted_once_per_entry_and_their_durations_add_up():
    monitor = SafetyMonitor(FOOTPRINT)                      # resume after 1 s clear
    script = [(3.0, 1.0), (1.0, 2.0), (3.0, 3.0), (1.0, 0.5), (3.0, 2.0)]   # (S m, for s)
    k, started, replanned = 0, [], []
    for separation, duration in script:
        for _ in range(round(duration / DT)):
            command = monitor.step(k / 100, Pose2D(), STILL, _person_at(separation))
            if command.stop_started:
                started.append(k / 100)
            if command.replan:
                replanned.append(k / 100)
            k += 1
    assert monitor.stop_count == 2
    assert started == [1.0, 6.0] and replanned == [4.0, 7.5]
    assert [(s.t_start_s, s.t_end_s) for s in monitor.stops] == [(1.0, 4.0), (6.0, 7.5)]
    assert [s.separation_m for s in monitor.stops] == pytest.approx([1.0, 1.0])
    assert monitor.stopped_s == pytest.approx(3.0 + 1.5)


def test_an_ongoing_stop_counts_up_to_the_last_cycle():
    monitor = SafetyMonitor(FOOTPRINT)
    for k in range(300):
        monitor.step(k / 100, Pose2D(), STILL, _person_at(3.0 if k < 100 else 0.5))
    assert monitor.stops[0].t_end_s == math.inf and monitor.stopped_s == pytest.approx(1.99)
    with pytest.raises(SafetyError, match="t_s: expected >= the last cycle's"):
        monitor.step(1.0, Pose2D(), STILL, None)


# --------------------------------------------------------------------------- never stops


@pytest.mark.parametrize("human_speed", ["fixed", "measured"])
def test_a_stationary_robot_and_a_person_walking_away_never_stop(human_speed):
    monitor = _monitor(human_speed=human_speed)
    start = S_P_STANDING + 0.05 if human_speed == "fixed" else 1.12   # C + Z = 1.11 m
    for k in range(500):
        command = monitor.step(k * DT, Pose2D(), STILL, _person_at(start + 1.3 * k * DT),
                               (1.3, 0.0))
        assert command.state is SafetyState.RUNNING and command.speed_limit_m_s == math.inf
    assert monitor.stop_count == 0 and monitor.stopped_s == 0.0
    # the same start with the fixed 1.6 m/s (she might turn round) is a stop at once
    assert _monitor().step(0.0, Pose2D(), STILL, _person_at(1.12)).stop_started


def test_no_person_never_stops_and_running_leaves_the_twist_alone():
    monitor = SafetyMonitor(FOOTPRINT)
    twist = Twist2D(0.4, -0.2, 0.3)
    for k in range(100):
        command = monitor.step(k * DT, Pose2D(), twist, None)
        assert command.state is SafetyState.RUNNING and command.limit(twist) is twist
    assert command.separation_m == math.inf and math.isnan(command.protective_m)


def test_the_limit_scales_the_whole_twist_to_the_speed_bound():
    monitor = SafetyMonitor(FOOTPRINT)
    monitor.step(0.0, Pose2D(), Twist2D(0.6, 0.0, 0.0), _person_at(0.5))
    command = monitor.step(0.2, Pose2D(), Twist2D(0.4, 0.0, 0.0), _person_at(0.5))
    assert command.state is SafetyState.STOPPING
    assert command.speed_limit_m_s == pytest.approx(0.4)             # 0.6 - 1.0 * 0.2
    rho = math.hypot(0.515, 0.285)
    limited = command.limit(Twist2D(0.3, 0.4, 1.0))                  # bound 0.5 + rho
    scale = 0.4 / (0.5 + rho)
    assert (limited.vx, limited.vy, limited.omega) == pytest.approx(
        (0.3 * scale, 0.4 * scale, scale))
    assert command.limit(Twist2D(0.1, 0.0, 0.0)) == Twist2D(0.1, 0.0, 0.0)   # within it
