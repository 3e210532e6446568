"""Per-wheel steering loops: steering-angle set-point -> steering-rate command.

``spring_damper`` is the vendor's loop of the Rob@Work 3 undercarriage controller: a virtual
mass m pulled to the set-point by a spring k and slowed by a damper d, integrated each cycle::

    a = (k * (psi_target - psi) - d * psi_dot_cmd) / m,   psi_dot_cmd += a * dt

(k = 15, d = 2.75, m = 0.1: natural frequency 12.2 rad/s, damping ratio 1.12; a ramp of the
set-point is followed with a lag of d / k = 0.18 s.)

``pd`` is a proportional-derivative loop on the wrapped angle error::

    psi_dot_cmd = kp * e + kd * de/dt,   e = wrap(psi_target - psi)

whose ramp lag is about 1 / kp. Both are registered by name for configs: ``steering_loop = "pd"``.
Each cycle of a loop, for all wheels, is one compiled kernel.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numba import njit

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, wrap_scalar_compiled


class SteeringLoop(Protocol):
    """Turns steering-angle set-points into steering-rate commands (rad/s), per wheel."""

    @property
    def ramp_lag_s(self) -> float:
        """How far (s) the angle trails a set-point that ramps at a constant rate."""
        ...

    def reset(self, steer_rad: FloatArray) -> None: ...

    def rate_command(self, target_rad: FloatArray, measured_rad: FloatArray,
                     dt_s: float) -> FloatArray: ...


@dataclass(frozen=True)
class SpringDamperConfig(StrictConfig):
    # vendor: k 15, d 2.75, m 0.1; ~70x these (100x m) no longer models a steering motor
    spring: float = param(15.0, gt=0.0, le=1000.0, unit="1/s^2 per virtual kg",
                          doc="virtual spring")
    damping: float = param(2.75, gt=0.0, le=200.0, unit="1/s per virtual kg",
                           doc="virtual damper")
    virtual_mass: float = param(0.1, gt=0.0, le=10.0, doc="virtual mass")


class SpringDamperSteering:
    """The vendor's virtual spring-damper steering loop."""

    def __init__(self, config: SpringDamperConfig, wheels: int = 4) -> None:
        self.config = config
        self._rate = np.zeros(wheels)

    @property
    def ramp_lag_s(self) -> float:
        return self.config.damping / self.config.spring

    def reset(self, steer_rad: FloatArray) -> None:
        self._rate = np.zeros(np.asarray(steer_rad, dtype=float).size)

    def rate_command(self, target_rad: FloatArray, measured_rad: FloatArray,
                     dt_s: float) -> FloatArray:
        c = self.config
        target, measured = _per_wheel(target_rad, measured_rad)
        self._rate = spring_damper_rates(target, measured, self._rate, c.spring, c.damping,
                                         c.virtual_mass, dt_s)
        return self._rate.copy()


@njit(cache=True)
def spring_damper_rates(target_rad: FloatArray, measured_rad: FloatArray, rate: FloatArray,
                        spring: float, damping: float, virtual_mass: float,
                        dt_s: float) -> FloatArray:
    """One step of the spring-damper loop per wheel: the new rate commands (a new array)."""
    rates = np.empty(target_rad.shape[0])
    for i in range(target_rad.shape[0]):
        accel = (spring * wrap_scalar_compiled(target_rad[i] - measured_rad[i])
                 - damping * rate[i]) / virtual_mass
        rates[i] = rate[i] + accel * dt_s
    return rates


@dataclass(frozen=True)
class PDConfig(StrictConfig):
    kp: float = param(25.0, gt=0.0, le=200.0, unit="1/s",  # 200 x 0.01 s = 2: diverges at 100 Hz
                      doc="proportional gain")
    kd: float = param(0.0, ge=0.0, lt=1.0,  # the loop's poles multiply to -kd: >= 1 diverges
                      doc="derivative gain on the angle error")


class PDSteering:
    """Proportional-derivative steering loop on the wrapped angle error."""

    def __init__(self, config: PDConfig, wheels: int = 4) -> None:
        self.config = config
        self._last_error: FloatArray | None = None

    @property
    def ramp_lag_s(self) -> float:
        return 1.0 / self.config.kp

    def reset(self, steer_rad: FloatArray) -> None:
        self._last_error = None

    def rate_command(self, target_rad: FloatArray, measured_rad: FloatArray,
                     dt_s: float) -> FloatArray:
        target, measured = _per_wheel(target_rad, measured_rad)
        last = self._last_error
        rates, self._last_error = pd_rates(target, measured, target if last is None else last,
                                           last is not None, self.config.kp, self.config.kd,
                                           dt_s)
        return rates


@njit(cache=True)
def pd_rates(target_rad: FloatArray, measured_rad: FloatArray, last_error: FloatArray,
             has_last: bool, kp: float, kd: float, dt_s: float) -> tuple[FloatArray, FloatArray]:
    """One step of the PD loop per wheel: (rate commands, angle errors); the error derivative
    is zero without a last error (``has_last`` false)."""
    rates, errors = np.empty(target_rad.shape[0]), np.empty(target_rad.shape[0])
    for i in range(target_rad.shape[0]):
        errors[i] = wrap_scalar_compiled(target_rad[i] - measured_rad[i])
        d_error = wrap_scalar_compiled(errors[i] - last_error[i]) / dt_s if has_last else 0.0
        rates[i] = kp * errors[i] + kd * d_error
    return rates, errors


def _per_wheel(target_rad: FloatArray, measured_rad: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Target and measured angles broadcast to one flat float array each, one per wheel."""
    target, measured = np.asarray(target_rad, dtype=float), np.asarray(measured_rad, dtype=float)
    if target.ndim == 1 and target.shape == measured.shape:
        return target, measured
    target, measured = np.broadcast_arrays(target, measured)
    return (np.ascontiguousarray(target).reshape(-1),
            np.ascontiguousarray(measured).reshape(-1))


@dataclass(frozen=True)
class SteeringConfig(StrictConfig):
    """Which steering loop, and the parameters of each."""

    loop: str = param("pd", choices=("pd", "spring_damper"), doc="steering loop by name")
    pd: PDConfig = PDConfig()
    spring_damper: SpringDamperConfig = SpringDamperConfig()


STEERING_LOOPS: dict[str, Callable[[SteeringConfig], SteeringLoop]] = {
    "pd": lambda c: PDSteering(c.pd),
    "spring_damper": lambda c: SpringDamperSteering(c.spring_damper),
}


def make_steering_loop(config: SteeringConfig) -> SteeringLoop:
    return STEERING_LOOPS[config.loop](config)
