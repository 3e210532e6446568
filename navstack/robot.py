"""The robot's geometry and limits: Rob@Work 3, a base with four swerve wheels.

Public configuration of the base (DESIGN.md section 3): footprint about 1.03 x 0.57 m,
wheel radius 0.08 m, steering axes at x = +-0.368 m with staggered y
(FL +0.184, FR -0.134, BL +0.134, BR -0.184 m), maximum drive rate about 12.3 rad/s,
maximum speed 1.2 m/s. All positions are in the robot frame R (x forward, y left).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray

WHEEL_NAMES = ("FL", "FR", "BL", "BR")


@dataclass(frozen=True)
class SwerveGeometry(StrictConfig):
    """Geometry and actuator limits of a four-wheel swerve base."""

    wheel_positions_m: tuple[tuple[float, float], ...] = param(  # inside a <= 3 m footprint
        ((0.368, 0.184), (0.368, -0.134), (-0.368, 0.134), (-0.368, -0.184)), unit="m",
        ge=-1.5, le=1.5, doc="steering axes (x, y) in R, order FL, FR, BL, BR")
    wheel_radius_m: float = param(0.08, unit="m", gt=0.0, le=0.5)  # AMR wheels are 0.05-0.3 m
    # a base longer or wider than 3 m does not fit the 6 x 5 m workstation
    footprint_length_m: float = param(1.03, unit="m", gt=0.0, le=3.0)
    footprint_width_m: float = param(0.57, unit="m", gt=0.0, le=3.0)
    max_drive_rate_rad_s: float = param(12.3, unit="rad/s", gt=0.0, le=100.0)  # ~950 rpm
    max_steer_rate_rad_s: float = param(6.0, unit="rad/s", gt=0.0, le=30.0,  # ~5 turns/s
                                        doc="steering motor rate limit (assumed)")
    max_speed_m_s: float = param(1.2, unit="m/s", gt=0.0, le=3.0)  # beyond AMR speeds near people

    def validate(self) -> None:
        if len(self.wheel_positions_m) != 4:
            raise ConfigError("wheel_positions_m: expected 4 wheels (FL, FR, BL, BR)")

    @property
    def wheel_xy_m(self) -> FloatArray:
        """Steering axis positions in R, shape (4, 2)."""
        return np.array(self.wheel_positions_m, dtype=float)

    @property
    def footprint_r(self) -> FloatArray:
        """Footprint corners in R, counter-clockwise, shape (4, 2)."""
        hl, hw = 0.5 * self.footprint_length_m, 0.5 * self.footprint_width_m
        return np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])

    @property
    def max_wheel_speed_m_s(self) -> float:
        return self.max_drive_rate_rad_s * self.wheel_radius_m


ROB_AT_WORK_3 = SwerveGeometry()
