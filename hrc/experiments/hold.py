"""Experiment: hold a pose partly on a running belt (the paper's Figs. 6b and 7).

The belt runs along +x_W over 0 <= y_W <= width and starts from rest at t = 0 with the
off-to-on ramp of Fig. 6a (``belt_start_ramp_s``; 0 places the robot on a running belt). The
robot is placed at heading
``heading_deg`` with the fraction ``overlap`` of its footprint's area on the belt, and asked to
stay where it is. With Algorithm 1 the wheels on the belt roll against it (non-zero drive
commands while the robot stands still) and the others stay still; the nominal architecture
commands no motion, so the belt drags the wheels on it and the base slides and turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrc.experiments.closed_loop import (
    RunSpec,
    SimulationConfig,
    simulate,
)
from navstack.geometry import Pose2D, clip_polygon_halfplane, polygon_area, wrap_angle
from navstack.robot import SwerveGeometry
from navstack.surface import Belt, SpeedSchedule, Surface
from navstack.tracking import HoldPose

FULL_OVERLAP_MARGIN_M = 0.05


@dataclass(frozen=True)
class HoldSpec(RunSpec):
    belt_speed_m_s: float = 0.0789
    overlap: float = 0.5
    heading_deg: float = 0.0
    duration_s: float = 60.0
    belt_start_ramp_s: float = 3.0      # the belt starts from rest at t = 0 (Fig. 6a)


def overlap_fraction(geometry: SwerveGeometry, pose_w: Pose2D) -> float:
    """Fraction of the footprint's area on the half-plane y_W >= 0 (the belt side of alpha)."""
    footprint = pose_w.transform(geometry.footprint_r)
    on_belt = clip_polygon_halfplane(footprint, (0.0, 1.0), 0.0)
    return polygon_area(on_belt) / polygon_area(footprint)


def pose_with_overlap(geometry: SwerveGeometry, overlap: float, heading_rad: float) -> Pose2D:
    """A pose at ``heading_rad`` whose footprint has ``overlap`` of its area beyond alpha_b."""
    reach = math.hypot(geometry.footprint_length_m, geometry.footprint_width_m) / 2
    if overlap <= 0.0:
        return Pose2D(0.0, -reach - FULL_OVERLAP_MARGIN_M, heading_rad)
    if overlap >= 1.0:
        return Pose2D(0.0, reach + FULL_OVERLAP_MARGIN_M, heading_rad)
    low, high = -reach, reach
    for _ in range(60):
        mid = 0.5 * (low + high)
        if overlap_fraction(geometry, Pose2D(0.0, mid, heading_rad)) < overlap:
            low = mid
        else:
            high = mid
    return Pose2D(0.0, 0.5 * (low + high), heading_rad)


def run_hold(spec: HoldSpec, config: SimulationConfig | None = None) -> dict:
    """Run one hold; return metrics (JSON-ready) and the log (for figures)."""
    config = config or SimulationConfig()
    geometry = config.geometry
    belt = Belt(Pose2D(0.0, 0.0, 0.0), spec.belt_width_m, SpeedSchedule.ramp_on(
        spec.belt_speed_m_s, at_s=0.0, ramp_s=spec.belt_start_ramp_s))
    surface = Surface((belt,))
    pose = pose_with_overlap(geometry, spec.overlap, math.radians(spec.heading_deg))
    wheels_along_belt = np.full(4, wrap_angle(-pose.theta))
    log = simulate(HoldPose(pose), surface, pose, spec.duration_s, config, spec,
                   initial_steer_rad=wheels_along_belt)
    metrics = hold_metrics(log, pose, spec, overlap_fraction(geometry, pose))
    return {"metrics": metrics, "log": log, "pose": pose, "surface": surface}


def hold_metrics(log: dict, pose: Pose2D, spec: HoldSpec, overlap: float) -> dict:
    xy, theta = log["pose"][:, :2], log["pose"][:, 2]
    deviation = np.linalg.norm(xy - pose.position, axis=1)
    heading_error = np.abs(wrap_angle(theta - pose.theta))
    force = np.linalg.norm(log["wheel_force_w"], axis=2)
    on_belt = log["wheel_on_belt"]
    drive_cmd = np.abs(log["drive_cmd_rad_s"])
    return {
        "compensation": spec.compensation,
        "localization": spec.resolved_localization,
        "belt_speed_m_s": spec.belt_speed_m_s,
        "overlap": overlap,
        "heading_deg": spec.heading_deg,
        "duration_s": spec.duration_s,
        "wheels_on_belt_at_start": int(on_belt[0].sum()),
        "mean_deviation_m": float(deviation.mean()),
        "max_deviation_m": float(deviation.max()),
        "final_deviation_m": float(deviation[-1]),
        "max_heading_error_rad": float(heading_error.max()),
        "peak_wheel_force_n": float(force.max()),
        "mean_wheel_force_n": float(force.mean()),
        "mean_abs_drive_cmd_on_belt_rad_s": _masked_mean(drive_cmd, on_belt),
        "mean_abs_drive_cmd_off_belt_rad_s": _masked_mean(drive_cmd, ~on_belt),
    }


def _masked_mean(values: np.ndarray, mask: np.ndarray) -> float | None:
    """Mean of the values where mask is true; None (JSON null) when nothing is selected."""
    return float(values[mask].mean()) if mask.any() else None
