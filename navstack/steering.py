"""Per-wheel steering loops: steering-angle set-point -> steering-rate command.

``spring_damper`` is the vendor's loop of the Rob@Work 3 undercarriage controller: a virtual
mass m pulled to the set-point by a spring k and slowed by a damper d, integrated each cycle::

    a = (k * (psi_target - psi) - d * psi_dot_cmd) / m,   psi_dot_cmd += a * dt

(k = 15, d = 2.75, m = 0.1: natural frequency 12.2 rad/s, damping ratio 1.12; a ramp of the
set-point is followed with a lag of d / k = 0.18 s.)

``pd`` is a proportional-derivative loop on the wrapped angle error::

    psi_dot_cmd = kp * e + kd * de/dt,   e = wrap(psi_target - psi)

whose ramp lag is about 1 / kp. Both are registered by name for configs: ``steering_loop = "pd"``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, wrap_scalar


class SteeringLoop(Protocol):
    """Turns steering-angle set-points into steering-rate commands (rad/s), per wheel."""

    @property
    def ramp_lag_s(self) -> float:
        """How far (s) the angle trails a set-point that ramps at a constant rate."""
        ...

    def reset(self, steer_rad: FloatArray) -> None: ...

    def rate_command(self, target_rad: FloatArray, measured_rad: FloatArray,
                     dt_s: float) -> FloatArray: ...

    def rate_command_list(self, target_rad: list[float], measured_rad: list[float],
                          dt_s: float) -> list[float]:
        """:meth:`rate_command` on float lists, one per wheel: the same floats."""
        ...


@dataclass(frozen=True)
class SpringDamperConfig(StrictConfig):
    spring: float = param(15.0, gt=0.0, unit="1/s^2 per virtual kg", doc="virtual spring")
    damping: float = param(2.75, gt=0.0, unit="1/s per virtual kg", doc="virtual damper")
    virtual_mass: float = param(0.1, gt=0.0, doc="virtual mass")


class SpringDamperSteering:
    """The vendor's virtual spring-damper steering loop."""

    def __init__(self, config: SpringDamperConfig, wheels: int = 4) -> None:
        self.config = config
        self._rate = [0.0] * wheels

    @property
    def ramp_lag_s(self) -> float:
        return self.config.damping / self.config.spring

    def reset(self, steer_rad: FloatArray) -> None:
        self._rate = [0.0] * np.asarray(steer_rad, dtype=float).size

    def rate_command(self, target_rad: FloatArray, measured_rad: FloatArray,
                     dt_s: float) -> FloatArray:
        target, measured = _per_wheel(target_rad, measured_rad)
        return np.array(self.rate_command_list(target, measured, dt_s))

    def rate_command_list(self, target_rad: list[float], measured_rad: list[float],
                          dt_s: float) -> list[float]:
        c = self.config
        rates = []
        for target, measured, rate in zip(target_rad, measured_rad, self._rate, strict=True):
            accel = (c.spring * wrap_scalar(target - measured) - c.damping * rate) \
                / c.virtual_mass
            rates.append(rate + accel * dt_s)
        self._rate = rates
        return list(rates)


@dataclass(frozen=True)
class PDConfig(StrictConfig):
    kp: float = param(25.0, gt=0.0, unit="1/s", doc="proportional gain")
    kd: float = param(0.0, ge=0.0, doc="derivative gain on the angle error")


class PDSteering:
    """Proportional-derivative steering loop on the wrapped angle error."""

    def __init__(self, config: PDConfig, wheels: int = 4) -> None:
        self.config = config
        self._last_error: list[float] | None = None

    @property
    def ramp_lag_s(self) -> float:
        return 1.0 / self.config.kp

    def reset(self, steer_rad: FloatArray) -> None:
        self._last_error = None

    def rate_command(self, target_rad: FloatArray, measured_rad: FloatArray,
                     dt_s: float) -> FloatArray:
        target, measured = _per_wheel(target_rad, measured_rad)
        return np.array(self.rate_command_list(target, measured, dt_s))

    def rate_command_list(self, target_rad: list[float], measured_rad: list[float],
                          dt_s: float) -> list[float]:
        kp, kd = self.config.kp, self.config.kd
        error = [wrap_scalar(target - measured)
                 for target, measured in zip(target_rad, measured_rad, strict=True)]
        if self._last_error is None:
            d_error = [0.0] * len(error)
        else:
            d_error = [wrap_scalar(e - last) / dt_s
                       for e, last in zip(error, self._last_error, strict=True)]
        self._last_error = error
        return [kp * e + kd * d for e, d in zip(error, d_error, strict=True)]


def _per_wheel(target_rad: FloatArray, measured_rad: FloatArray) -> tuple[list, list]:
    """Target and measured angles broadcast to one float list each, one per wheel."""
    target, measured = np.broadcast_arrays(np.asarray(target_rad, dtype=float),
                                           np.asarray(measured_rad, dtype=float))
    return target.reshape(-1).tolist(), measured.reshape(-1).tolist()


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
