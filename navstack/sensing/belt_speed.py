"""Belt speed from the off-board encoder stream: a Kalman filter with a change detector.

The belt speed reaches the robot from a wheel encoder riding on the belt, over a wireless link at
30 Hz (Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines", IEEE RAM 2018,
"Sensing the Assembly Line"). On the factory line it runs at 78.9 mm/s (sigma 1.7 mm/s),
stays below 200 mm/s, stops now and then, and ramps from off to on in about 3 s. The estimator
must smooth the running noise yet see a stop or a start within a fraction of a second.

Timestamp filter: a message is used only if its stamp is newer than the newest one used, so
duplicates and packets overtaken on the link are dropped and the estimate never goes back
in time.

Filter: state x = [v, a] (speed m/s, acceleration m/s^2), constant acceleration driven by white
jerk of spectral density q_j; between accepted stamps dt apart::

    x^- = F x,   F = [[1, dt], [0, 1]]
    P^- = F P F^T + q_j [[dt^3/3, dt^2/2], [dt^2/2, dt]]
    nu  = z - v^-,   S = P^-_vv + r,   r = meas_noise^2
    K   = P^- H^T / S,   x = x^- + K nu,   P = (I - K H) P^- (I - K H)^T + r K K^T

Change detector (innovation test): when ``|nu| / sqrt(S) > change_gate_sigma`` on
``change_count`` consecutive samples of the same sign, the belt is starting or stopping and the
constant-acceleration prior is wrong; the covariance is inflated before the update,
``P_vv += nu^2``, ``P_aa = max(P_aa, sigma_a^2)``, so the filter jumps to the data and
re-learns the acceleration from the next samples. A stopping belt stops, it does not reverse
(a belt may run either way, but only from standstill): a prediction that would carry the speed
through zero stops at zero with a = 0, and a step that ends at or across zero with the
acceleration still pushing away from it drops the acceleration (a = 0). After a gap longer
than ``stale_after_s`` the filter restarts from the next sample: ``x = [z, 0]``,
``P = diag(r, sigma_a^2)``, sigma_a the 1-sigma of an unknown acceleration.
The acceleration state is bounded by ``max_accel``.

Estimate at time t, from the newest sample at stamp t_k (age = t - t_k, h = min(age, max
extrapolation))::

    v(t)       = v + a h                 (clamped at 0: the extrapolation never reverses the belt)
    sigma^2(t) = [1 h] P [1 h]^T + q_j h^3 / 3 + q_hold (age - h)

so the uncertainty keeps growing while no data arrives and the last speed is held.
``fresh`` is ``age <= stale_after_s``. ``running`` is a hysteresis on the filtered |v| at the
newest stamp: on above ``running_on_m_s``, off below ``running_off_m_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.sensing.messages import BeltSpeedMessage


@dataclass(frozen=True)
class BeltSpeedEstimatorConfig(StrictConfig):
    meas_noise_m_s: float = param(0.0017, gt=0.0, le=0.1, unit="m/s",  # > the 0.08 m/s belt
                                  doc="1-sigma noise of one encoder sample (with quantisation)")
    jerk_psd_m2_s5: float = param(1e-4, gt=0.0, le=1.0, unit="m^2/s^5",  # 1e4x: no filtering
                                  doc="white-jerk spectral density q_j of the filter")
    change_gate_sigma: float = param(3.0, gt=0.0, le=20.0,  # a 20-sigma gate never fires
                                     doc="innovation gate of the change detector")
    change_count: int = param(2, ge=1, le=100,
                              doc="consecutive same-sign gate violations that mean a change")
    max_accel_m_s2: float = param(0.5, gt=0.0, le=10.0, unit="m/s^2",  # ~1 g: no belt does
                                  doc="largest belt acceleration (bounds the state)")
    accel_sigma_m_s2: float = param(0.15, gt=0.0, le=10.0, unit="m/s^2",  # ~1 g
                                    doc="1-sigma of an unknown acceleration (restart, change)")
    max_extrapolation_s: float = param(0.1, ge=0.0, le=10.0, unit="s",  # 300 samples at 30 Hz
                                       doc="horizon over which the acceleration is extrapolated")
    hold_psd_m2_s3: float = param(1e-4, ge=0.0, le=1.0, unit="m^2/s^3",  # 1e4x: no memory
                                  doc="speed random walk q_hold beyond the extrapolation horizon")
    stale_after_s: float = param(0.2, gt=0.0, le=10.0, unit="s",  # 300 samples at 30 Hz
                                 doc="newest sample older than this: not fresh; longer gap: reset")
    # the belt runs below 0.2 m/s: a higher threshold never sees it run
    running_on_m_s: float = param(0.010, gt=0.0, le=0.2, unit="m/s", doc="|v| above this: running")
    running_off_m_s: float = param(0.007, gt=0.0, le=0.2, unit="m/s",
                                   doc="|v| below this: stopped")
    prior_sigma_m_s: float = param(0.2, gt=0.0, le=1.0, unit="m/s",  # 5x the belt's top speed
                                   doc="1-sigma uncertainty before any sample (belt < 200 mm/s)")

    def validate(self) -> None:
        if self.running_off_m_s > self.running_on_m_s:
            raise ConfigError("running_off_m_s: expected <= running_on_m_s "
                              f"({self.running_on_m_s:g}), got {self.running_off_m_s:g}")


@dataclass(frozen=True)
class BeltSpeedEstimate:
    """The belt speed as the robot believes it at a given time."""

    speed_m_s: float        # signed speed along the direction of travel
    sigma_m_s: float        # 1-sigma uncertainty of speed_m_s
    accel_m_s2: float       # estimated acceleration at stamp_s
    stamp_s: float          # stamp of the newest sample used (-inf: none yet)
    age_s: float            # query time minus stamp_s
    fresh: bool             # age_s <= stale_after_s
    running: bool           # belt judged moving


Covariance = tuple[float, float, float, float]     # 2 x 2 matrix (p_vv, p_va, p_av, p_aa)


def _predict_covariance(p: Covariance, q_j: float, dt_s: float) -> Covariance:
    """``F P F^T + q_j [[dt^3/3, dt^2/2], [dt^2/2, dt]]`` with F = [[1, dt], [0, 1]], written
    out entry by entry (plain floats: it runs for every encoder sample)."""
    p_vv, p_va, p_av, p_aa = p
    fp_vv, fp_va = p_vv + dt_s * p_av, p_va + dt_s * p_aa          # F P (second row: P's)
    half_dt2 = dt_s**2 / 2.0
    return (fp_vv + fp_va * dt_s + q_j * (dt_s**3 / 3.0), fp_va + q_j * half_dt2,
            p_av + p_aa * dt_s + q_j * half_dt2, p_aa + q_j * dt_s)


def _joseph_update(p: Covariance, k_v: float, k_a: float, r: float) -> Covariance:
    """``(I - K H) P (I - K H)^T + r K K^T`` with H = [1, 0], K = [k_v, k_a], entry by entry."""
    p_vv, p_va, p_av, p_aa = p
    a_vv = 1.0 - k_v                                                 # A = I - K H
    ap_vv, ap_va = a_vv * p_vv, a_vv * p_va                          # A P
    ap_av, ap_aa = p_av - k_a * p_vv, p_aa - k_a * p_va
    return (ap_vv * a_vv + r * (k_v * k_v), ap_vv * -k_a + ap_va + r * (k_v * k_a),
            ap_av * a_vv + r * (k_a * k_v), ap_av * -k_a + ap_aa + r * (k_a * k_a))


def extrapolate_speed(speed_m_s: float, accel_m_s2: float, horizon_s: float) -> float:
    """``v + a h``, but never through zero (a stopping belt stops; it does not reverse)."""
    predicted = speed_m_s + accel_m_s2 * horizon_s
    return 0.0 if predicted * speed_m_s < 0.0 else predicted


class BeltSpeedEstimator:
    """Filters the belt encoder stream; query the belief with :meth:`estimate`."""

    def __init__(self, config: BeltSpeedEstimatorConfig | None = None) -> None:
        self.config = config or BeltSpeedEstimatorConfig()
        self._v, self._a = 0.0, 0.0    # state x = [v, a]
        self._P: Covariance = (self.config.prior_sigma_m_s**2, 0.0, 0.0,
                               self.config.accel_sigma_m_s2**2)
        self._estimate: tuple[float, BeltSpeedEstimate] | None = None   # (t_s, estimate(t_s))
        self._stamp_s = -math.inf
        self._running = False
        self._violations = 0            # signed count of consecutive gate violations
        self.accepted = 0
        self.rejected = 0               # duplicates, out-of-order and non-finite samples
        self.changes_detected = 0

    def update(self, msg: BeltSpeedMessage) -> bool:
        """Use one received sample; False if dropped (not newer than the newest one used)."""
        if not (msg.stamp_s > self._stamp_s and math.isfinite(msg.speed_m_s)):
            self.rejected += 1
            return False
        dt = msg.stamp_s - self._stamp_s
        if dt > self.config.stale_after_s:
            self._restart(msg.speed_m_s)
        else:
            v_before = self._v
            self._predict(dt)
            self._correct(msg.speed_m_s)
            self._stop_at_zero(v_before)
        self._stamp_s = msg.stamp_s
        self._running = self._judge_running(abs(self._v))
        self._estimate = None
        self.accepted += 1
        return True

    def _restart(self, z_m_s: float) -> None:
        c = self.config
        self._v, self._a = float(z_m_s), 0.0
        self._P = (c.meas_noise_m_s**2, 0.0, 0.0, c.accel_sigma_m_s2**2)
        self._violations = 0

    def _predict(self, dt_s: float) -> None:
        v, a = self._v, self._a
        v_next = extrapolate_speed(v, a, dt_s)
        self._v, self._a = v_next, a if v_next != 0.0 or v == 0.0 else 0.0
        self._P = _predict_covariance(self._P, self.config.jerk_psd_m2_s5, dt_s)

    def _correct(self, z_m_s: float) -> None:
        c = self.config
        r = c.meas_noise_m_s**2
        nu = float(z_m_s) - self._v
        p_vv, p_va, p_av, p_aa = self._P
        if self._change_detected(nu / math.sqrt(p_vv + r)):
            p_vv += nu**2
            p_aa = max(p_aa, c.accel_sigma_m_s2**2)
            self.changes_detected += 1
        k_v, k_a = p_vv / (p_vv + r), p_av / (p_vv + r)          # K = P H^T / S
        self._v, accel = self._v + k_v * nu, self._a + k_a * nu
        self._P = _joseph_update((p_vv, p_va, p_av, p_aa), k_v, k_a, r)
        self._a = min(max(accel, -c.max_accel_m_s2), c.max_accel_m_s2)

    def _stop_at_zero(self, v_before_m_s: float) -> None:
        """If this step took the speed to or through zero, drop the acceleration that would carry
        it on: the data, not the prior, must show a reversal."""
        v, a = self._v, self._a
        if v_before_m_s * v <= 0.0 and v * a > 0.0:
            self._a = 0.0

    def _change_detected(self, normalised_innovation: float) -> bool:
        """Count consecutive same-sign gate violations; True (and reset) at change_count."""
        if abs(normalised_innovation) <= self.config.change_gate_sigma:
            self._violations = 0
            return False
        sign = 1 if normalised_innovation > 0 else -1
        self._violations = self._violations + sign if self._violations * sign > 0 else sign
        if abs(self._violations) >= self.config.change_count:
            self._violations = 0
            return True
        return False

    def _judge_running(self, abs_speed_m_s: float) -> bool:
        if self._running:
            return abs_speed_m_s >= self.config.running_off_m_s
        return abs_speed_m_s > self.config.running_on_m_s

    def estimate(self, t_s: float) -> BeltSpeedEstimate:
        """The belief at ``t_s``: extrapolated briefly, then held with growing uncertainty."""
        cached = self._estimate          # asked several times per control cycle: reuse it
        if cached is not None and cached[0] == t_s:
            return cached[1]
        c = self.config
        if self._stamp_s == -math.inf:
            return BeltSpeedEstimate(0.0, c.prior_sigma_m_s, 0.0, -math.inf, math.inf,
                                     False, False)
        age = max(0.0, t_s - self._stamp_s)
        h = min(age, c.max_extrapolation_s)
        v, a = self._v, self._a
        p_vv, p_va, p_av, p_aa = self._P                          # [1 h] P [1 h]^T
        variance = (p_vv + h * p_av + (p_va + h * p_aa) * h + c.jerk_psd_m2_s5 * h**3 / 3.0
                    + c.hold_psd_m2_s3 * (age - h))
        estimate = BeltSpeedEstimate(extrapolate_speed(v, a, h), math.sqrt(variance), a,
                                     self._stamp_s, age, age <= c.stale_after_s, self._running)
        self._estimate = (t_s, estimate)
        return estimate
