"""Sensor messages the robot software consumes, stamped with the time they were measured.

These are what a ROS driver would publish; the simulator produces them too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BeltSpeedMessage:
    """One sample of the off-board belt encoder, as received over the wireless link."""

    stamp_s: float          # when the encoder measured it (sender clock = sim clock)
    speed_m_s: float        # signed speed along the belt's direction of travel
    seq: int                # sender's sequence number (gaps = lost packets)


@dataclass(frozen=True)
class FloorImage:
    """One grey image from a downward-facing optic-flow camera (PX4Flow-like)."""

    stamp_s: float
    camera: int             # index into the robot's camera mounts
    pixels: np.ndarray      # (H, W) uint8, row 0 at the camera's +x_C edge
