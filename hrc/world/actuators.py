"""Wheel actuators and encoders of a swerve base.

Drive: the motor drive closes a velocity loop; we model its response as a first-order lag
with an acceleration limit, ``theta_dot += clip((u - theta_dot)(1 - exp(-dt / tau)), +-a dt)``.
Steering: the steering motor follows its rate command with a first-order lag and the rate
limit, and the angle integrates the rate. Encoders report angles and rates with Gaussian
noise and the steering encoder's quantisation; their noise comes from the generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, wrap_angle
from navstack.kinematics import WheelStates


@dataclass(frozen=True)
class ActuatorConfig(StrictConfig):
    drive_time_constant_s: float = param(0.02, gt=0.0, le=1.0, unit="s")
    max_drive_accel_rad_s2: float = param(40.0, gt=0.0, unit="rad/s^2")
    steer_time_constant_s: float = param(0.01, gt=0.0, le=1.0, unit="s")
    steer_encoder_counts_per_rev: int = param(16384, ge=16)
    steer_encoder_noise_rad: float = param(0.0005, ge=0.0, unit="rad")
    drive_encoder_noise_rad_s: float = param(0.005, ge=0.0, unit="rad/s")


def first_order_step(value: FloatArray, target: FloatArray, time_constant_s: float,
                     dt_s: float) -> FloatArray:
    """Exact discrete step of ``dy/dt = (u - y) / tau`` with u held over dt."""
    return value + (target - value) * (1.0 - math.exp(-dt_s / time_constant_s))


class WheelActuators:
    """True steering angles and drive rates of the wheels, driven by motor commands."""

    def __init__(self, config: ActuatorConfig, max_steer_rate_rad_s: float,
                 initial_steer_rad: FloatArray, initial_drive_rate_rad_s: FloatArray) -> None:
        self.config = config
        self.max_steer_rate_rad_s = max_steer_rate_rad_s
        self.steer_rad = np.array(initial_steer_rad, dtype=float)
        self.steer_rate_rad_s = np.zeros_like(self.steer_rad)
        self.drive_rate_rad_s = np.array(initial_drive_rate_rad_s, dtype=float)

    def step(self, steer_rate_cmd: FloatArray, drive_rate_cmd: FloatArray, dt_s: float) -> None:
        c = self.config
        rate_cmd = np.clip(steer_rate_cmd, -self.max_steer_rate_rad_s, self.max_steer_rate_rad_s)
        self.steer_rate_rad_s = first_order_step(self.steer_rate_rad_s, rate_cmd,
                                                 c.steer_time_constant_s, dt_s)
        self.steer_rad = wrap_angle(self.steer_rad + self.steer_rate_rad_s * dt_s)
        lagged = first_order_step(self.drive_rate_rad_s, np.asarray(drive_rate_cmd, dtype=float),
                                  c.drive_time_constant_s, dt_s)
        max_change = c.max_drive_accel_rad_s2 * dt_s
        self.drive_rate_rad_s = self.drive_rate_rad_s + np.clip(
            lagged - self.drive_rate_rad_s, -max_change, max_change)

    def measure(self, rng: np.random.Generator) -> WheelStates:
        """Encoder readings: noisy, the steering angle quantised."""
        c = self.config
        quantum = 2.0 * math.pi / c.steer_encoder_counts_per_rev
        steer = self.steer_rad + rng.normal(0.0, c.steer_encoder_noise_rad, self.steer_rad.shape)
        steer = wrap_angle(np.round(steer / quantum) * quantum)
        rate = self.drive_rate_rad_s + rng.normal(0.0, c.drive_encoder_noise_rad_s,
                                                  self.drive_rate_rad_s.shape)
        return WheelStates(np.asarray(steer), rate)
