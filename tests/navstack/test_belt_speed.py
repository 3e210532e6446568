"""Belt speed estimator on the simulated encoder stream: smoothing, stop/start, losses, order."""

import itertools
import math

import numpy as np
import pytest

from hrc.world.belt_encoder import BeltEncoderConfig, BeltEncoderLink
from navstack.errors import ConfigError
from navstack.sensing.belt_speed import (
    BeltSpeedEstimator,
    BeltSpeedEstimatorConfig,
    _joseph_update,
    _predict_covariance,
)
from navstack.sensing.messages import BeltSpeedMessage
from navstack.surface import SpeedSchedule

BELT_SPEED = 0.0789          # m/s, factory belt (DESIGN.md section 3)
THRESHOLD = 0.010            # m/s: the belt counts as running above this
STOP_AT, RESTART_AT = 5.0, 10.0


def _simulate(schedule, duration_s, encoder=None, seed=0, poll_hz=100.0, feed=None):
    """Run link + estimator: list of (t, true speed, estimate, newest stamp received)."""
    link = BeltEncoderLink(encoder or BeltEncoderConfig(), schedule, np.random.default_rng(seed))
    estimator = BeltSpeedEstimator()
    rows, newest = [], -math.inf
    for i in range(round(duration_s * poll_hz) + 1):
        t = i / poll_hz
        for msg in (feed or (lambda m: m))(link.poll(t)):
            newest = max(newest, msg.stamp_s)
            estimator.update(msg)
        rows.append((t, schedule.speed_at(t), estimator.estimate(t), newest))
    return rows, estimator


def _crossing(t0, v0, t1, v1, level=THRESHOLD):
    """When a linear ramp from (t0, v0) to (t1, v1) passes ``level``."""
    return t0 + (t1 - t0) * (level - v0) / (v1 - v0)


def _first(rows, after_s, predicate):
    return next(t for t, _, est, _ in rows if t >= after_s and predicate(est))


def _rms_mm_s(rows, t_from, t_to):
    err = [est.speed_m_s - v for t, v, est, _ in rows if t_from <= t < t_to]
    return 1e3 * math.sqrt(np.mean(np.square(err)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_steady_belt_rms_error_below_2_mm_s(seed):
    rows, estimator = _simulate(SpeedSchedule.constant(BELT_SPEED), 10.0, seed=seed)
    rms = _rms_mm_s(rows, 1.0, 10.0)
    assert rms <= 2.0
    assert rms < 0.7 * 1.7                         # clearly smoother than the raw samples
    assert all(est.running and est.fresh for t, _, est, _ in rows if t >= 0.1)
    assert estimator.changes_detected == 0        # no false stop/start alarm


@pytest.mark.parametrize("seed, poll_hz", [(0, 100.0), (1, 100.0), (2, 200.0), (3, 30.0)])
def test_stop_and_start_detected_within_0_3_s(seed, poll_hz):
    schedule = SpeedSchedule.stop_and_restart(BELT_SPEED, STOP_AT, RESTART_AT,
                                              stop_ramp_s=0.5, start_ramp_s=3.0)
    rows, _ = _simulate(schedule, 14.0, seed=seed, poll_hz=poll_hz)
    stop_cross = _crossing(STOP_AT, BELT_SPEED, STOP_AT + 0.5, 0.0)
    start_cross = _crossing(RESTART_AT, 0.0, RESTART_AT + 3.0, BELT_SPEED)
    stopped_at = _first(rows, 1.0, lambda e: not e.running)
    stop_delay = stopped_at - stop_cross
    start_delay = _first(rows, stopped_at, lambda e: e.running) - start_cross
    assert -0.05 <= stop_delay <= 0.3
    assert -0.05 <= start_delay <= 0.3
    running = [est.running for t, _, est, _ in rows if t >= 0.5]   # after the first sample
    flips = sum(a != b for a, b in itertools.pairwise(running))
    assert flips == 2                              # one stop, one start: no chatter


def test_follows_the_3_s_start_ramp_without_large_lag():
    schedule = SpeedSchedule.stop_and_restart(BELT_SPEED, STOP_AT, RESTART_AT)
    for seed in range(3):
        rows, _ = _simulate(schedule, 14.0, seed=seed)
        ramp = [(est.speed_m_s - v) for t, v, est, _ in rows if RESTART_AT + 0.5 <= t < 13.0]
        assert abs(np.mean(ramp)) < 0.001          # lag of a 26 mm/s^2 ramp: < 1 mm/s on average
        assert np.max(np.abs(ramp)) < 0.006
        assert _rms_mm_s(rows, 5.6, RESTART_AT) < 2.0   # standing: about zero, no overshoot


def test_lossy_link_with_outage_stays_honest_and_recovers():
    """20 % loss and a 2 s outage during which the belt stops."""
    outage_start, outage_s = STOP_AT - 0.5, 2.0
    encoder = BeltEncoderConfig(packet_loss=0.2, outage_start_s=outage_start, outage_s=outage_s)
    schedule = SpeedSchedule.stop_and_restart(BELT_SPEED, STOP_AT, 12.0)
    config = BeltSpeedEstimatorConfig()
    for seed in range(3):
        rows, _ = _simulate(schedule, 12.0, encoder=encoder, seed=seed)
        stale_fresh = sum(est.fresh and t - newest > config.stale_after_s
                          for t, _, est, newest in rows)
        assert stale_fresh == 0
        assert sum(not est.fresh for _, _, est, _ in rows) > 150   # the outage is seen
        blind = [est for t, _, est, _ in rows if outage_start + 0.1 <= t < outage_start + 2.0]
        sigmas = np.array([est.sigma_m_s for est in blind])
        assert len({est.stamp_s for est in blind}) == 1
        assert np.all(np.diff(sigmas) > 0) and sigmas[-1] > max(0.01, 3 * sigmas[0])
        assert all(est.speed_m_s == blind[0].speed_m_s for est in blind[10:])   # held
        outage_end = outage_start + outage_s
        recovered = _first_recovery(rows, outage_end)
        assert recovered - outage_end <= 0.5


def _first_recovery(rows, after_s, tolerance_m_s=0.005, hold_s=1.0):
    """First time after ``after_s`` at which the estimate is fresh and, from then on for
    ``hold_s``, right about running and within ``tolerance_m_s`` of the truth (a later gap
    from lost packets may make it stale again: the held value must still be right)."""
    after = [(t, est, est.running == (v > THRESHOLD) and abs(est.speed_m_s - v) <= tolerance_m_s)
             for t, v, est, _ in rows if t >= after_s]
    for i, (t, est, _) in enumerate(after):
        if est.fresh and all(ok for t2, _, ok in after[i:] if t2 < t + hold_s):
            return t
    return math.inf


def test_reordered_and_duplicated_packets_keep_stamps_monotone():
    encoder = BeltEncoderConfig(jitter_s=0.05)              # many packets overtaken
    replay = []

    def duplicate_and_replay(messages):
        out = [m for msg in messages for m in (msg, msg)]  # each twice
        out += replay[-3:]                                 # and some old ones again
        replay.extend(messages)
        return out

    schedule = SpeedSchedule.stop_and_restart(BELT_SPEED, STOP_AT, RESTART_AT)
    rows, estimator = _simulate(schedule, 14.0, encoder=encoder, feed=duplicate_and_replay)
    stamps = np.array([est.stamp_s for _, _, est, _ in rows if est.stamp_s > -math.inf])
    assert np.all(np.diff(stamps) >= 0)
    assert estimator.rejected > estimator.accepted          # the duplicates and replays
    assert estimator.accepted > 0.6 * 14.0 * 30             # overtaken packets are dropped
    assert _rms_mm_s(rows, 1.0, STOP_AT) <= 2.0


def test_sigma_grows_and_speed_is_held_without_data():
    estimator = BeltSpeedEstimator()
    rng = np.random.default_rng(3)
    for k in range(60):
        estimator.update(BeltSpeedMessage(k / 30, BELT_SPEED + 0.0017 * rng.standard_normal(), k))
    last = 59 / 30
    ages = np.linspace(0.0, 3.0, 61)
    estimates = [estimator.estimate(last + age) for age in ages]
    sigmas = np.array([e.sigma_m_s for e in estimates])
    assert np.all(np.diff(sigmas) > 0)
    assert sigmas[0] < 0.001 and sigmas[-1] > 0.01
    assert all(e.fresh == (e.age_s <= 0.2) for e in estimates)
    assert len({e.speed_m_s for e in estimates if e.age_s >= 0.1}) == 1
    assert abs(estimates[-1].speed_m_s - BELT_SPEED) < 0.002


def test_duplicate_and_older_messages_are_dropped():
    estimator = BeltSpeedEstimator()
    assert estimator.update(BeltSpeedMessage(1.0, 0.08, 30))
    assert not estimator.update(BeltSpeedMessage(1.0, 0.5, 30))
    assert not estimator.update(BeltSpeedMessage(0.9, 0.5, 27))
    assert not estimator.update(BeltSpeedMessage(1.1, math.nan, 33))
    est = estimator.estimate(1.05)
    assert est.stamp_s == 1.0 and est.speed_m_s == pytest.approx(0.08)
    assert estimator.rejected == 3


def test_before_any_data():
    est = BeltSpeedEstimator().estimate(0.0)
    assert not est.fresh and not est.running and est.speed_m_s == 0.0
    assert est.sigma_m_s == pytest.approx(0.2)


def test_config_rejects_inverted_hysteresis():
    with pytest.raises(ConfigError, match="running_off_m_s"):
        BeltSpeedEstimatorConfig(running_on_m_s=0.005, running_off_m_s=0.008)


def test_covariance_steps_are_the_matrix_equations():
    """The filter's covariance, written out entry by entry, against the matrix forms
    F P F^T + Q and (I - K H) P (I - K H)^T + r K K^T."""
    rng = np.random.default_rng(3)
    for _ in range(100):
        a = rng.normal(size=(2, 2))
        p = a @ a.T * 1e-4
        dt, q_j, r = rng.uniform(0.01, 0.2), 1e-4, 0.0017**2
        f = np.array([[1.0, dt], [0.0, 1.0]])
        q = q_j * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        predicted = np.reshape(_predict_covariance(tuple(p.ravel()), q_j, dt), (2, 2))
        assert predicted == pytest.approx(f @ p @ f.T + q, rel=1e-12, abs=1e-18)
        k = p[:, 0] / (p[0, 0] + r)
        i_kh = np.eye(2) - np.outer(k, [1.0, 0.0])
        updated = np.reshape(_joseph_update(tuple(p.ravel()), k[0], k[1], r), (2, 2))
        assert updated == pytest.approx(i_kh @ p @ i_kh.T + r * np.outer(k, k), rel=1e-9,
                                        abs=1e-18)
