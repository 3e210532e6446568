"""Wheel actuators and encoders of a swerve base.

Drive: the motor drive closes a velocity loop; we model its response as a first-order lag
with an acceleration limit, ``theta_dot += clip((u - theta_dot)(1 - exp(-dt / tau)), +-a dt)``.
Steering: the steering motor follows its rate command with a first-order lag and the rate
limit, and the angle integrates the rate. Encoders report angles and rates with Gaussian
noise and the steering encoder's quantisation; their noise comes from the generator passed in.

The state is kept as plain floats, one per wheel (the world advances it over its physics
substeps); ``steer_rad``, ``steer_rate_rad_s`` and ``drive_rate_rad_s`` are array copies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, wrap_angle, wrap_scalar
from navstack.kinematics import WheelStates, per_wheel


@dataclass(frozen=True)
class ActuatorConfig(StrictConfig):
    drive_time_constant_s: float = param(0.02, gt=0.0, le=1.0, unit="s")
    max_drive_accel_rad_s2: float = param(40.0, gt=0.0, unit="rad/s^2")
    steer_time_constant_s: float = param(0.01, gt=0.0, le=1.0, unit="s")
    steer_encoder_counts_per_rev: int = param(16384, ge=16)
    steer_encoder_noise_rad: float = param(0.0005, ge=0.0, unit="rad")
    drive_encoder_noise_rad_s: float = param(0.005, ge=0.0, unit="rad/s")


def first_order_gain(time_constant_s: float, dt_s: float) -> float:
    """g of the exact discrete step of ``dy/dt = (u - y) / tau`` with u held over dt:
    y <- y + (u - y) g, g = 1 - exp(-dt / tau)."""
    return 1.0 - math.exp(-dt_s / time_constant_s)


def _clip(value: float, limit: float) -> float:
    """``min(max(value, -limit), limit)``, the same float."""
    return limit if value > limit else -limit if value < -limit else value


class WheelActuators:
    """True steering angles and drive rates of the wheels, driven by motor commands."""

    def __init__(self, config: ActuatorConfig, max_steer_rate_rad_s: float,
                 initial_steer_rad: FloatArray, initial_drive_rate_rad_s: FloatArray) -> None:
        self.config = config
        self.max_steer_rate_rad_s = max_steer_rate_rad_s
        self.steer: list[float] = np.array(initial_steer_rad, dtype=float).tolist()
        self.steer_rate: list[float] = [0.0] * len(self.steer)
        self.drive_rate: list[float] = np.array(initial_drive_rate_rad_s, dtype=float).tolist()
        self._gains_dt_s = math.nan
        self._gains_of_dt = (math.nan, math.nan, math.nan)

    @property
    def steer_rad(self) -> FloatArray:
        return np.array(self.steer)

    @property
    def steer_rate_rad_s(self) -> FloatArray:
        return np.array(self.steer_rate)

    @property
    def drive_rate_rad_s(self) -> FloatArray:
        return np.array(self.drive_rate)

    def step(self, steer_rate_cmd: FloatArray, drive_rate_cmd: FloatArray, dt_s: float,
             steps: int = 1) -> list[tuple[list[float], list[float]]]:
        """Advance ``steps`` steps of dt with the commands (per wheel, or one for all) held;
        the (steering angles, drive rates) of all wheels after each step.

        The actuators do not feel the tyre loads, so the world advances them over all its
        substeps at once.
        """
        wheels, max_rate = len(self.steer), self.max_steer_rate_rad_s
        steer_gain, drive_gain, max_change = self._gains(dt_s)
        min_change = -max_change
        states = [([0.0] * wheels, [0.0] * wheels) for _ in range(steps)]
        for w, (psi, psi_dot, theta_dot, rate_cmd, drive_cmd) in enumerate(zip(
                self.steer, self.steer_rate, self.drive_rate, per_wheel(steer_rate_cmd, wheels),
                per_wheel(drive_rate_cmd, wheels), strict=True)):
            rate_cmd = _clip(rate_cmd, max_rate)
            for steer, drive in states:
                psi_dot += (rate_cmd - psi_dot) * steer_gain
                psi = wrap_scalar(psi + psi_dot * dt_s)
                # the drive's lag, then its acceleration limit on the change (_clip, inline)
                change = theta_dot + (drive_cmd - theta_dot) * drive_gain - theta_dot
                theta_dot += max_change if change > max_change else \
                    min_change if change < min_change else change
                steer[w], drive[w] = psi, theta_dot
            self.steer[w], self.steer_rate[w], self.drive_rate[w] = psi, psi_dot, theta_dot
        return states

    def _gains(self, dt_s: float) -> tuple[float, float, float]:
        """(steering gain, drive gain, largest drive-rate change) of a step of dt_s, computed
        for the first dt_s and kept while dt_s stays the same (the world's substep)."""
        if self._gains_dt_s != dt_s:
            c = self.config
            self._gains_dt_s = dt_s
            self._gains_of_dt = (first_order_gain(c.steer_time_constant_s, dt_s),
                                 first_order_gain(c.drive_time_constant_s, dt_s),
                                 c.max_drive_accel_rad_s2 * dt_s)
        return self._gains_of_dt

    def measure(self, rng: np.random.Generator) -> WheelStates:
        """Encoder readings: noisy, the steering angle quantised."""
        c = self.config
        quantum = 2.0 * math.pi / c.steer_encoder_counts_per_rev
        steer_rad = self.steer_rad
        steer = steer_rad + rng.normal(0.0, c.steer_encoder_noise_rad, steer_rad.shape)
        steer = wrap_angle(np.round(steer / quantum) * quantum)
        drive_rate = self.drive_rate_rad_s
        rate = drive_rate + rng.normal(0.0, c.drive_encoder_noise_rad_s, drive_rate.shape)
        return WheelStates(np.asarray(steer), rate)
