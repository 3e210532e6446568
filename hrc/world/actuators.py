"""Wheel actuators and encoders of a swerve base.

Drive: the motor drive closes a velocity loop; we model its response as a first-order lag
with an acceleration limit, ``theta_dot += clip((u - theta_dot)(1 - exp(-dt / tau)), +-a dt)``.
Steering: the steering motor follows its rate command, clipped to the rate limit, with a
first-order lag, ``psi_dot += (u - psi_dot)(1 - exp(-dt / tau))``, and the angle integrates
the rate, ``psi <- wrap(psi + psi_dot dt)``. Encoders report angles and rates with Gaussian
noise and the steering encoder's quantisation; their noise comes from the generator passed in.

The state is kept in float arrays, one entry per wheel, advanced by a compiled kernel over
all of the world's physics substeps at once; ``steer_rad``, ``steer_rate_rad_s`` and
``drive_rate_rad_s`` are copies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, wrap_scalar_compiled
from navstack.kinematics import WheelStates, per_wheel


@dataclass(frozen=True)
class ActuatorConfig(StrictConfig):
    drive_time_constant_s: float = param(0.02, gt=0.0, le=1.0, unit="s")
    max_drive_accel_rad_s2: float = param(40.0, gt=0.0, le=1000.0,  # x 0.08 m: 80 m/s^2, 8 g
                                          unit="rad/s^2")
    steer_time_constant_s: float = param(0.01, gt=0.0, le=1.0, unit="s")
    steer_encoder_counts_per_rev: int = param(16384, ge=16, le=2**24)  # 24 bit: the finest made
    steer_encoder_noise_rad: float = param(0.0005, ge=0.0, le=0.1, unit="rad")  # 6 deg: broken
    drive_encoder_noise_rad_s: float = param(0.005, ge=0.0, le=1.0,  # x 0.08 m: the belt speed
                                             unit="rad/s")


def first_order_gain(time_constant_s: float, dt_s: float) -> float:
    """g of the exact discrete step of ``dy/dt = (u - y) / tau`` with u held over dt:
    y <- y + (u - y) g, g = 1 - exp(-dt / tau)."""
    return 1.0 - math.exp(-dt_s / time_constant_s)


@njit(cache=True)
def _clip(value: float, limit: float) -> float:
    """``min(max(value, -limit), limit)``."""
    return limit if value > limit else -limit if value < -limit else value


@njit(cache=True)
def _advance(state: FloatArray, steer_rate_cmd: FloatArray, drive_rate_cmd: FloatArray,
             max_steer_rate: float, steer_gain: float, drive_gain: float, max_change: float,
             dt_s: float, states: FloatArray) -> None:
    """The module's laws for ``len(states)`` steps of dt_s with the commands held, ``state``
    (steering angles, steering rates, drive rates) updated in place; ``states[k]`` gets the
    steering angles and drive rates after step k."""
    for w in range(state.shape[1]):
        psi, psi_dot, theta_dot = state[0, w], state[1, w], state[2, w]
        rate_cmd, drive_cmd = _clip(steer_rate_cmd[w], max_steer_rate), drive_rate_cmd[w]
        for k in range(states.shape[0]):
            psi_dot += (rate_cmd - psi_dot) * steer_gain
            psi = wrap_scalar_compiled(psi + psi_dot * dt_s)
            theta_dot += _clip((drive_cmd - theta_dot) * drive_gain, max_change)
            states[k, 0, w], states[k, 1, w] = psi, theta_dot
        state[0, w], state[1, w], state[2, w] = psi, psi_dot, theta_dot


@njit(cache=True)
def _encoder_readings(state: FloatArray, noise: FloatArray, steer_noise_rad: float,
                      drive_noise_rad_s: float, quantum_rad: float
                      ) -> tuple[FloatArray, FloatArray]:
    """Steering angles ``wrap(rint((psi + sigma_psi z) / q) q)`` and drive rates
    ``theta_dot + sigma_theta z`` of the actuator ``state``, from standard normals z (the
    steering wheels', then the drives')."""
    wheels = state.shape[1]
    steer, rate = np.empty(wheels), np.empty(wheels)
    for w in range(wheels):
        noisy = state[0, w] + steer_noise_rad * noise[w]
        steer[w] = wrap_scalar_compiled(np.rint(noisy / quantum_rad) * quantum_rad)
        rate[w] = state[2, w] + drive_noise_rad_s * noise[wheels + w]
    return steer, rate


class WheelActuators:
    """True steering angles and drive rates of the wheels, driven by motor commands."""

    def __init__(self, config: ActuatorConfig, max_steer_rate_rad_s: float,
                 initial_steer_rad: FloatArray, initial_drive_rate_rad_s: FloatArray) -> None:
        self.config = config
        self._max_steer_rate = float(max_steer_rate_rad_s)
        steer = np.array(initial_steer_rad, dtype=float)
        # rows: steering angles, steering rates, drive rates
        self._state = np.array([steer, np.zeros(len(steer)),
                                np.broadcast_to(initial_drive_rate_rad_s, steer.shape)], float)

    @property
    def steer_rad(self) -> FloatArray:
        return self._state[0].copy()

    @property
    def steer_rate_rad_s(self) -> FloatArray:
        return self._state[1].copy()

    @property
    def drive_rate_rad_s(self) -> FloatArray:
        return self._state[2].copy()

    def advance(self, steer_rate_cmd: ArrayLike, drive_rate_cmd: ArrayLike, dt_s: float,
                states: FloatArray) -> None:
        """Advance ``len(states)`` steps of dt with the commands (per wheel, or one for all)
        held; ``states`` (steps, 2, wheels) gets the steering angles (``states[k, 0]``) and
        drive rates (``states[k, 1]``) after each step.

        The actuators do not feel the tyre loads, so the world advances them over all its
        substeps at once.
        """
        c, state = self.config, self._state
        wheels = state.shape[1]
        _advance(state, per_wheel(steer_rate_cmd, wheels), per_wheel(drive_rate_cmd, wheels),
                 self._max_steer_rate, first_order_gain(c.steer_time_constant_s, dt_s),
                 first_order_gain(c.drive_time_constant_s, dt_s),
                 float(c.max_drive_accel_rad_s2 * dt_s), dt_s, states)

    def step(self, steer_rate_cmd: ArrayLike, drive_rate_cmd: ArrayLike, dt_s: float,
             steps: int = 1) -> list[tuple[list[float], list[float]]]:
        """:meth:`advance` by ``steps`` steps: (steering angles, drive rates) of all wheels
        after each step, as lists."""
        states = np.empty((steps, 2, self._state.shape[1]))
        self.advance(steer_rate_cmd, drive_rate_cmd, dt_s, states)
        return [(steer, drive) for steer, drive in states.tolist()]

    def measure(self, rng: np.random.Generator) -> WheelStates:
        """Encoder readings: noisy, the steering angle quantised."""
        c = self.config
        state = self._state
        noise = rng.standard_normal(2 * state.shape[1])
        steer, rate = _encoder_readings(state, noise,
                                        float(c.steer_encoder_noise_rad),
                                        float(c.drive_encoder_noise_rad_s),
                                        2.0 * math.pi / c.steer_encoder_counts_per_rev)
        return WheelStates(steer, rate)
